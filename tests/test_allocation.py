"""Rotor limits judged on every allocation, for any rotor count (issue 16, item 2): the exact
test ∃ f ∈ [0, f_max]ⁿ with D f = w and its margin against an LP (HiGHS), the rotor thrusts
against a QP solver (CVXPY + Clarabel), and a hexarotor mission planned, exported and flown
where the minimum-norm allocation D⁺w would leave the limits."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from amplan.vehicle import VehicleModel
from amplan.vehicle.allocation import allocation
from amplan.vehicle.loader import parse_vehicle
from amplan.yamlio import parse_yaml

from conftest import ROOT, model, plan_shipped

GRIPPER = (ROOT / "plants" / "am3dof_gripper.yaml").read_text()


def layout(count: int, kind: str = "x") -> VehicleModel:
    text = GRIPPER.replace("count: 4", f"count: {count}").replace("layout: x", f"layout: {kind}")
    return VehicleModel(parse_vehicle(parse_yaml(text, "v.yaml")))


def explicit(rng) -> VehicleModel:
    """Eight rotors at random positions (4 ccw, 4 cw) and heights, thrusts 14 … 20 N."""
    rows = []
    for i in range(8):
        a = 2 * np.pi * i / 8 + rng.uniform(-0.3, 0.3)
        r = rng.uniform(0.2, 0.4)
        rows.append(f"    - {{position: [{r * np.cos(a):.4f}, {r * np.sin(a):.4f}, "
                    f"{rng.uniform(-0.05, 0.05):.4f}], spin: {'ccw' if i % 2 else 'cw'}}}")
    text = GRIPPER.replace("  layout: x\n  count: 4\n  arm_length: 0.25\n",
                           "  layout: explicit\n  positions:\n" + "\n".join(rows) + "\n")
    return VehicleModel(parse_vehicle(parse_yaml(text, "v.yaml")))


def lp_margin(D, F, w) -> float:
    """max t s.t. D f = w, t F ≤ f ≤ (1 − t) F (HiGHS); −inf when infeasible for every t."""
    n = len(F)
    c = np.r_[np.zeros(n), -1.0]
    A_ub = np.block([[-np.eye(n), F[:, None]], [np.eye(n), F[:, None]]])
    r = linprog(c, A_ub=A_ub, b_ub=np.r_[np.zeros(n), F], A_eq=np.hstack([D, np.zeros((4, 1))]),
                b_eq=w, bounds=[(None, None)] * (n + 1), method="highs")
    assert r.status == 0
    return -r.fun


def vehicles():
    rng = np.random.default_rng(11)
    return {"am4dof_camera": model("am4dof_camera"), "quad_1dof (hex +)": model("quad_1dof"),
            "hex_2dof_camera (hex x)": model("hex_2dof_camera"), "octo x": layout(8),
            "octo +": layout(8, "plus"), "explicit 8": explicit(rng)}


@pytest.mark.parametrize("name", list(vehicles()))
def test_rotor_margin_is_the_best_allocations_slack(name):
    """The margin is the LP's optimum: the largest slack (in units of f_max) that some
    allocation keeps on every rotor, negative when none is within the limits."""
    vm = vehicles()[name]
    D, F = vm.allocation, vm.f_max
    rng = np.random.default_rng(5)
    f = rng.uniform(-0.15, 1.15, size=(60, len(F))) * F   # wrenches inside and outside
    w = f @ D.T
    got = vm.alloc.margin(w)
    want = np.array([lp_margin(D, F, wi) for wi in w])
    np.testing.assert_allclose(got, want, atol=1e-9)
    assert (got < 0).any() and (got > 0).any()


def test_quadrotor_margin_is_its_unique_allocations():
    vm = model("am4dof_camera")
    rng = np.random.default_rng(6)
    w = (rng.uniform(-0.1, 1.1, size=(100, 4)) * vm.f_max) @ vm.allocation.T
    f = w @ np.linalg.inv(vm.allocation).T
    table = vm.alloc.margin_table(w)
    np.testing.assert_allclose(table, np.hstack([f / vm.f_max, 1 - f / vm.f_max]), atol=1e-12)
    assert vm.alloc.labels == tuple([f"rotor {i} min" for i in range(1, 5)]
                                    + [f"rotor {i} max" for i in range(1, 5)])


@pytest.mark.parametrize("name", ["quad_1dof", "hex_2dof_camera"])
def test_a_hexarotor_realizes_every_wrench_its_rotors_can(name):
    """Wrenches of allocations drawn within [0, f_max]: every one passes the exact test, while
    the minimum-norm allocation D⁺w leaves the limits for a tenth of them (the defect: they
    were rejected)."""
    vm = model(name)
    rng = np.random.default_rng(7)
    w = (rng.uniform(size=(20000, len(vm.f_max))) * vm.f_max) @ vm.allocation.T
    assert np.all(vm.alloc.margin(w) >= -1e-12)
    f = w @ vm.allocation_pinv.T
    pinv_ok = np.all((f >= -1e-9) & (f <= vm.f_max + 1e-9), axis=1).mean()
    assert 0.8 < pinv_ok < 0.95, pinv_ok


@pytest.mark.parametrize("name", ["quad_1dof", "hex_2dof_camera", "octo x"])
def test_rotor_thrusts_are_the_minimum_norm_allocation_within_the_limits(name):
    """allocate(w): D f = w; within [0, f_max] whenever the margin is ≥ 0; D⁺w when that is
    within the limits; else the QP argmin ‖f‖² s.t. D f = w, 0 ≤ f ≤ f_max (CVXPY + Clarabel);
    where no allocation exists, D⁺w (outside the limits: the plots show by how much)."""
    import cvxpy as cp

    vm = vehicles()[name] if name == "octo x" else model(name)
    D, F = vm.allocation, vm.f_max
    rng = np.random.default_rng(8)
    w = (rng.uniform(-0.1, 1.1, size=(80, len(F))) * F) @ D.T
    f = vm.alloc.allocate(w)
    np.testing.assert_allclose(f @ D.T, w, atol=1e-9)
    ok = vm.alloc.margin(w) >= 0
    pinv = w @ vm.allocation_pinv.T
    inside = np.all((pinv >= 0) & (pinv <= F), axis=1)
    np.testing.assert_allclose(f[inside], pinv[inside], atol=1e-12)
    np.testing.assert_allclose(f[~ok], pinv[~ok], atol=1e-12)
    hard = np.flatnonzero(ok & ~inside)
    assert len(hard) >= 3
    x = cp.Variable(len(F))
    wp = cp.Parameter(4)
    qp = cp.Problem(cp.Minimize(cp.sum_squares(x)), [D @ x == wp, x >= 0, x <= F])
    for i in hard:
        assert f[i].min() >= 0 and np.all(f[i] <= F)
        wp.value = w[i]
        qp.solve(solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
        np.testing.assert_allclose(f[i], x.value, atol=1e-6)


def test_many_rotors_use_an_lp_per_sample():
    """Beyond MAX_HALFSPACES candidate facets (30 rotors: 2·C(30, 3) = 8120) the margin is an
    LP per sample: the LP's values, and the compiled map hands such a vehicle to numpy."""
    from amplan.dynamics import flatmap
    from amplan.mission.types import Limits

    vm = layout(30)
    assert vm.alloc.U is None
    D, F = vm.allocation, vm.f_max
    w = (np.random.default_rng(9).uniform(-0.1, 1.1, size=(5, 30)) * F) @ D.T
    np.testing.assert_allclose(vm.alloc.margin(w), [lp_margin(D, F, wi) for wi in w], atol=1e-7)
    lib = flatmap.library()
    if lib is not None:
        with pytest.raises(flatmap.TooLarge, match="facets"):
            flatmap.FlatMap(lib, vm, Limits(None, np.ones(3), np.ones(3), 0.3), None, None, None)
    assert allocation(D[:, :8], F[:8]).U is not None  # 8 of them: tabulated


# ------------------------------------------------------------------ the hexarotor mission
@pytest.fixture(scope="module")
def hex_plan():
    return plan_shipped("hex_inspect")


def test_hex_plan_flies_allocations_the_minimum_norm_one_leaves(hex_plan):
    """side_east climbs beside the girder while it turns: there the minimum-norm allocation
    D⁺[f_t, τ_b] leaves [0, f_max] (the old test rejected these wrenches, and the segment took
    longer), while the plan's rotor thrusts realize every wrench within the limits, with room
    to spare (its rotor margin)."""
    m, res, vm = hex_plan
    inp = res.plan.inp
    w = np.column_stack([inp.f_t, inp.tau_b])
    f = inp.rotor_thrust
    np.testing.assert_allclose(f @ vm.allocation.T, w, atol=1e-7)
    assert f.min() >= 0 and np.all(f <= vm.f_max)
    pinv = w @ vm.allocation_pinv.T
    east = res.plan.segment == next(s.index for s in res.plan.segments if s.name == "side_east")
    assert ((pinv[east] > vm.f_max + 0.1) | (pinv[east] < -0.1)).any()
    seg = next(s for s in res.segments if s.name == "side_east")
    assert seg.evaluation.margins["rotor_thrust"].value > 0.05


def test_hex_plan_is_exported_with_its_rotor_thrusts(hex_plan, tmp_path):
    from amplan.export import read_mcap, write_mcap

    m, res, vm = hex_plan
    path = write_mcap(res.plan, vm, tmp_path / "plan.mcap", mission=m)
    rec = read_mcap(path)
    f = rec.rotor_thrust[rec.in_mission]      # the plan's samples (the file adds a lead-in, a tail)
    assert f.shape == res.plan.inp.rotor_thrust.shape == (len(res.plan.t), 6)
    np.testing.assert_allclose(f, res.plan.inp.rotor_thrust, atol=1e-9)
    assert rec.rotor_thrust.min() >= 0 and np.all(rec.rotor_thrust <= vm.f_max)


def test_hex_plan_is_verified(hex_plan, tmp_path):
    """Flown in closed loop against the hexarotor's FMU: within the mission's tolerances (the
    controller allocates like the planner, vehicle.allocation, and gives way on yaw when its
    feedback asks for more than the rotors give)."""
    from amplan.export import write_mcap
    from amplan.verify.run import run_verify

    m, res, vm = hex_plan
    path = write_mcap(res.plan, vm, tmp_path / "plan.mcap", mission=m)
    out = run_verify(path, tmp_path / "verify.json", mission=m)
    assert out.passed, out.report["failures"]
