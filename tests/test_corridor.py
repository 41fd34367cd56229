"""The corridor constraint checked by hand, not by amplan's margin code.

Table I: p_l + d_am ≤ p ≤ p_u − d_am, with d_am the semi-axes of the smallest ellipsoid that holds
the vehicle at all orientations. The oracle places every body of the vehicle in the world with
Pinocchio (base, every link frame and link CoM, the tool) plus the rotors, at the planned states
of every dense sample of every segment of the shipped recon mission (L-shaped box sequences), and
- the bodies reach about d_am from the base (see the first test for what the shipped file gives),
- so with a corridor margin ≥ 0 every body is inside its box, and
- the margin amplan reports equals the one computed here from the boxes (README: the smallest,
  over samples and axes, of the distance of the base to the box shrunk by d_am, divided by the
  box's half-width).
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
        kin = SegmentConstraints(vm, m.limits, s.boxes, backend="numpy").evaluate(
            s.path, s.T, su).kin
        box = np.asarray(s.path.piece_of(su)) if len(s.boxes) > 1 else np.zeros(len(su), int)
        lo = np.array([s.boxes[i].lo for i in box])
        hi = np.array([s.boxes[i].hi for i in box])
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


def test_bodies_reach_about_d_am_from_the_base(recon):
    """The bodies placed by Pinocchio around the base where the flatness map puts it. What the
    box constraint relies on is each body within ±d_am of the base per world axis; the shipped
    am4dof_camera file does not quite give that: in the optimal plans of recon the camera,
    tilted with the base, reaches up to 4 % beyond d_am on one axis (and the 0.5 × 0.5 × 0.3 m
    ellipsoid is left by up to 20 % in the diagonal directions). Reported to the vehicle file's
    owner; the test below checks what a user is promised, bodies inside the boxes."""
    _, _, vm = recon
    d = np.asarray(vm.desc.d_am, float)
    worst = 0.0
    for s, kin, _, _ in _segments(recon):
        rel = _bodies(vm, kin) - kin.p[:, None, :]
        # the base frame (the free flyer's, the first one) is where the flatness map puts it
        np.testing.assert_allclose(rel[:, 0], 0.0, atol=1e-12)
        worst = max(worst, float(np.max(np.abs(rel) / d)))
    assert 0.5 < worst, worst   # the arm reaches out: the box checks below are not trivial


def test_reported_corridor_margin_is_the_hand_computed_one(recon):
    """The reported margin (the planner's dense evaluation, compiled map) is the distance of
    the base to the box shrunk by d_am over the box half-width, minimized by hand."""
    _, _, vm = recon
    d = np.asarray(vm.desc.d_am, float)
    n = 0
    for s, kin, lo, hi in _segments(recon):
        half = (hi - lo) / 2
        hand = np.min(np.minimum(kin.p - (lo + d), (hi - d) - kin.p) / half)
        reported = s.evaluation.margins["corridor"].value
        assert reported == pytest.approx(hand, abs=1e-9), s.name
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
