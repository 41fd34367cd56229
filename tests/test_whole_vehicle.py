"""The corridor covers the whole vehicle (issue 16, item 1): every solid of the base, the links
and the tool, checked at every sample in both flatness-map backends, against an independent
oracle (conftest.vehicle_bounds: surface points of each solid from conftest's forward
kinematics, not amplan's closed forms); hover ends; d_am's warning; summary.json's margin."""
from __future__ import annotations

import logging

import numpy as np
import pytest

from amplan.mission import load_missions
from amplan.plan.constraints import SegmentConstraints
from amplan.plan.planner import plan_mission
from amplan.report.summary import summary_dict
from amplan.vehicle import load_vehicle

from conftest import ROOT, plan_shipped, vehicle_bounds

TOL = 2e-3  # m: the oracle samples each solid's surface (≤ 1024 directions), so it may fall
#            this much short of the exact extents, never beyond them


def _oracle_margin(vm, kin, i, box) -> float:
    """The corridor margin of sample i from the oracle: min over the vehicle's solids and the
    box's six faces of the distance inside, over the box's half-width on that axis."""
    lo, hi = vehicle_bounds(vm, kin.R[i], kin.p[i], kin.eta[i], n=512)
    half = (box.hi - box.lo) / 2
    return float(min(((lo - box.lo) / half).min(), ((box.hi - hi) / half).min()))


@pytest.fixture(scope="module")
def recon():
    return plan_shipped("recon_4dof")


@pytest.mark.parametrize("backend", ["numpy", "native"])
def test_corridor_margin_is_the_whole_vehicles_at_every_sample(recon, backend):
    """south_face goes around the pillar through two boxes: at 40 samples the corridor margin
    of each backend equals the oracle's for the whole vehicle (exact extents ≥ the oracle's
    sampled ones, by at most TOL), and the per-sample profile is the one of the numpy map."""
    m, res, vm = recon
    seg = next(s for s in res.segments if s.name == "south_face")
    s = np.linspace(0.0, 1.0, 40)
    sc = SegmentConstraints(vm, m.limits, seg.piece_boxes, backend=backend)
    ev = sc.evaluate(seg.path, seg.T, s)
    ref = SegmentConstraints(vm, m.limits, seg.piece_boxes, backend="numpy").evaluate(
        seg.path, seg.T, s)
    kin = ref.kin
    piece = seg.path.piece_of(s)
    got = ev.profile["corridor"]
    np.testing.assert_allclose(got, ref.profile["corridor"], atol=1e-12)
    for i in range(len(s)):
        box = seg.piece_boxes[piece[i]]   # the flown path's pieces, one box each
        want = _oracle_margin(vm, kin, i, box)
        half = float(((box.hi - box.lo) / 2).min())
        assert want - TOL / half <= got[i] <= want + 1e-12, (i, got[i], want)
    assert ev.margins["corridor"].value == pytest.approx(got.min(), abs=0)


def test_summary_corridor_margin_is_the_gripper_above_the_floor():
    """pick_place_3dof's pick: the gripper points down (pitch 1.57) to z = 1.25; its box (0.08 m
    along the tool's x, now vertical) ends 0.04 m lower, the mission corridor's floor is z = 1.0
    and its half-height 1.25 m: the segment's corridor margin is (1.25 − 0.04 − 1.0)/1.25 =
    0.168 (the base's own d_am clearance, what it was, is 0.306)."""
    m = load_missions(ROOT / "tasks" / "pick_place_3dof.yaml")[0]
    res = plan_mission(m, toppra=False)
    assert res.status == "ok", res.error
    pick = next(s for s in summary_dict(res)["segments"] if s["name"] == "pick")
    assert pick["margins"]["corridor"] == pytest.approx((1.25 - 0.04 - 1.0) / 1.25, abs=2e-5)
    seg = next(s for s in res.segments if s.name == "pick")
    assert seg.evaluation.margins["corridor"].detail == "z lower (tool)"


def test_a_gripper_through_the_shelf_is_infeasible(tmp_path):
    """A shelf surface 3 cm below the grasp centre: the base is far above it (the old check on
    the base with d_am passed) but the fingers' box goes 1 cm into it: infeasible, naming the
    tool and the box bound that would do."""
    text = (ROOT / "tasks" / "pick_place_3dof.yaml").read_text().replace(
        "../plants/", str(ROOT / "plants") + "/")
    text = text.replace("  corridor: {lo: [-1.5, -2.0, 1.0], hi: [6.0, 4.0, 3.5]}",
                        "  corridor: {lo: [-1.5, -2.0, 1.22], hi: [6.0, 4.0, 3.5]}")
    (tmp_path / "m.yaml").write_text(text)
    res = plan_mission(load_missions(tmp_path / "m.yaml")[0], toppra=False)
    assert res.status == "infeasible" and res.error.waypoint == "pick"
    assert res.error.constraint == "corridor"
    assert "the vehicle's tool reaches 0.010 m beyond corridor box 1 on z" in res.error.detail
    assert "set box 1 lo.z to 1.210" in res.error.detail


def test_every_shipped_mission_plans_with_the_whole_vehicle_inside():
    for f in sorted((ROOT / "tasks").glob("*.yaml")):
        for m in load_missions(f):
            res = plan_mission(m, toppra=False)
            assert res.status == "ok", (f.name, res.error)
            for s in summary_dict(res)["segments"]:
                c = s["margins"]["corridor"]
                assert c is None or c >= 0, (f.name, s["name"], c)


def test_d_am_smaller_than_the_geometry_is_warned_with_the_numbers(tmp_path, caplog):
    """The paper's d_am for am4dof_camera was [0.5, 0.5, 0.3]: its arm reaches 0.515 m below
    the base (arm straight down, the camera box and the tubes' radii included)."""
    text = (ROOT / "plants" / "am4dof_camera.yaml").read_text()
    old = next(line for line in text.splitlines() if line.startswith("d_am:"))
    (tmp_path / "v.yaml").write_text(text.replace(old, "d_am: [0.50, 0.50, 0.30]"))
    with caplog.at_level(logging.WARNING, logger="amplan.vehicle.loader"):
        desc = load_vehicle(tmp_path / "v.yaml")
    (rec,) = [r for r in caplog.records if "d_am" in r.getMessage()]
    msg = rec.getMessage()
    assert "d_am [0.5, 0.5, 0.3] m is smaller than the vehicle's geometry" in msg
    assert "0.515 m along z_b" in msg and "set d_am to at least [0.5, 0.5, 0.515] m" in msg
    # the shipped file's d_am covers its geometry: no warning
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="amplan.vehicle.loader"):
        load_vehicle(ROOT / "plants" / "am4dof_camera.yaml")
    assert not [r for r in caplog.records if "d_am" in r.getMessage()]
    assert desc.d_am is not None


def test_reach_is_the_farthest_surface_point(recon):
    """geometry.reach against the oracle: over random joint configurations (and the one it
    returns) no surface point is farther from the base origin along a body axis, and at the
    returned configuration one is as far (within TOL)."""
    from amplan.vehicle.geometry import reach

    _, _, vm = recon
    r, at = reach(vm)
    rng = np.random.default_rng(3)
    far = np.zeros(3)
    for eta in rng.uniform(vm.eta_lower, vm.eta_upper, size=(60, vm.k)):
        lo, hi = vehicle_bounds(vm, np.eye(3), np.zeros(3), eta, n=256)
        far = np.maximum(far, np.maximum(hi.max(axis=0), -lo.min(axis=0)))
    assert np.all(far <= r + 1e-9), (far, r)
    for a in range(3):
        lo, hi = vehicle_bounds(vm, np.eye(3), np.zeros(3), at[a], n=1024)
        assert max(hi[:, a].max(), -lo[:, a].min()) >= r[a] - TOL
