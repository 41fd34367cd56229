"""The planner end to end, with the real solvers (OSQP, Clarabel, TOPPRA) and no mocks.

Oracles: forward kinematics written from the vehicle description (conftest.fk) and Pinocchio's
free-flyer frame placement for the IK; closed-form minimum-distance configurations for the
redundancy resolution; a brute-force search for the unreachable orientation error; Bernstein
end-derivative formulas written here for the QP constraints; Clarabel for OSQP; Table I limits
recomputed from the sampled plan; TOPPRA as a lower bound on the duration.

Missions are small and written into tmp dirs; the shipped plants are referenced by absolute path.
"""
from __future__ import annotations

import json
import math
import re
from math import comb, factorial

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import minimize, minimize_scalar
from scipy.spatial.transform import Rotation

from amplan.plan import ik, spatial
from amplan.plan.constraints import NAMES, SegmentConstraints, control_samples
from amplan.errors import InfeasibleError
from amplan.dynamics.flatness import hover_inputs
from amplan.mission import load_missions
from amplan.mission.types import Box
from amplan.plan.corridor import qp_bounds
from amplan.plan.planner import plan_mission
from amplan.report.summary import SCHEMA, summary_dict, summary_json
from amplan.vehicle import VehicleModel

from conftest import (ROOT, WEAK_SHOULDER_ETA0, com_offset, model, solid_points, tool_pose,
                      vehicle_bounds, write_weak_shoulder_mission)

PLANT = ROOT / "plants"
MS = 1e-3

# A two-segment mission for the Case 3 camera arm. Segment 1 climbs over a wall through an
# L-shaped sequence of two boxes in the x–z plane (up the first box, then forward in the second);
# segment 2 turns in yaw and moves the arm inside the mission corridor. The holds (0.335 s,
# 0.41 s) put segment 2's start off the 20 Hz sampling grid of the whole plan.
CLIMB = f"""\
name: climb and turn
plant: {PLANT / 'am4dof_camera.yaml'}
rate_hz: 20
start:
  base_position: [0.0, 0.0, 1.2]
  yaw: 0.0
  joints: [0.0, 0.6, -0.3, 0.0]
limits:
  corridor: {{lo: [-1.5, -1.5, 0.8], hi: [4.0, 1.5, 3.2]}}
waypoints:
  - name: over_the_wall
    position: [2.9, 0.0, 2.4]
    rpy: [0.0, 0.2, 0.0]
    hold_s: 0.335
    corridor:
      - {{lo: [-1.0, -1.5, 0.8], hi: [1.0, 1.5, 3.2]}}
      - {{lo: [-1.0, -1.5, 2.0], hi: [4.0, 1.5, 3.2]}}
  - name: turn
    position: [2.6, 0.5, 2.2]
    rpy: [0.3, -0.2, 0.8]
    hold_s: 0.41
"""


def write(tmp, name: str, text: str):
    p = tmp / name
    p.write_text(text)
    return p


def load(path):
    (m,) = load_missions(path)
    return m


@pytest.fixture(scope="module")
def climb_file(tmp_path_factory):
    return write(tmp_path_factory.mktemp("climb"), "climb.yaml", CLIMB)


@pytest.fixture(scope="module")
def planned(climb_file):
    m = load(climb_file)
    res = plan_mission(m)
    assert res.status == "ok", res.error
    return m, res, VehicleModel(m.vehicle)


@pytest.fixture(scope="module")
def presolved(climb_file):
    """The presolve-mode plan: it flies the spatial QP's path (the optimal mode's start)."""
    m = load(climb_file)
    res = plan_mission(m, mode="presolve", toppra=False)
    assert res.status == "ok", res.error
    return m, res, VehicleModel(m.vehicle)


def rz(psi):
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def angle(Ra, Rb) -> float:
    return float(np.linalg.norm(Rotation.from_matrix(Ra.T @ Rb).as_rotvec()))


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def quat_of(R):
    return Rotation.from_matrix(R).as_quat()  # (x, y, z, w)


def assert_tool_pose(vm, cfg, position, R_target, tol=1e-6):
    """The tool pose of a hover configuration from two independent forward kinematics:
    conftest.fk (description only) and Pinocchio's free-flyer frame placement."""
    R_bt, p_bt = tool_pose(vm.desc, cfg.eta)
    Rz = rz(cfg.psi)
    np.testing.assert_allclose(cfg.p_eb + Rz @ p_bt, position, atol=tol)
    assert angle(Rz @ R_bt, R_target) <= tol
    q = np.concatenate([cfg.p_eb, quat_of(Rz), cfg.eta])
    data = vm.model.createData()
    pin.framesForwardKinematics(vm.model, data, q)
    M = data.oMf[vm.model.getFrameId("tool")]
    np.testing.assert_allclose(M.translation, position, atol=tol)
    assert angle(M.rotation, R_target) <= tol
    # σ is consistent: p_ec = p_eb + R_eb c(η) at hover (R_eb = Rz(ψ))
    np.testing.assert_allclose(cfg.p_ec, cfg.p_eb + Rz @ com_offset(vm.desc, cfg.eta), atol=1e-9)
    assert np.all(cfg.eta >= vm.eta_lower - 1e-12) and np.all(cfg.eta <= vm.eta_upper + 1e-12)
    assert cfg.position_error_m <= tol and cfg.orientation_error_rad <= tol


def reported_error(msg: str) -> float:
    m = re.search(r"remaining error ([0-9.]+) rad", msg)
    assert m, msg
    return float(m.group(1))


# ============================================================================ IK (paper §IV.A)

def test_classify_shipped_vehicles_into_the_paper_cases():
    assert ik.classify(model("quad_boom")) == (1, [])
    case, dirs = ik.classify(model("quad_1dof"))
    assert case == 2 and len(dirs) == 1 and abs(abs(dirs[0][1]) - 1) < 1e-12
    for name in ("am4dof_camera", "am3dof_gripper"):
        case, dirs = ik.classify(model(name))
        assert case == 3 and len(dirs) == 2  # pitch (y_b) and roll (x_b) axes


def test_case1_reaches_every_yaw_of_the_fixed_boom():
    """Case 1: the reachable orientations are Rz(ψ)·R_bt, any ψ; the base yaw does it all."""
    vm = model("quad_boom")
    R_bt, _ = tool_pose(vm.desc, np.zeros(0))
    rng = np.random.default_rng(1)
    for _ in range(6):
        psi, pos = rng.uniform(-np.pi, np.pi), rng.uniform([-2, -2, 1], [2, 2, 3])
        R = rz(psi) @ R_bt
        cfg = ik.solve(vm, "view", pos, quat_of(R), rng.uniform(-3, 3), np.zeros(0))
        assert abs(wrap(cfg.psi - psi)) < 1e-6
        assert_tool_pose(vm, cfg, pos, R)


def test_case1_unreachable_orientation_names_waypoint_case_and_remaining_error():
    vm = model("quad_boom")
    R_bt, _ = tool_pose(vm.desc, np.zeros(0))
    R_target = Rotation.from_euler("ZYX", [0.7, 0.5, 0.2]).as_matrix()  # rolled, wrong pitch
    # the true remaining error: min over ψ of the angle to Rz(ψ)·R_bt (dense grid, then refine)
    grid = np.linspace(-np.pi, np.pi, 3601)
    f = lambda psi: angle(rz(psi) @ R_bt, R_target)  # noqa: E731
    p0 = grid[np.argmin([f(p) for p in grid])]
    best = minimize_scalar(f, bounds=(p0 - 0.01, p0 + 0.01), method="bounded",
                           options={"xatol": 1e-10}).fun
    assert best > 0.1
    with pytest.raises(InfeasibleError, match=r"Case 1") as ei:
        ik.solve(vm, "roof_edge", np.array([1.0, 2.0, 2.5]), quat_of(R_target), 0.0, np.zeros(0))
    e = ei.value
    assert e.waypoint == "roof_edge" and e.constraint == "orientation"
    assert "'roof_edge'" in str(e)
    assert abs(reported_error(str(e)) - best) < 2e-4


def test_case2_reaches_yaw_and_joint_pitch():
    vm = model("quad_1dof")
    rng = np.random.default_rng(2)
    for _ in range(6):
        psi, eta = rng.uniform(-np.pi, np.pi), rng.uniform(vm.eta_lower, vm.eta_upper)
        R = rz(psi) @ tool_pose(vm.desc, eta)[0]
        pos = rng.uniform([-2, -2, 1], [2, 2, 3])
        cfg = ik.solve(vm, "look", pos, quat_of(R), 0.0, np.zeros(1))
        assert_tool_pose(vm, cfg, pos, R)
        # Rz(ψ)·Ry(η) with η inside its limits has a single solution
        assert abs(wrap(cfg.psi - psi)) < 1e-6 and abs(cfg.eta[0] - eta[0]) < 1e-6


def _case2_best(vm, R_target) -> float:
    """min over ψ and η ∈ limits of the angle between Rz(ψ)·R_bt(η) and R_target."""
    f = lambda x: angle(rz(x[0]) @ tool_pose(vm.desc, x[1:])[0], R_target)  # noqa: E731
    P, E = np.meshgrid(np.linspace(-np.pi, np.pi, 73), np.linspace(vm.eta_lower[0], vm.eta_upper[0], 27))
    vals = [f(np.array([p, e])) for p, e in zip(P.ravel(), E.ravel())]
    order = np.argsort(vals)[:8]
    bounds = [(None, None), (vm.eta_lower[0], vm.eta_upper[0])]
    return min(minimize(f, np.array([P.ravel()[i], E.ravel()[i]]), method="L-BFGS-B",
                        bounds=bounds, options={"ftol": 1e-14, "gtol": 1e-12}).fun for i in order)


@pytest.mark.parametrize("rpy, why", [
    ([0.25, 0.5, 0.7], "roll: no joint about x_b"),
    ([0.0, 1.55, 0.3], "pitch beyond the joint's upper limit 1.4"),
])
def test_case2_unreachable_orientation_names_waypoint_case_and_remaining_error(rpy, why):
    vm = model("quad_1dof")
    R_target = Rotation.from_euler("ZYX", rpy[::-1]).as_matrix()
    best = _case2_best(vm, R_target)
    assert best > 0.05, why
    with pytest.raises(InfeasibleError, match=r"Case 2") as ei:
        ik.solve(vm, "overhang", np.array([1.0, 0.0, 2.0]), quat_of(R_target), 0.0, np.zeros(1))
    e = ei.value
    assert e.waypoint == "overhang" and e.constraint == "orientation" and "'overhang'" in str(e)
    assert abs(reported_error(str(e)) - best) < 2e-4, why


@pytest.mark.parametrize("name", ["am4dof_camera", "am3dof_gripper"])
def test_case3_reaches_random_orientations_within_joint_limits(name):
    """Targets made by forward kinematics of random (ψ, η) inside the joint limits are reached
    from a fixed previous configuration (the gripper opening held fixed)."""
    vm = model(name)
    rng = np.random.default_rng(3)
    g = vm.desc.gripper
    prev = np.clip(np.array([0.0, 0.6, -0.3, 0.0]), vm.eta_lower, vm.eta_upper)
    fixed = {}
    if g is not None:
        prev[g.joint] = g.open
        fixed = {g.joint: g.open}
    worst = 0.0
    for _ in range(12):
        eta = rng.uniform(vm.eta_lower, vm.eta_upper)
        if g is not None:
            eta[g.joint] = g.open
        psi = rng.uniform(-np.pi, np.pi)
        R = rz(psi) @ tool_pose(vm.desc, eta)[0]
        pos = rng.uniform([-2, -2, 1], [2, 2, 3])
        cfg = ik.solve(vm, "random", pos, quat_of(R), 0.0, prev, fixed)
        assert_tool_pose(vm, cfg, pos, R)
        worst = max(worst, cfg.orientation_error_rad)
        if g is not None:
            assert cfg.eta[g.joint] == g.open
    assert worst <= 1e-6


def _closest_on_branch(prev_eta, pitch_sum):
    """am4dof_camera: R_bt = Ry(η1 + η2 + η3)·Rx(η4). The pitch joints closest (unit weights) to
    prev with a given sum: the orthogonal projection onto the plane Σ η_i = pitch_sum."""
    p = np.array(prev_eta[:3], dtype=float)
    return p + (pitch_sum - p.sum()) / 3


def _branches(rpy):
    """The two solutions (ψ, pitch sum, roll) of Rz(ψ)·Ry(θ)·Rx(φ) = target."""
    r, p, y = rpy
    return [(y, p, r), (wrap(y + np.pi), np.pi - p, wrap(r + np.pi))]


@pytest.mark.parametrize("branch, prev_psi, prev_eta", [
    (0, 0.1, [0.0, 0.6, -0.3, 0.8]),
    (1, 0.2 + np.pi - 0.1, [1.0, 1.0, 0.9, -2.0]),
])
def test_redundancy_resolution_prefers_the_closest_configuration(branch, prev_psi, prev_eta):
    """Case 3 redundancy: two (ψ, roll) branches and a 2-D family of pitch joints. From a previous
    configuration near either branch, IK returns that branch and the closest pitch joints (the
    projection onto Σ η_i = θ); the other branch and the rest of the family are farther."""
    vm = model("am4dof_camera")
    rpy = [1.0, 0.3, 0.2]
    R = Rotation.from_euler("ZYX", rpy[::-1]).as_matrix()
    pos = np.array([1.0, 0.5, 2.0])
    cfg = ik.solve(vm, "redundant", pos, quat_of(R), prev_psi, np.array(prev_eta))
    assert_tool_pose(vm, cfg, pos, R)
    psi_b, sum_b, roll_b = _branches(rpy)[branch]
    assert abs(wrap(cfg.psi - psi_b)) < 1e-6 and abs(wrap(cfg.eta[3] - roll_b)) < 1e-6
    assert abs(cfg.eta[:3].sum() - sum_b) < 1e-6
    best = _closest_on_branch(prev_eta, sum_b)
    assert np.all(best >= vm.eta_lower[:3]) and np.all(best <= vm.eta_upper[:3])
    np.testing.assert_allclose(cfg.eta[:3], best, atol=1e-5)
    d = lambda psi, eta: (wrap(psi - prev_psi) ** 2 + np.sum((eta - prev_eta) ** 2))  # noqa: E731
    got = d(cfg.psi, cfg.eta)
    assert got <= d(psi_b, np.r_[best, roll_b]) + 1e-9
    # every other solution is farther: the other branch at its best, and moves in the family
    psi_o, sum_o, roll_o = _branches(rpy)[1 - branch]
    other = np.clip(_closest_on_branch(prev_eta, sum_o), vm.eta_lower[:3], vm.eta_upper[:3])
    assert d(psi_o, np.r_[other, roll_o]) > 2 * got
    for step in ([0.05, -0.05, 0.0], [0.0, 0.05, -0.05]):
        assert d(psi_b, np.r_[cfg.eta[:3] + step, roll_b]) > got


def test_redundancy_resolution_is_the_exact_minimum_distance():
    vm = model("am4dof_camera")
    prev = np.array([0.0, 0.6, -0.3, 0.0])
    R = Rotation.from_euler("ZYX", [0.0, 0.2, 0.0]).as_matrix()
    cfg = ik.solve(vm, "west_face", np.array([1.7, 0.0, 1.5]), quat_of(R), 0.0, prev)
    np.testing.assert_allclose(cfg.eta[:3], _closest_on_branch(prev, 0.2), atol=1e-5)


# ====================================================================== spatial QP (§IV.C)

def _bernstein_end_derivs(X, d, end, h):
    """d-th derivative (w.r.t. s) at u = 0 or 1 of one Bernstein piece of width h, from the
    forward-difference formula m!/(m−d)! Δ^d X (written here, independent of amplan.plan.poly)."""
    m = X.shape[0] - 1
    i0 = 0 if end == 0 else m - d
    diff = sum((-1) ** (d - i) * comb(d, i) * X[i0 + i] for i in range(d + 1))
    return factorial(m) / factorial(m - d) * diff / h ** d


def _problem(vm, seg, tilt):
    """The segment's QP built here: boxes tightened by how far the whole vehicle reaches from
    its CoM (paper eq. 11's d_am + d_CoM; see test_corridor_tightening_bounds_the_vehicle),
    with the joint bounds the planner uses (plan.corridor.qp_bounds)."""
    s0, s1 = seg.start.sigma, seg.end.sigma
    margin, eta_lo, eta_hi = qp_bounds(vm, seg.boxes, s0, s1, tilt)
    tb = tuple(Box(b.lo + margin, b.hi - margin) for b in seg.boxes)
    # a box widened just enough to hold a hover end the conservative margin excludes
    tb = (Box(np.minimum(tb[0].lo, s0[:3]), np.maximum(tb[0].hi, s0[:3])),
          Box(np.minimum(tb[1].lo, s1[:3]), np.maximum(tb[1].hi, s1[:3])))
    return spatial.SpatialProblem(s0, s1, tb, eta_lo, eta_hi,
                                  spatial.breaks_for(s0[:3], s1[:3], tb))


@pytest.mark.parametrize("h", [4, 2])
def test_spatial_qp_satisfies_its_constraints(presolved, h):
    m, res, vm = presolved
    seg = res.segments[0]
    pr = _problem(vm, seg, m.limits.tilt)
    sp = spatial.solve(pr, m.planner.order, h, m.planner.weights)
    X, br = sp.path.ctrl, sp.path.breaks
    P, order = X.shape[0], X.shape[1] - 1
    assert P == len(seg.boxes) == 2 and order == m.planner.order
    np.testing.assert_allclose(br, pr.breaks)
    widths = np.diff(br)
    # end values and hover: derivatives 1..h vanish at both ends
    np.testing.assert_allclose(sp.path.eval(np.array([0.0]))[0], pr.start, atol=1e-12)
    np.testing.assert_allclose(sp.path.eval(np.array([1.0]))[0], pr.end, atol=1e-12)
    for d in range(1, h + 1):
        assert np.abs(_bernstein_end_derivs(X[0], d, 0, widths[0])).max() < 1e-9
        assert np.abs(_bernstein_end_derivs(X[-1], d, 1, widths[-1])).max() < 1e-9
    if h < 4:  # the next derivative is left free (the constraint really is "up to h")
        assert np.abs(_bernstein_end_derivs(X[0], h + 1, 0, widths[0])).max() > 1e-3
    # C⁴ at the piece breaks
    for j in range(P - 1):
        for d in range(5):
            left = _bernstein_end_derivs(X[j], d, 1, widths[j])
            right = _bernstein_end_derivs(X[j + 1], d, 0, widths[j + 1])
            scale = max(1.0, np.abs(left).max())
            assert np.abs(left - right).max() <= 1e-6 * scale, (j, d)
    # control points inside the tightened boxes and joint limits ⇒ the whole path (convex hull)
    for j, b in enumerate(pr.boxes):
        assert np.all(X[j, :, :3] >= b.lo - 1e-7) and np.all(X[j, :, :3] <= b.hi + 1e-7)
        assert np.all(X[j, :, 4:] >= vm.eta_lower - 1e-7) and np.all(X[j, :, 4:] <= vm.eta_upper + 1e-7)
    # the corridor is active: some control point sits on a tightened bound (the test bites)
    gaps = [np.minimum(X[j, :, :3] - b.lo, b.hi - X[j, :, :3]).min() for j, b in enumerate(pr.boxes)]
    assert min(gaps) < 1e-6


@pytest.mark.parametrize("h", [4, 2])
def test_spatial_osqp_matches_clarabel_and_the_planner(presolved, h):
    m, res, vm = presolved
    seg = res.segments[0]
    pr = _problem(vm, seg, m.limits.tilt)
    a = spatial.solve(pr, m.planner.order, h, m.planner.weights, solver="OSQP")
    b = spatial.solve(pr, m.planner.order, h, m.planner.weights, solver="CLARABEL")
    assert a.status == b.status == "optimal"
    assert abs(a.objective - b.objective) <= 1e-6 * max(1.0, abs(b.objective))
    # the objective is the kinetic-energy integral ∫₀¹ σ'ᵀ W σ' ds of the returned path
    # (Gauss–Legendre on each piece: exact for these polynomials)
    x, wq = np.polynomial.legendre.leggauss(m.planner.order + 1)
    W = np.asarray(m.planner.weights)
    for sol in (a, b):
        br = sol.path.breaks
        energy = 0.0
        for j in range(len(br) - 1):
            s_q = br[j] + (x + 1) / 2 * (br[j + 1] - br[j])
            d1 = sol.path.eval(s_q, 1)
            energy += (br[j + 1] - br[j]) / 2 * np.sum(wq * np.einsum("ni,i,ni->n", d1, W, d1))
        assert abs(energy - sol.objective) <= 1e-7 * max(1.0, energy), sol.solver
    s = np.linspace(0, 1, 2001)
    # ~1e-6: Clarabel runs at its default tolerances (its objective is the higher one here)
    for d in range(3):
        assert np.abs(a.path.eval(s, d) - b.path.eval(s, d)).max() <= 5e-6 * 10 ** d
    # presolve mode (distance to the straight line) is a different problem with another solution
    c = spatial.solve(pr, m.planner.order, h, m.planner.weights, mode="presolve", solver="CLARABEL")
    assert np.abs(c.path.eval(s) - b.path.eval(s)).max() > 1e-3
    if h == m.planner.hover_derivatives:  # the planner solved this very problem (with OSQP)
        e = spatial.solve(pr, m.planner.order, h, m.planner.weights, mode="presolve", solver="OSQP")
        assert np.abs(seg.path.eval(s) - e.path.eval(s)).max() <= 1e-6
        assert np.abs(seg.path.eval(s) - c.path.eval(s)).max() <= 5e-6


# =================================================================== temporal stage (§IV.D)

def _moving(res):
    return [s for s in res.segments if s.path is not None]


def test_optimal_duration_is_binding_at_one_millisecond(planned):
    m, res, vm = planned
    for seg in _moving(res):
        T = seg.T
        assert abs(T / MS - round(T / MS)) < 1e-6  # 1 ms resolution
        # the reference (the corridor box of each piece: an optimal path has more pieces)
        sc = SegmentConstraints(vm, m.limits, seg.piece_boxes, backend="numpy")
        at = sc.evaluate(seg.path, T, control_samples(T, m.rate_hz))
        assert at.feasible, (seg.name, at.violations())
        dense = sc.evaluate(seg.path, T, control_samples(T, m.rate_hz, 10))
        assert dense.feasible, (seg.name, dense.violations())
        # T − 1 ms violates something on the dense samples (which include the control-rate
        # ones), and the reported binding constraint is one of those violations
        below = sc.evaluate(seg.path, T - MS, np.union1d(control_samples(T - MS, m.rate_hz, 10),
                                                         np.linspace(0.0, 1.0, 41)))
        bad = below.violations()
        assert bad, f"{seg.name}: T − 1 ms = {T - MS:.3f} s violates nothing"
        assert seg.binding in bad


def test_optimal_is_between_toppra_and_presolve(planned, climb_file):
    m, res, vm = planned
    for seg in _moving(res):
        assert seg.T_toppra is not None and seg.T_toppra > 0
        assert seg.T <= seg.T_presolve + 1e-12
        assert seg.T >= seg.T_toppra - 5e-3, (seg.name, seg.T, seg.T_toppra)
    # the presolve mode: T is its own presolve duration, the plan is feasible and not faster
    pres = plan_mission(load(climb_file), mode="presolve", toppra=False)
    assert pres.status == "ok" and pres.mode == "presolve"
    for s in _moving(pres):
        assert s.T == s.T_presolve and s.evaluation.feasible and s.T_toppra is None
    assert sum(s.T for s in res.segments) <= sum(s.T for s in pres.segments) + 1e-9


# ============================================================ infeasibility: hover joint torque

def weak_shoulder_mission(tmp) -> tuple:
    """A vehicle whose shoulder cannot even hold the arm at hover, a mission for it, its start η."""
    return write_weak_shoulder_mission(tmp), WEAK_SHOULDER_ETA0


def test_hover_torque_infeasible_mission_names_joint_torque(tmp_path):
    path, eta0 = weak_shoulder_mission(tmp_path)
    m = load(path)
    vm = VehicleModel(m.vehicle)
    assert abs(hover_inputs(vm, np.array(eta0)).tau_eta[0, 0]) > 0.05  # the premise
    res = plan_mission(m)
    assert res.status == "infeasible" and res.plan is None
    assert res.error.constraint == "joint_torque"
    assert res.error.waypoint == "reach"
    assert "shoulder_pitch" in str(res.error)
    d = summary_dict(res)
    assert d["status"] == "infeasible" and d["infeasible"]["constraint"] == "joint_torque"


# ======================================================================== corridor sequence

def test_corridor_box_sequence_is_respected_at_dense_samples(planned):
    m, res, vm = planned
    seg = res.segments[0]
    A, B = seg.boxes
    boxes = (A, B)

    def inside(kin, i, k):  # the whole vehicle (every solid; conftest's oracle) in box k
        lo, hi = vehicle_bounds(vm, kin.R[i], kin.p[i], kin.eta[i], n=256)
        return bool(np.all(lo >= boxes[k].lo - 2e-3) and np.all(hi <= boxes[k].hi + 2e-3))

    # the sequence matters: the straight line between the hover bases leaves both boxes
    u = np.linspace(0, 1, 201)[:, None]
    line = seg.start.p_eb + u * (seg.end.p_eb - seg.start.p_eb)
    on_line = lambda k: np.all((line >= boxes[k].lo) & (line <= boxes[k].hi), axis=-1)  # noqa: E731
    assert not np.all(on_line(0) | on_line(1))
    # 10× control rate: the vehicle stays in its piece's box ...
    s = control_samples(seg.T, m.rate_hz, 10)
    kin = SegmentConstraints(vm, m.limits, seg.piece_boxes, backend="numpy").evaluate(
        seg.path, seg.T, s, False).kin
    box = np.array([0 if b is A else 1 for b in seg.piece_boxes])[seg.path.piece_of(s)]
    assert seg.path.ctrl.shape[0] > len(seg.boxes)  # the optimizer's pieces (the test bites)
    inA = np.array([inside(kin, i, 0) for i in range(len(s))])
    inB = np.array([inside(kin, i, 1) for i in range(len(s))])
    assert np.all(inA[box == 0]) and np.all(inB[box == 1])
    # ... and passes through the boxes in order: A only → A ∩ B → B only, never back
    state = np.where(inA & ~inB, 0, np.where(inA & inB, 1, 2))
    assert state[0] == 0 and state[-1] == 2 and np.all(np.diff(state) >= 0)
    assert set(state) == {0, 1, 2}


@pytest.mark.parametrize("yaw", [0.0, 0.5])
def test_corridor_in_the_horizontal_plane_is_respected_at_dense_samples(tmp_path, yaw):
    """An L-shaped turn in x–y (east, then north), with and without a yaw change: roll and yaw
    rotate the CoM offset c(η) in E, so the p_ec tightening must hold for every attitude."""
    path = write(tmp_path, "l.yaml", f"""\
name: l corridor
plant: {PLANT / 'am4dof_camera.yaml'}
rate_hz: 20
start:
  base_position: [0.0, 0.0, 1.5]
  yaw: 0.0
  joints: [0.0, 0.6, -0.3, 0.0]
limits:
  corridor: {{lo: [-1.5, -1.5, 0.8], hi: [4.0, 4.0, 3.0]}}
waypoints:
  - name: around_corner
    position: [2.5, 2.3, 1.4]
    rpy: [0.0, 0.3, {yaw}]
    corridor:
      - {{lo: [-1.0, -1.0, 0.8], hi: [1.2, 3.2, 3.0]}}
      - {{lo: [-1.0, 1.5, 0.8], hi: [3.6, 3.2, 3.0]}}
""")
    m = load(path)
    res = plan_mission(m, toppra=False)
    assert res.status == "ok", res.error
    vm = VehicleModel(m.vehicle)
    seg = res.segments[0]
    s = control_samples(seg.T, m.rate_hz, 100)
    ev = SegmentConstraints(vm, m.limits, seg.piece_boxes, backend="numpy").evaluate(
        seg.path, seg.T, s, False)
    assert ev.margins["corridor"].value >= 0, ev.margins["corridor"]
    # the corridor is a position constraint: the base at hover (T → ∞) is inside too, so a
    # conservative tightening never makes it what limits T
    assert seg.binding != "corridor"


@pytest.mark.parametrize("sub", [False, True])
def test_corridor_tightening_bounds_the_vehicle(planned, sub):
    """Every point x of the vehicle is p_ec + R_eb (x_B − c(η)): the p_ec boxes are only
    conservative if |R_eb (x_B − c(η))| ≤ margin per E axis for every η in the joint box (or the
    segment's sub-box between its hover ends), any yaw and |roll|, |pitch| ≤ tilt. Surface
    points of every solid from conftest's independent forward kinematics; the margin is also
    reached (within 10 %: it is not a loose bound)."""
    from amplan.vehicle.geometry import com_bound_world

    m, res, vm = planned
    tilt = m.limits.tilt
    rng = np.random.default_rng(7)
    lo, hi = vm.eta_lower, vm.eta_upper
    if sub:
        e0, e1 = res.segments[1].start.eta, res.segments[1].end.eta
        lo, hi = np.minimum(e0, e1), np.maximum(e0, e1)
    margin = com_bound_world(vm, tilt, *((lo, hi) if sub else ()))
    etas = np.vstack([rng.uniform(lo, hi, size=(150, vm.k)),
                      np.array(np.meshgrid(*zip(lo, hi))).reshape(vm.k, -1).T])
    # attitudes: random ones, and yaws every 45° with roll, pitch at ±tilt (where it leans most)
    att = np.vstack([rng.uniform([-np.pi, -tilt, -tilt], [np.pi, tilt, tilt], size=(8, 3)),
                     [[y, a * tilt, b * tilt] for y in np.arange(8) * np.pi / 4
                      for a in (-1, 1) for b in (-1, 1)]])
    Rs = Rotation.from_euler("ZYX", att).as_matrix()
    worst = np.zeros(3)
    for eta in etas:
        c = com_offset(vm.desc, eta)
        pts = np.vstack([p for _, p in solid_points(vm, eta, n=128)]) - c
        worst = np.maximum(worst, np.abs(np.einsum("aij,nj->ani", Rs, pts)).max(axis=(0, 1)))
    assert np.all(worst <= margin), (worst, margin)
    if not sub:  # over the whole joint box the bound is reached too (it is not a loose one)
        assert np.all(worst >= 0.8 * margin), (worst, margin)


# ============================================================================ summary.json

SEGMENT_FIELDS = {"name", "duration_s", "presolve_duration_s", "toppra_duration_s",
                  "binding_constraint", "margins", "tool_error", "timing_ms"}
MARGINS = {"corridor", "joint_position", "tilt", "base_velocity", "body_rate", "joint_velocity",
           "rotor_thrust", "total_thrust", "body_torque", "joint_torque"}


def test_summary_has_the_contract_fields(planned):
    m, res, vm = planned
    d = json.loads(summary_json(res))
    assert d["schema"] == SCHEMA == "amplan.summary/1"
    assert d["mission"] == "climb and turn" and d["status"] == "ok"
    assert d["mode"] == "optimal" and d["planner"] == "flatness"
    total = sum(s.T + s.hold_s for s in res.segments)
    assert d["total_duration_s"] == pytest.approx(total, abs=1e-3)
    assert total == pytest.approx(0.335 + 0.41 + sum(s.T for s in res.segments))
    assert [s["name"] for s in d["segments"]] == ["over_the_wall", "turn"]
    assert set(NAMES) == MARGINS
    for js, seg in zip(d["segments"], res.segments):
        assert SEGMENT_FIELDS <= set(js)
        assert js["duration_s"] == pytest.approx(seg.T, abs=5e-4)
        assert js["presolve_duration_s"] == pytest.approx(seg.T_presolve, abs=5e-4)
        assert js["toppra_duration_s"] == pytest.approx(seg.T_toppra, abs=1e-4)
        assert js["binding_constraint"] == seg.binding and seg.binding in MARGINS
        assert set(js["margins"]) == MARGINS
        for name, v in js["margins"].items():
            assert isinstance(v, float) and v >= 0, (js["name"], name, v)
            assert v == pytest.approx(seg.evaluation.margins[name].value, abs=1e-6)
        assert js["margins"][seg.binding] < 0.01  # the binding one is (nearly) active
        assert set(js["tool_error"]) == {"position_m", "orientation_rad"}
        assert 0 <= js["tool_error"]["position_m"] <= 1e-6
        assert 0 <= js["tool_error"]["orientation_rad"] <= 1e-6
        assert set(js["timing_ms"]) == {"ik", "spatial", "temporal", "optimizer", "toppra", "total"}
        assert all(isinstance(v, float) and v >= 0 for v in js["timing_ms"].values())
        assert js["timing_ms"]["total"] >= js["timing_ms"]["spatial"] + js["timing_ms"]["temporal"] - 1e-3


def _without_timing(d):
    d = json.loads(json.dumps(d))
    for s in d["segments"]:
        s.pop("timing_ms")
    return d


def test_planning_twice_gives_the_same_summary(planned, climb_file):
    m, res, vm = planned
    again = plan_mission(load(climb_file))
    assert _without_timing(summary_dict(again)) == _without_timing(summary_dict(res))
    np.testing.assert_allclose(again.plan.kin.p, res.plan.kin.p, atol=1e-8)


# ============================================================================ sampled plan

def test_sampled_plan_is_uniform_and_covers_the_holds(planned):
    m, res, vm = planned
    p = res.plan
    dt = 1.0 / m.rate_hz
    assert p.rate_hz == m.rate_hz and p.t[0] == 0.0
    np.testing.assert_allclose(np.diff(p.t), dt, atol=1e-12)
    total = sum(s.T + s.hold_s for s in res.segments)
    assert total - dt < p.t[-1] <= total + 1e-9
    assert len(p.segments) == len(res.segments)
    t0 = 0.0
    for info, seg in zip(p.segments, res.segments):
        assert info.t_start == pytest.approx(t0) and info.t_move_end == pytest.approx(t0 + seg.T)
        assert info.t_end == pytest.approx(t0 + seg.T + seg.hold_s)
        hold = (p.t >= info.t_move_end + 1e-9) & (p.t < info.t_end - 1e-9)
        assert abs(hold.sum() - seg.hold_s * m.rate_hz) <= 1
        assert not p.moving[hold].any() and np.all(p.segment[hold] == info.index)
        # hovering at the waypoint: still, level, the tool on its target
        assert np.abs(p.kin.v[hold]).max() < 1e-9 and np.abs(p.kin.omega[hold]).max() < 1e-9
        assert np.abs(p.kin.rpy[hold, :2]).max() < 1e-9
        np.testing.assert_allclose(p.kin.p[hold], np.tile(seg.end.p_eb, (hold.sum(), 1)), atol=1e-9)
        np.testing.assert_allclose(p.tool_position[hold], np.tile(info.target_position, (hold.sum(), 1)), atol=1e-6)
        moving = (p.t > info.t_start + 1e-9) & (p.t < info.t_move_end - 1e-9)
        assert p.moving[moving].all()
        t0 = info.t_end
    # the second move does not start on the plan's sampling grid (the checks below bite: 1 %
    # of a period is 0.5 ms here, far above their 1e-9 tolerances)
    assert abs(p.segments[1].t_start * m.rate_hz - round(p.segments[1].t_start * m.rate_hz)) > 0.01


def test_sampled_plan_satisfies_every_table_I_limit(planned):
    m, res, vm = planned
    p, lim = res.plan, m.limits
    kin, inp = p.kin, p.inp
    R = kin.R
    # tilt recomputed from R_eb (ZYX): roll = atan2(R21, R22), pitch = −asin(R20)
    roll = np.arctan2(R[:, 2, 1], R[:, 2, 2])
    pitch = -np.arcsin(np.clip(R[:, 2, 0], -1, 1))
    np.testing.assert_allclose(np.column_stack([roll, pitch]), kin.rpy[:, :2], atol=1e-12)
    assert np.abs(np.column_stack([roll, pitch])).max() <= lim.tilt
    # base velocity: the flatness value and a central difference of the sampled base position
    fd = (kin.p[2:] - kin.p[:-2]) * m.rate_hz / 2
    # (central difference: error ≤ Δt²/6 · max |p⃛_eb| (Taylor), the jerk the plan samples)
    dt = 1.0 / m.rate_hz
    assert np.abs(fd - kin.v[1:-1]).max() <= 1.5 * dt ** 2 / 6 * np.abs(p.base_jerk).max() + 1e-6
    assert np.all(np.abs(kin.v) <= lim.base_velocity + 1e-9)
    assert np.all(np.abs(kin.omega) <= lim.body_rate + 1e-9)
    assert np.all(np.abs(kin.deta) <= vm.eta_vel + 1e-9)
    assert np.all(kin.eta >= vm.eta_lower - 1e-9) and np.all(kin.eta <= vm.eta_upper + 1e-9)
    # rotor thrusts realise [f_t, τ_b] and stay in [0, f_max]
    np.testing.assert_allclose(inp.rotor_thrust @ vm.allocation.T,
                               np.column_stack([inp.f_t, inp.tau_b]), atol=1e-9)
    assert inp.rotor_thrust.min() >= 0 and np.all(inp.rotor_thrust <= vm.f_max)
    assert np.all(inp.f_t > 0) and np.all(inp.f_t <= vm.f_max.sum())
    assert np.all(np.abs(inp.tau_b) <= vm.desc.body_torque_max + 1e-9)
    assert np.all(np.abs(inp.tau_eta) <= vm.eta_effort + 1e-9)
    # the inverse dynamics is consistent (base force along z_b)
    assert inp.lateral_residual.max() < 1e-6
    # mission corridor on the whole vehicle (every solid, conftest's oracle), every 5th sample
    c = lim.corridor
    for i in range(0, len(kin.t), 5):
        lo, hi = vehicle_bounds(vm, kin.R[i], kin.p[i], kin.eta[i], n=256)
        assert np.all(lo >= c.lo - 1e-9) and np.all(hi <= c.hi + 1e-9), i
    # a limit is reached: the plan is time-optimal, not merely safe (the optimal mode's
    # segments are bound by body torque or base velocity; at the dense samples, 10× the
    # plan's rate: a peak can fall between the 20 Hz ones)
    for seg in _moving(res):
        ev = seg.evaluation
        assert min(ev.margins["base_velocity"].value, ev.margins["body_torque"].value) < 0.01


def test_exact_column_solver_agrees_with_osqp_on_the_shipped_missions():
    """The separable active-set solution (spatial.solve(solver='exact')) is an independent
    derivation of the same QP: it matches OSQP on every segment of the shipped missions."""
    from amplan.plan import planner
    from amplan.mission import load_missions

    n = determined = 0
    for f in ("recon_4dof", "pick_place_3dof", "case2_tilt"):
        m = load_missions(ROOT / "tasks" / f"{f}.yaml")[0]
        # the presolve mode flies the spatial stage's path (the optimal mode's start)
        res = planner.plan_mission(m, mode="presolve", toppra=False)
        vm = VehicleModel(m.vehicle)
        for seg in res.segments:
            if seg.path is None:
                continue
            s0, s1 = seg.start.sigma, seg.end.sigma
            margin, eta_lo, eta_hi = qp_bounds(vm, seg.boxes or None, s0, s1, m.limits.tilt)
            qb = planner._qp_boxes(vm, seg.boxes or None, s0[:3], s1[:3], seg.name,
                                   m.limits.tilt, margin)
            pr = spatial.SpatialProblem(s0, s1, qb, eta_lo, eta_hi,
                                        spatial.breaks_for(s0[:3], s1[:3], qb))
            args = (pr, m.planner.order, m.planner.hover_derivatives, m.planner.weights,
                    "presolve")
            osqp, exact = spatial.solve(*args, solver="OSQP"), spatial.solve(*args, solver="exact")
            assert exact.solver == "exact" and osqp.solver == "OSQP"
            np.testing.assert_allclose(exact.path.ctrl, osqp.path.ctrl, atol=1e-6)
            # the planner's path: OSQP's, or the determined one where the hover ends fix it
            np.testing.assert_allclose(osqp.path.ctrl, seg.path.ctrl, atol=1e-6)
            auto = spatial.solve(*args)
            if len(qb) == 1:
                assert auto.solver == "determined" and auto.iterations == 0
                np.testing.assert_allclose(auto.objective, osqp.objective, rtol=1e-6)
                determined += 1
            else:
                assert auto.solver == "OSQP"
                np.testing.assert_allclose(osqp.path.ctrl, seg.path.ctrl, atol=1e-9)
            np.testing.assert_array_equal(auto.path.ctrl, seg.path.ctrl)
            n += 1
    assert n >= 12 and determined >= 8 and n - determined >= 4


def test_path_jets_equal_the_path_derivatives():
    """constraints.path_jets (one degree-elevated Bernstein product) = PiecewisePath.jets (one
    basis per derivative), for orders 5 … 15, one and several pieces."""
    from amplan.plan.constraints import path_jets
    from amplan.plan.poly import PiecewisePath

    rng = np.random.default_rng(3)
    for m in (5, 9, 11, 15):
        for P in (1, 3):
            br = np.concatenate([[0.0], np.sort(rng.uniform(0.1, 0.9, P - 1)), [1.0]])
            path = PiecewisePath(rng.normal(size=(P, m + 1, 6)), br)
            s = np.concatenate([np.linspace(0.0, 1.0, 157), br])
            for T in (0.4, 3.7):
                for a, b in zip(path_jets(path, s, T), path.jets(s, T)):
                    assert np.abs(a - b).max() <= 1e-12 * max(1.0, np.abs(b).max())


def test_dense_check_equals_evaluating_every_dense_sample():
    """The planner's dense re-check looks inside only the control periods where a margin could
    reach its sampled minimum or 0 (temporal.refine_intervals); on every segment of the shipped
    missions, at the chosen T and at T − 1 ms, it gives the same feasibility and the same
    margin per constraint as evaluating all 10× samples, and it evaluates fewer of them."""
    from amplan.plan.temporal import DENSE, MIN_DENSE_SAMPLES, _Search

    evaluated = total = 0
    for f in ("recon_4dof", "pick_place_3dof", "case1_boom"):
        m = load_missions(ROOT / "tasks" / f"{f}.yaml")[0]
        res = plan_mission(m, toppra=False)
        vm = VehicleModel(m.vehicle)
        for seg in _moving(res):
            sc = SegmentConstraints(vm, m.limits, seg.piece_boxes or None)
            for T in (seg.T, seg.T - MS):
                got = _Search(sc, seg.path, m.rate_hz).eval(T, DENSE)
                s = np.union1d(control_samples(T, m.rate_hz, DENSE),
                               np.linspace(0.0, 1.0, MIN_DENSE_SAMPLES))
                full = sc.evaluate(seg.path, T, s)
                assert got.feasible == full.feasible, (seg.name, T)
                if full.feasible:
                    for name, mg in full.margins.items():
                        assert got.margins[name].value == pytest.approx(mg.value, abs=1e-12), \
                            (seg.name, name)
                    evaluated += len(got.t)
                    total += len(s)
    # fewer: on an optimal path several margins stay near 0 over most of the move (what the
    # optimizer is for), so most control periods are looked inside there
    assert total and evaluated < total


def test_refine_intervals_finds_a_dip_between_samples():
    """A margin that dips below 0 between two samples (a narrow parabola) is looked inside; a
    flat margin and one far from its minimum and from 0 are not."""
    from amplan.plan.temporal import refine_intervals

    s = np.linspace(0.0, 1.0, 41)
    mu = np.minimum(0.5, 0.2 + 30.0 * (s - 0.4875) ** 2)    # min 0.2 between samples 19 and 20
    flags = refine_intervals({"a": mu}, len(s))
    assert flags[19] and not flags[0] and not flags[-1] and flags.sum() <= 8
    # a narrow dip below 0 between samples 10 and 11, sampled at 0.3 on both sides
    nu = 1.0 - 0.7 * np.exp(-((s - 0.2625) / 0.02) ** 2) / np.exp(-(0.0125 / 0.02) ** 2)
    assert refine_intervals({"b": nu}, len(s))[10]
    assert not refine_intervals({"flat": np.full(41, 0.3)}, 41).any()
    # a joint held at its limit (the gripper): margin 0 throughout, nothing between samples
    assert not refine_intervals({"held": np.full(41, 0.0)}, 41).any()


def test_toppra_bound_on_gripper_only_segments():
    """TOPPRA's LP fails on a path whose CoM barely moves (only the finger) with the default
    s̈ cap; the retry with a smaller cap gives a bound between the finger's travel at its
    velocity limit (minus the caps' cost) and the planner's duration."""
    from amplan.plan.toppra_bound import CAPS, cap_cost, toppra_duration

    m = load_missions(ROOT / "tasks" / "pick_place_3dof.yaml")[0]
    res = plan_mission(m, toppra=False)
    vm = VehicleModel(m.vehicle)
    segs = [s for s in res.segments if "/gripper_" in s.name]
    assert len(segs) == 2
    for s in segs:
        T_tp = toppra_duration(vm, s.path, m.limits.tilt, limits=m.limits)
        travel = float(np.max(np.abs(s.end.eta - s.start.eta) / vm.eta_vel))
        assert T_tp is not None
        assert travel - max(cap_cost(*c) for c in CAPS) <= T_tp <= travel <= s.T
