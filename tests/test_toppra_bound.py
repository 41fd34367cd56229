"""TOPPRA's lower bound (amplan/plan/toppra_bound.py) checked against oracles of its own.

1. Time-optimal closed form. On a straight line, flown at constant yaw by a vehicle whose CoM is
   its base origin (no arm), the time-optimal motion under |a| ≤ A along the line and a speed
   limit V is bang–coast–bang: T* = D/V + V/A (D ≥ V²/A). A and V come from the TRUE Table I
   constraints, found by brute force (bisection on the ZYX Euler angles of the attitude that
   the acceleration needs, read back by SciPy, not by amplan). The line runs where the tilt
   cone is exact (roll and pitch reach the tilt limit together), so TOPPRA's duration must
   equal T* up to its discretization, never exceed it (it is a lower bound), and not fall
   below it (every relaxation must be there: tilt, velocity).
2. Each relaxation contains the true constraint set, shown by sampling states that satisfy
   the true constraint (the boundary included) and checking the relaxed one holds:
   thrust ball and tilt cone rows, the yaw-rate bound, the base-velocity bound.
"""
from __future__ import annotations

import logging
import math

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import linprog
from scipy.spatial.transform import Rotation

from amplan.mission.types import Limits
from amplan.plan.poly import PiecewisePath
from amplan.plan.toppra_bound import (CAPS, _base_velocity_constraint, _cone_constraint,
                                      _path_class, cap_cost, toppra_duration, yaw_rate_bound)


def test_the_caps_are_the_documented_ones():
    assert CAPS[0] == (1e3, 1e6) and cap_cost(*CAPS[0]) == pytest.approx(CAPS_COST, rel=1e-12)
from amplan.vehicle import VehicleModel, load_vehicle
from conftest import ROOT, G, com_offset, model

TILT = 0.45
# what the ṡ/s̈ caps (1e3 1/s, 1e6 1/s²) may cost, by hand: 1/ṡ_max + 2 ṡ_max/s̈_max = 3 ms
CAPS_COST = 1.0 / 1e3 + 2.0 * 1e3 / 1e6


@pytest.fixture(scope="module")
def centred(tmp_path_factory):
    """quad_boom with its CoM moved to the base origin: p_eb = p_ec, no arm."""
    text = (ROOT / "plants" / "quad_boom.yaml").read_text()
    old = "com: [0.02, 0.0, -0.01]"
    assert text.count(old) == 1
    path = tmp_path_factory.mktemp("toppra") / "centred.yaml"
    path.write_text(text.replace(old, "com: [0.0, 0.0, 0.0]"))
    return VehicleModel(load_vehicle(path))


def _line(vm, direction, length: float, psi: float = 0.0) -> PiecewisePath:
    """A hover-to-hover straight line (degree 9, four zero derivatives at each end)."""
    u = np.asarray(direction, float) / np.linalg.norm(direction)
    b = np.array([0.0] * 5 + [1.0] * 5)
    ctrl = np.zeros((1, 10, 4 + vm.k))
    ctrl[0, :, :3] = np.array([0.0, 0.0, 2.0]) + length * b[:, None] * u
    ctrl[0, :, 3] = psi
    return PiecewisePath(ctrl, np.array([0.0, 1.0]))


def _attitude(acc: np.ndarray, psi: float) -> Rotation:
    """The attitude that flies acceleration acc at yaw ψ (thrust along z_b, ZYX yaw ψ:
    ARCHITECTURE.md), written out here from the convention."""
    z = (acc + [0.0, 0.0, G]) / np.linalg.norm(acc + [0.0, 0.0, G])
    yc = np.array([-math.sin(psi), math.cos(psi), 0.0])
    x = np.cross(yc, z)
    x /= np.linalg.norm(x)
    return Rotation.from_matrix(np.column_stack([x, np.cross(z, x), z]))


def _max_acceleration(u: np.ndarray, psi: float, tilt: float, f_over_m: float) -> float:
    """Brute force: the largest |a| along ±u whose attitude keeps |roll|, |pitch| ≤ tilt and
    whose thrust ‖a + g e3‖ ≤ F/m (bisection on SciPy's ZYX Euler angles)."""
    def ok(a: float) -> bool:
        for sign in (1.0, -1.0):
            acc = sign * a * u
            yaw, pitch, roll = _attitude(acc, psi).as_euler("ZYX")
            if abs(roll) > tilt or abs(pitch) > tilt or np.linalg.norm(acc + [0, 0, G]) > f_over_m:
                return False
        return True
    lo, hi = 0.0, 50.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def _bang_coast_bang(D: float, A: float, V: float) -> float:
    return D / V + V / A if D >= V * V / A else 2.0 * math.sqrt(D / A)


def _corner_direction(tilt: float) -> np.ndarray:
    """Horizontal direction (ψ = 0) whose attitude reaches roll = pitch = −tilt together: the
    direction of z_b at φ = θ = −tilt (there the tilt cone arccos(cos² t) is exact)."""
    z = Rotation.from_euler("ZYX", [0.0, -tilt, -tilt]).as_matrix()[:, 2]
    return np.array([z[0], z[1], 0.0]) / np.hypot(z[0], z[1])


# ------------------------------------------------------------------------ 1. closed form

@pytest.mark.parametrize("vmax", [0.8, 1e3])   # speed-limited (bang-coast-bang), and not
def test_time_optimal_line_matches_the_closed_form(centred, vmax):
    vm = centred
    u = _corner_direction(TILT)
    D = 4.0
    path = _line(vm, u, D)
    limits = Limits(None, np.full(3, vmax), np.full(3, 3.0), TILT)
    A = _max_acceleration(u, 0.0, TILT, float(vm.f_max.sum()) / vm.m_t)
    # the brute force finds the tilt cone's value: there roll and pitch bind together
    assert A == pytest.approx(G * math.tan(math.acos(math.cos(TILT) ** 2)), rel=1e-6)
    V = float(np.min(vmax / np.abs(u[:2])))   # per-axis base velocity limits, along the line
    T_star = _bang_coast_bang(D, A, V)
    T = toppra_duration(vm, path, TILT, limits=limits)
    assert T is not None
    # TOPPRA's collocation on 201 grid points enforces the limits at grid points only, and ṡ²
    # is piecewise linear: its optimum may differ from the continuous one by about one grid
    # step (0.5 %) at each of the (at most three) switches; the caps cost ≤ cap_cost (3 ms).
    tol = 3 * 0.005 * T_star + CAPS_COST
    assert T <= T_star + tol, (T, T_star)       # a lower bound never exceeds the optimum
    assert T >= T_star - tol, (T, T_star)       # and every relaxation is there


def test_time_optimal_line_under_the_thrust_ball(centred):
    """Straight up with a small thrust margin: the thrust ball alone binds (no tilt)."""
    vm = centred
    path = _line(vm, [0.0, 0.0, 1.0], 3.0)
    f_over_m = float(vm.f_max.sum()) / vm.m_t
    T = toppra_duration(vm, path, TILT, limits=Limits(None, np.full(3, 1e3), np.full(3, 3.0), TILT))
    D = 3.0

    def bang_bang(a_up: float, a_down: float) -> float:
        # accelerate at a_up, brake at a_down: the switch at x1 = D a_down/(a_up + a_down)
        v1 = math.sqrt(2 * a_up * D * a_down / (a_up + a_down))
        return v1 / a_up + v1 / a_down

    # true limits: thrust ≤ F/m up, ≥ 0 down (at most free fall)
    T_true = bang_bang(f_over_m - G, G)
    # the relaxation's own: its 64 ball rows circumscribe the ball, so straight up they allow a
    # little more than F/m (the largest A_z of the polyhedron, an LP)
    F, h = _rows(vm, TILT)
    lp = linprog([0, 0, -1], A_ub=F, b_ub=h, bounds=[(0, 0), (0, 0), (None, None)])
    assert lp.status == 0 and f_over_m <= -lp.fun <= f_over_m / math.cos(math.pi / 4)
    T_relaxed = bang_bang(-lp.fun - G, G)
    tol = 2 * 0.005 * T_true + CAPS_COST   # two switches of the 201-point grid
    assert T_relaxed - tol <= T <= T_true + tol, (T, T_relaxed, T_true)


def test_yaw_and_joint_velocity_limits_bound_a_pure_turn():
    """A vehicle turning in place: ψ is limited by the yaw-rate relaxation, a joint path by its
    velocity limit; the optimum is the slower coordinate at its limit throughout (less the
    caps near the ends, where the path speed vanishes)."""
    vm = model("quad_1dof")
    b = np.array([0.0] * 5 + [1.0] * 5)
    ctrl = np.zeros((1, 10, 5))
    ctrl[0, :, 2] = 2.0
    ctrl[0, :, 3] = 2.0 * b
    ctrl[0, :, 4] = 0.2 + 0.5 * b
    path = PiecewisePath(ctrl, np.array([0.0, 1.0]))
    w = np.array([1.0, 1.0, 0.7])
    limits = Limits(None, np.full(3, 1e3), w, TILT)
    T = toppra_duration(vm, path, TILT, limits=limits)
    T_yaw = 2.0 / yaw_rate_bound(w, TILT)
    T_joint = 0.5 / float(vm.eta_vel[0])
    # ψ at its rate limit all along is a cruise at constant rate: a velocity-only problem has
    # no acceleration limit except through thrust/tilt, which a turn in place does not engage
    assert T == pytest.approx(max(T_yaw, T_joint), rel=0.02, abs=CAPS_COST)


@pytest.mark.parametrize("travel", [0.5, -0.5])
def test_each_side_of_an_asymmetric_joint_velocity_limit_bounds_its_own_direction(travel):
    """The first arm joint (column 4 of the flat outputs) of quad_1dof given velocity limits
    [−1, 4] rad/s: a pure joint move (the CoM held, so thrust and tilt stay at hover) is a
    velocity-only problem, whose optimum is the travel over the limit of its direction (the
    path is monotone): 0.125 s forward, 0.5 s back. TOPPRA's duration, less what its ṡ/s̈ caps
    may cost, is a lower bound: never above that optimum beyond the collocation's error on 201
    points (1e-3 of it), and below it by at most the caps' cost."""
    import dataclasses

    desc = model("quad_1dof").desc
    j = dataclasses.replace(desc.joints[0], velocity_min=-1.0, velocity=4.0)
    vm = VehicleModel(dataclasses.replace(desc, joints=(j,)))
    assert list(vm.eta_vel_lo) == [-1.0] and list(vm.eta_vel_hi) == [4.0]
    b = np.array([0.0] * 5 + [1.0] * 5)
    ctrl = np.zeros((1, 10, 5))
    ctrl[0, :, 2] = 2.0
    ctrl[0, :, 4] = 0.2 + travel * b
    path = PiecewisePath(ctrl, np.array([0.0, 1.0]))
    exact = abs(travel) / (4.0 if travel > 0 else 1.0)
    T = toppra_duration(vm, path, TILT, limits=Limits(None, np.full(3, 1e3), np.full(3, 3.0), TILT))
    assert exact - CAPS_COST - 1e-3 * exact <= T <= exact * (1 + 1e-3), (T, exact)


def test_the_path_toppra_sees_is_the_flat_path():
    """TOPPRA's geometric-path interface (toppra.interpolator.AbstractGeometricPath): called
    with a scalar s it returns one vector of dof values, with an array one row per s; order d
    is the d-th derivative in s; dof and path_interval describe the unit-time path. Checked
    against a closed form: a degree-2 Bernstein piece with control points 0, 0, 1 is s²."""
    from amplan.plan.toppra_bound import _path_class

    ctrl = np.zeros((1, 3, 5))
    ctrl[0, 2, :] = [1.0, 2.0, 3.0, 4.0, 5.0]    # column c: (c + 1) s²
    fp = _path_class()(PiecewisePath(ctrl, np.array([0.0, 1.0])))
    scale = np.arange(1.0, 6.0)
    assert fp.dof == 5 and list(fp.path_interval) == [0.0, 1.0]
    for s in (0.3, np.float64(0.3), np.array(0.3), 1):
        got = fp(s)
        assert got.shape == (5,)
        np.testing.assert_allclose(got, scale * float(s) ** 2, atol=1e-14)
    np.testing.assert_allclose(fp(0.3, 1), scale * 0.6, atol=1e-13)
    grid = np.array([0.0, 0.25, 1.0])
    np.testing.assert_allclose(fp(grid), np.outer(grid ** 2, scale), atol=1e-14)
    np.testing.assert_allclose(fp([0.0, 0.5], 2), np.full((2, 5), 2.0) * scale, atol=1e-12)


# ------------------------------------------------------------------------ 2. relaxations

def _rows(vm, tilt: float):
    """(F, h) of the thrust-ball and tilt-cone rows, as toppra_duration builds them."""
    cons = _cone_constraint(float(vm.f_max.sum()) / vm.m_t,
                            math.tan(math.acos(math.cos(tilt) ** 2)))
    path = _path_class()(_line(vm, [1.0, 0.0, 0.0], 1.0))
    _, _, c, F, h, ubound, xbound = cons.compute_constraint_params(path, np.linspace(0, 1, 3))
    np.testing.assert_allclose(c, np.tile([0.0, 0.0, G], (3, 1)))
    assert np.all(ubound[:, 0] < 0) and np.all(ubound[:, 1] > 0) and np.all(xbound[:, 0] == 0)
    return F, h


@pytest.mark.parametrize("tilt", [0.2, TILT, 1.0])
def test_thrust_and_tilt_rows_contain_every_true_attitude_and_thrust(tilt):
    """Any attitude with |roll|, |pitch| ≤ tilt (corners included) and any thrust in
    (0, Σ f_max] gives A = p̈_ec + g e3 = (f/m) z_b that satisfies every row F·A ≤ h."""
    vm = model("am4dof_camera")
    F, h = _rows(vm, tilt)
    rng = np.random.default_rng(7)
    n = 4000
    rp = rng.uniform(-tilt, tilt, size=(n, 2))
    rp[:16] = tilt * np.array([[i, j] for i in (-1, 1) for j in (-1, 1)] * 4)  # the corners
    yaw = rng.uniform(-math.pi, math.pi, n)
    f = rng.uniform(0.0, 1.0, n) * float(vm.f_max.sum())
    f[:8] = float(vm.f_max.sum())
    z = Rotation.from_euler("ZYX", np.column_stack([yaw, rp[:, 1], rp[:, 0]])).as_matrix()[:, :, 2]
    A = (f / vm.m_t)[:, None] * z
    assert np.max(A @ F.T - h) <= 1e-9
    # the rows are not looser than they need be: the corners touch the cone rows (within the
    # polygon's 32-sided discretization) and full thrust straight up touches the ball rows
    cone = h == 0
    corner = A[0] / np.linalg.norm(A[0])
    assert np.max(F[cone] @ corner) >= -(1 - math.cos(math.pi / 32)) * 2
    up = np.array([0.0, 0.0, float(vm.f_max.sum()) / vm.m_t])
    assert np.max(F[~cone] @ up - h[~cone]) >= -(1 - math.cos(math.pi / 4)) * up[2]


def test_tilt_rows_reject_what_no_allowed_attitude_flies():
    """The tilt rows are no looser than a regular 32-gon circumscribing the cone: at height
    A_z the polygon reaches at most κ A_z / cos(π/32) (its circumradius) in any azimuth, so
    just beyond that radius some row is violated, whatever the azimuth."""
    vm = model("am4dof_camera")
    F, h = _rows(vm, TILT)
    kappa = math.tan(math.acos(math.cos(TILT) ** 2))
    rho = kappa / math.cos(math.pi / 32) * (1 + 1e-9)
    az = np.linspace(0, 2 * math.pi, 3600, endpoint=False)
    A = 12.0 * np.column_stack([rho * np.cos(az), rho * np.sin(az), np.ones_like(az)])
    assert np.all(np.max(A @ F.T - h, axis=1) > 0)


def test_yaw_rate_bound_contains_every_allowed_body_rate():
    """ψ̇ of an attitude with |roll|, |pitch| ≤ t turning at |ω_i| ≤ ω_max,i, by finite
    differences of SciPy's ZYX angles of R·exp([ω]× dt), stays within the bound; at the
    worst corner (pitch = t, ω_y = ω_y,max, ω_z = ω_z,max) it reaches the true supremum."""
    t = TILT
    wmax = np.array([1.2, 0.9, 0.6])
    bound = yaw_rate_bound(wmax, t)
    rng = np.random.default_rng(3)
    dt = 1e-6
    worst = 0.0
    best_roll = min(t, math.atan2(wmax[1], wmax[2]))
    samples = [(np.array([best_roll, t]), wmax * [1, 1, 1])] + \
        [(rng.uniform(-t, t, 2), rng.uniform(-1, 1, 3) * wmax) for _ in range(3000)]
    for (roll, pitch), w in samples:
        R0 = Rotation.from_euler("ZYX", [rng.uniform(-3, 3), pitch, roll]).as_matrix()
        K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        a = Rotation.from_matrix(R0 @ expm(-K * dt)).as_euler("ZYX")[0]
        b = Rotation.from_matrix(R0 @ expm(K * dt)).as_euler("ZYX")[0]
        rate = abs(math.remainder(b - a, 2 * math.pi)) / (2 * dt)
        assert rate <= bound * (1 + 1e-6), (roll, pitch, w, rate, bound)
        worst = max(worst, rate)
    # the true supremum (ZYX: ψ̇ = (ω_y sin φ + ω_z cos φ)/cos θ) at pitch = t, over the roll:
    # the sampled corner reaches it, and the bound (cos φ ≤ 1) is above it
    phi = np.linspace(-t, t, 20001)
    sup = float(np.max(wmax[1] * np.sin(phi) + wmax[2] * np.cos(phi))) / math.cos(t)
    assert sup <= bound
    assert worst == pytest.approx(sup, rel=1e-3)
    # and all the bound gives away is that step: ω_z,max (1 − cos t)/cos t at most
    assert bound - sup <= wmax[2] * (1 - math.cos(t)) / math.cos(t) + 1e-12


def test_thrust_ball_directions_cover_the_sphere():
    """The thrust ball's outer polytope has a face normal to each of these directions: they are
    unit vectors, balanced, and every direction of the sphere is within θ_c of one of them, so
    the polytope reaches at most 1/cos θ_c − 1 beyond the ball. A cap of area 4π/n has angular
    radius arccos(1 − 2/n) (0.251 rad for n = 64), which no set of n points can beat; a
    Fibonacci lattice comes within 1.5× of it (θ_c ≤ 0.376 rad: ≤ 7.5 % beyond the ball)."""
    from amplan.plan.toppra_bound import _directions

    n = 64
    D = _directions(n)
    assert D.shape == (n, 3)
    np.testing.assert_allclose(np.linalg.norm(D, axis=1), 1.0, atol=1e-12)
    assert np.linalg.norm(D.mean(axis=0)) < 0.01
    X = np.random.default_rng(0).normal(size=(100_000, 3))
    X /= np.linalg.norm(X, axis=1)[:, None]
    theta_c = float(np.arccos(np.clip((X @ D.T).max(axis=1), -1, 1)).max())
    assert math.acos(1 - 2 / n) <= theta_c <= 1.5 * math.acos(1 - 2 / n)


def test_base_velocity_bound_contains_every_allowed_state():
    """On a real arm path: at each grid point, any attitude and any body rate |ω_i| ≤ ω_max,i,
    the largest ṡ with |ṗ_eb,i| ≤ v_i on every axis (ṗ_eb = p'_ec ṡ − R(ω × c + c' ṡ), c(η)
    from the description's own forward kinematics, c' by finite differences) is at most the
    relaxation's ṡ bound."""
    vm = model("am4dof_camera")
    rng = np.random.default_rng(11)
    ctrl = np.zeros((1, 10, 8))
    ctrl[0, :, :3] = np.array([0.0, 0.0, 2.0]) + rng.normal(size=(10, 3)) * [0.6, 0.6, 0.2]
    ctrl[0, :, 3] = np.linspace(0.0, 1.0, 10)
    mid = 0.5 * (vm.eta_lower + vm.eta_upper)
    ctrl[0, :, 4:] = mid + rng.uniform(-0.5, 0.5, size=(10, 4))
    raw = PiecewisePath(ctrl, np.array([0.0, 1.0]))
    path = _path_class()(raw)
    v = np.array([0.9, 0.7, 0.4])
    wmax = np.array([1.5, 1.5, 0.8])
    cons = _base_velocity_constraint(vm, v, float(np.linalg.norm(wmax)))
    grid = np.linspace(0.02, 0.98, 25)
    xb = cons.compute_constraint_params(path, grid)[6]
    assert np.all(xb[:, 0] == 0)
    sd_bound = np.sqrt(xb[:, 1])
    desc = vm.desc
    h = 1e-6
    closest = np.inf
    for i, s in enumerate(grid):
        d1 = raw.eval(np.array([s]), 1)[0]
        eta = raw.eval(np.array([s]), 0)[0, 4:]
        c = com_offset(desc, eta)
        e_p, e_m = raw.eval(np.array([s + h, s - h]), 0)[:, 4:]
        dc = (com_offset(desc, e_p) - com_offset(desc, e_m)) / (2 * h)
        R = Rotation.random(400, random_state=int(rng.integers(1 << 30))).as_matrix()
        w = rng.uniform(-1, 1, size=(400, 3)) * wmax
        w[:8] = wmax * np.array([[a, b, c_] for a in (-1, 1) for b in (-1, 1) for c_ in (-1, 1)])
        lin = d1[:3][None, :] - np.einsum("nij,j->ni", R, dc)        # ∂ṗ_eb/∂ṡ
        off = -np.einsum("nij,nj->ni", R, np.cross(w, c))             # ω part
        # largest ṡ ≥ 0 with |lin ṡ + off| ≤ v per axis (inf where an axis never binds)
        with np.errstate(divide="ignore", invalid="ignore"):
            top = np.where(np.abs(lin) > 1e-12, (v - np.sign(lin) * off) / np.abs(lin), np.inf)
        feasible_at_rest = np.all(np.abs(off) <= v, axis=1)
        sd_true = np.where(feasible_at_rest, np.min(top, axis=1), 0.0)
        assert np.max(sd_true) <= sd_bound[i] * (1 + 1e-9), (s, np.max(sd_true), sd_bound[i])
        closest = min(closest, float(np.min(sd_bound[i] - sd_true[feasible_at_rest])))
    assert np.isfinite(closest)


# ------------------------------------------------------------------------ 3. boundaries

def test_rest_to_rest_even_on_a_path_moving_at_its_ends(centred):
    """toppra_duration parametrizes from rest to rest whatever the path's own speed at its
    ends: on a line with a linear time law (p' = D û at s = 0 and 1) the optimum is still
    bang-bang from rest, T* = 2 √(D/A), A the brute-force acceleration limit on the line
    where the tilt cone is exact (test 1). A start or end at ṡ = 1 would be D m/s."""
    vm = centred
    u = _corner_direction(TILT)
    D = 1.0
    ctrl = np.zeros((1, 2, 4))
    ctrl[0, :, :3] = np.array([0.0, 0.0, 2.0]) + D * np.array([0.0, 1.0])[:, None] * u
    A = _max_acceleration(u, 0.0, TILT, float(vm.f_max.sum()) / vm.m_t)
    T_star = 2.0 * math.sqrt(D / A)
    T = toppra_duration(vm, PiecewisePath(ctrl, np.array([0.0, 1.0])), TILT,
                        limits=Limits(None, np.full(3, 1e3), np.full(3, 3.0), TILT))
    tol = 0.005 * T_star + CAPS_COST   # one switch of the 201-point grid, and the caps
    assert T is not None and T_star - tol <= T <= T_star + tol, (T, T_star)


@pytest.mark.parametrize("D, vmax", [(4.0, 0.8), (0.3, 0.1)])
def test_base_velocity_relaxation_gives_away_the_body_rate_share_only(D, vmax):
    """quad_boom without arm has its CoM at c = (0.02, 0, −0.01) m in B: ṗ_eb = ṗ_ec − R(ω×c),
    so the relaxation allows |p'_ec,i| ṡ ≤ v_i + ‖ω_max‖‖c‖ (module docstring) and nothing
    more. On the corner line (where the tilt cone is exact) the relaxed problem is then
    bang–coast–bang with V = min_i (v_i + ‖ω_max‖‖c‖)/|û_i|: TOPPRA's duration is that
    closed form, within the tolerance of test 1. The short line (|p'| < 1 m everywhere) has
    its speed limited all the same."""
    vm = model("quad_boom")
    c = np.array([0.02, 0.0, -0.01])
    assert np.allclose(com_offset(vm.desc, np.zeros(0)), c)
    u = _corner_direction(TILT)
    w = np.full(3, 3.0)
    V = float(np.min((vmax + np.linalg.norm(w) * np.linalg.norm(c)) / np.abs(u[:2])))
    A = _max_acceleration(u, 0.0, TILT, float(vm.f_max.sum()) / vm.m_t)
    T_star = _bang_coast_bang(D, A, V)
    T = toppra_duration(vm, _line(vm, u, D), TILT, limits=Limits(None, np.full(3, vmax), w, TILT))
    tol = 3 * 0.005 * T_star + CAPS_COST
    assert T is not None and T_star - tol <= T <= T_star + tol, (T, T_star)


def _weak(vm, max_thrust: float) -> VehicleModel:
    import dataclasses

    rotors = tuple(dataclasses.replace(r, max_thrust=max_thrust) for r in vm.desc.rotors)
    return VehicleModel(dataclasses.replace(vm.desc, rotors=rotors))


def test_no_parametrization_when_the_rotors_cannot_hold_the_hover(caplog):
    """Rotors giving 90 % of the hover thrust: no state of the path is feasible, TOPPRA finds
    nothing with any caps, and the user (-vv) reads each retry and, once, that the
    cross-check is skipped."""
    vm = model("quad_boom")
    weak = _weak(vm, 0.9 * vm.m_t * G / len(vm.desc.rotors))
    caplog.set_level(logging.DEBUG, logger="amplan.plan.toppra_bound")
    T = toppra_duration(weak, _line(weak, [1.0, 0.0, 0.0], 1.0), TILT,
                        limits=Limits(None, np.full(3, 1.0), np.full(3, 3.0), TILT))
    assert T is None
    got = [(r.levelno, r.getMessage()) for r in caplog.records if r.name == "amplan.plan.toppra_bound"]
    assert got == [(logging.DEBUG, f"TOPPRA failed with caps {caps}") for caps in CAPS] + [
        (logging.WARNING,
         "TOPPRA found no parametrization of this path (the cross-check is skipped)")]


def test_a_speed_limit_of_zero_along_the_path_gives_no_duration(centred):
    """A base-velocity limit of 0 on the axis the line runs along (the centred vehicle: no
    body-rate share) allows only ṡ = 0: TOPPRA's profile stays at rest, no finite duration
    exists, and the bound is None rather than infinite."""
    vm = centred
    T = toppra_duration(vm, _line(vm, [1.0, 0.0, 0.0], 1.0), TILT,
                        limits=Limits(None, np.array([0.0, 1e3, 1e3]), np.full(3, 3.0), TILT))
    assert T is None


def test_toppra_errors_become_none_with_a_debug_line(caplog):
    """TOPPRA raising (here on a grid it rejects: not ending at the path's end) is a failed
    cross-check, not a crashed plan: None, and the error in the -vv log."""
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    from amplan.plan.toppra_bound import _solve

    vm = model("quad_boom")
    fp = _path_class()(_line(vm, [1.0, 0.0, 0.0], 1.0))
    cons = [constraint.JointVelocityConstraint(np.full((4, 2), [-1e4, 1e4]))]
    caplog.set_level(logging.DEBUG, logger="amplan.plan.toppra_bound")
    assert _solve(algo, cons, fp, np.linspace(0.0, 0.5, 11)) is None
    assert [r.getMessage() for r in caplog.records if r.name == "amplan.plan.toppra_bound"] == [
        "TOPPRA failed: Invalid manually supplied gridpoints."]


def test_a_nearly_still_com_is_retried_with_smaller_caps(caplog):
    """A joint move with the CoM moving 1 mm (a gripper-only segment): TOPPRA's first caps
    fail (the thrust rows are too badly scaled for its LP), the second succeed; the bound is
    still the joint's travel over its velocity limit (0.125 s, the velocity-only optimum of
    test 1's joint case), less at most what the second caps cost."""
    vm = model("quad_1dof")
    b = np.array([0.0] * 5 + [1.0] * 5)
    ctrl = np.zeros((1, 10, 5))
    ctrl[0, :, 0] = 1e-3 * b
    ctrl[0, :, 2] = 2.0
    ctrl[0, :, 4] = 0.2 + 0.5 * b
    exact = 0.5 / float(vm.eta_vel[0])
    caplog.set_level(logging.DEBUG, logger="amplan.plan.toppra_bound")
    T = toppra_duration(vm, PiecewisePath(ctrl, np.array([0.0, 1.0])), TILT,
                        limits=Limits(None, np.full(3, 1.0), np.full(3, 3.0), TILT))
    assert [r.getMessage() for r in caplog.records if r.name == "amplan.plan.toppra_bound"] == [
        f"TOPPRA failed with caps {CAPS[0]}"]
    assert T is not None
    assert exact - cap_cost(*CAPS[1]) - 1e-3 * exact <= T <= exact * (1 + 1e-3), (T, exact)
    # the arm's swing moves the CoM relative to the base faster than the path moves the CoM
    # (‖c'‖ > |p'_ec,i| on every axis), so ṗ_eb can vanish whatever ṡ: the base-velocity
    # relaxation bounds nothing, however low the limit
    slow = toppra_duration(vm, PiecewisePath(ctrl, np.array([0.0, 1.0])), TILT,
                           limits=Limits(None, np.full(3, 0.01), np.full(3, 0.1), TILT))
    assert slow == pytest.approx(T, rel=1e-9)
