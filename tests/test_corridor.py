"""The corridor constraint checked with Pinocchio, not with amplan's geometry code.

The corridor promises that the whole vehicle stays inside the boxes (README "Method": every solid
of the base, the links and the tool; test_whole_vehicle checks the exact margin against sampled
surfaces). This oracle places body points of the vehicle in the world with Pinocchio (every
frame, every link CoM, the rotor hubs) at the planned states of every dense sample of every
segment of the shipped recon mission (L-shaped box sequences), and
- the base frame is where the flatness map puts it, and the arm reaches farther than the paper's
  d_am z = 0.30 m (so a d_am-only corridor would not have covered it),
- the margin amplan reports is never larger than the one of those points (they are a subset of
  the solids' points), and
- with a corridor margin ≥ 0 every one of those points is inside its box.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from amplan.mission import load_missions
from amplan.plan.constraints import SegmentConstraints
from amplan.plan.planner import plan_mission
from amplan.vehicle import VehicleModel
from conftest import ROOT


@pytest.fixture(scope="module")
def recon():
    (m,) = load_missions(ROOT / "tasks" / "recon_4dof.yaml")
    res = plan_mission(m, toppra=False)
    assert res.status == "ok", res.error
    return m, res, VehicleModel(m.vehicle)


def _segments(recon):
    m, res, vm = recon
    for s in res.segments:
        if s.path is None or not s.boxes:
            continue
        ev = s.evaluation
        su = ev.t / s.T
        # the states flown at these samples (the numpy flatness map, the one that writes the
        # plan), where the planner's dense check looked
        kin = SegmentConstraints(vm, m.limits, s.piece_boxes, backend="numpy").evaluate(
            s.path, s.T, su).kin
        piece = np.asarray(s.path.piece_of(su))   # the flown path's pieces, one box each
        if len(s.piece_boxes) == 1:                 # (or one box for all of them)
            piece = np.zeros_like(piece)
        lo = np.array([s.piece_boxes[i].lo for i in piece])
        hi = np.array([s.piece_boxes[i].hi for i in piece])
        yield s, kin, lo, hi


def _bodies(vm, kin) -> np.ndarray:
    """World positions (N, B, 3) of every body point: Pinocchio's frames (base, links, tool),
    each link's CoM, and the rotors."""
    model, data = vm.model, vm.data
    rotors = np.array([r.position for r in vm.desc.rotors])
    out = []
    for p, q, eta in zip(kin.p, kin.quat, kin.eta):
        cfg = np.concatenate([p, q, eta])
        pin.forwardKinematics(model, data, cfg)
        pin.updateFramePlacements(model, data)
        pts = [np.array(data.oMf[i].translation) for i in range(model.nframes)
               if model.frames[i].parentJoint != 0]          # not the world frame itself
        pts += [np.array(data.oMi[j].act(model.inertias[j].lever)) for j in range(1, model.njoints)]
        R = np.array(data.oMi[1].rotation)
        pts += list(np.array(data.oMi[1].translation) + rotors @ R.T)
        out.append(pts)
    return np.array(out)


def test_the_arm_reaches_beyond_the_papers_d_am(recon):
    """The base frame (the free flyer's, the first one) is where the flatness map puts it; the
    bodies reach, in recon's plans, farther below the base than the 0.30 m the paper's d_am
    gives this vehicle (the arm hangs 0.49 m along z_b): what a d_am-only corridor missed."""
    _, _, vm = recon
    worst_below = 0.0
    for s, kin, _, _ in _segments(recon):
        rel = _bodies(vm, kin) - kin.p[:, None, :]
        np.testing.assert_allclose(rel[:, 0], 0.0, atol=1e-12)
        worst_below = max(worst_below, float(-rel[..., 2].min()))
    assert worst_below > 0.30, worst_below


def test_reported_corridor_margin_is_at_most_the_body_points_one(recon):
    """The reported margin (the planner's dense evaluation, compiled map, the whole vehicle's
    solids) is at most the margin of the Pinocchio body points, computed by hand per sample
    as min over points and faces of (distance inside) / (box half-width on that axis): the
    points lie in the solids. And not far below it: the solids around those points are
    at most a propeller radius plus a few centimetres larger."""
    _, _, vm = recon
    n = 0
    for s, kin, lo, hi in _segments(recon):
        pts = _bodies(vm, kin)
        half = ((hi - lo) / 2)[:, None, :]
        hand = float(np.min(np.minimum(pts - lo[:, None, :], hi[:, None, :] - pts) / half))
        reported = s.evaluation.margins["corridor"].value
        assert reported <= hand + 1e-9, s.name
        slack = (vm.desc.prop_radius + 0.1) / float(half.min())   # the file sets 0.16 m
        assert reported >= hand - slack, (s.name, reported, hand)
        n += 1
    assert n >= 5


def test_a_non_negative_margin_keeps_every_body_inside_its_box(recon):
    """What the margin promises a user: no part of the vehicle leaves the corridor. The
    closest body comes within the reported margin's distance of a wall, not closer."""
    _, res, vm = recon
    closest = np.inf
    for s, kin, lo, hi in _segments(recon):
        pts = _bodies(vm, kin)
        gap = np.minimum(pts - lo[:, None, :], hi[:, None, :] - pts)   # to each wall, ≥ 0 inside
        assert np.all(gap >= -1e-9), (s.name, float(gap.min()))
        closest = min(closest, float(gap.min()))
    margins = [s.evaluation.margins["corridor"].value for s in res.segments
               if s.evaluation is not None and s.boxes]
    assert min(margins) >= 0
    # a tight plan: the closest body comes within 25 cm of a wall somewhere (the d_am
    # ellipsoid is larger than the vehicle, so the bodies themselves never touch)
    assert closest < 0.25, closest
