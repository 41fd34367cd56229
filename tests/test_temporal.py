"""The temporal stage (amplan.plan.temporal) against closed forms and an independent check.

Paths are rest-to-rest straight moves h(u)·L with h the degree-7 Bernstein step (control points
0, 0, 0, 0, 1, 1, 1, 1: hover at both ends), whose derivatives are written here:
    h'(u) = 7·B₃⁶(u)        (peak 7·20/64 = 2.1875 at u = ½)
    h''(u) = 420·u²(1 − u)²(1 − 2u)
On a vehicle without arm and with its CoM at the base origin, the base moves as σ, the attitude is
the thrust direction's (pitch = atan(ẍ/g) on a level move along x), so
- base velocity binds at T = L·max h'/v_max,
- tilt binds at T = √(L·max|h''|/(g·tan θ_max)),
and every boundary the searches return is checked on the 1 ms grid with SegmentConstraints alone
(T feasible on the dense samples, T − 1 ms not): the search's own caches are not the oracle.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from amplan.errors import InfeasibleError
from amplan.mission.types import Limits
from amplan.plan import temporal as tp
from amplan.plan.constraints import Evaluation, Margin, SegmentConstraints, control_samples
from amplan.plan.lemma2 import presolve_thrust
from amplan.plan.poly import PiecewisePath
from amplan.vehicle import VehicleModel
from amplan.vehicle.loader import parse_vehicle
from amplan.yamlio import parse_yaml

from conftest import G, ROOT, com_offset, model

STEP = np.array([0.0, 0, 0, 0, 1, 1, 1, 1])
RATE = 25.0
MS = 1e-3


def quad(com=(0.0, 0.0, 0.0), mass=1.9) -> VehicleModel:
    text = f"""
name: sym4
base: {{mass: {mass}, com: {list(com)}, inertia: [0.02, 0.02, 0.035]}}
rotors: {{layout: x, count: 4, arm_length: 0.22, max_thrust: 12.0, moment_ratio: 0.015}}
tool: {{parent: base, origin: {{xyz: [0.1, 0, 0]}}}}
d_am: [0.4, 0.4, 0.2]
"""
    return VehicleModel(parse_vehicle(parse_yaml(text, "sym4.yaml")))


def move(delta, n_out=4, start=(0.0, 0.0, 1.5, 0.0)) -> PiecewisePath:
    """One piece: σ = start + h(u)·delta (delta over all n_out flat outputs)."""
    start = np.r_[start, np.zeros(n_out - len(start))]
    ctrl = start + STEP[:, None] * np.asarray(delta, float)[None, :]
    return PiecewisePath(ctrl[None], np.array([0.0, 1.0]))


def h1(u):
    return 7 * 20 * u ** 3 * (1 - u) ** 3


def h2(u):
    return 420 * u ** 2 * (1 - u) ** 2 * (1 - 2 * u)


def limits(v=0.5, tilt=0.8, rate=6.0) -> Limits:
    return Limits(corridor=None, base_velocity=np.full(3, v), body_rate=np.full(3, rate),
                  tilt=tilt)


def boundary_by_evaluation(sc, path, T):
    """T on the 1 ms grid is a boundary: feasible on the 10× dense samples, T − 1 ms not."""
    ok = sc.evaluate(path, T, control_samples(T, RATE, tp.DENSE)).feasible
    below = T - MS
    s_b = np.union1d(control_samples(below, RATE, tp.DENSE),
                     np.linspace(0, 1, tp.MIN_DENSE_SAMPLES))
    ev_b = sc.evaluate(path, below, s_b)
    return ok, ev_b


def test_velocity_bound_move_ends_at_the_closed_form():
    vm = quad()
    L, v = 2.0, 0.5
    path = move([L, 0, 0, 0])
    sc = SegmentConstraints(vm, limits(v=v), None)
    T_star = L * 2.1875 / v                                   # 8.75 s
    res = tp.solve(vm, sc, path, RATE, "optimal", "w1")
    assert abs(res.T - T_star) <= MS + 1e-9
    assert round(res.T / MS) == math.ceil(T_star / MS - 1e-6)
    ok, below = boundary_by_evaluation(sc, path, res.T)
    assert ok and not below.feasible and below.binding == "base_velocity"
    assert res.binding == "base_velocity"
    assert res.T_presolve >= res.T - 1e-12 and res.T_lower == 0.0
    assert res.evaluation.feasible and res.iterations > 0
    assert res.evaluation.t.max() == pytest.approx(res.T, abs=1e-12)
    # the velocity-limit estimate is the same closed form on the unit grid (peak at u = ½)
    assert tp.rate_estimate(vm, sc, path) == pytest.approx(T_star, rel=1e-12)
    pre = tp.solve(vm, sc, path, RATE, "presolve", "w1")
    assert pre.T == pytest.approx(res.T_presolve, abs=1e-12)
    assert pre.T >= res.T and sc.evaluate(path, pre.T,
                                          control_samples(pre.T, RATE, tp.DENSE)).feasible


def test_tilt_bound_short_move_ends_at_the_closed_form():
    """A short move (< 40 control periods: searched on the dense samples directly)."""
    vm = quad()
    L, tilt = 0.1, 0.05
    path = move([L, 0, 0, 0])
    sc = SegmentConstraints(vm, limits(v=5.0, tilt=tilt), None)
    u = np.linspace(0, 1, 200001)
    T_star = math.sqrt(L * np.abs(h2(u)).max() / (G * math.tan(tilt)))
    res = tp.solve(vm, sc, path, RATE, "optimal", "w1")
    assert T_star * RATE < tp.REFINE_MIN_PERIODS
    assert abs(res.T - T_star) <= MS + 1e-6
    ok, below = boundary_by_evaluation(sc, path, res.T)
    assert ok and not below.feasible and res.binding == "tilt"
    # eq. (18) on the 201-point unit grid: |ẍ|/T² ≤ g tan θ (thrust not binding here)
    grid = np.linspace(0, 1, 201)
    assert tp.presolve_bound(vm, sc, path) == pytest.approx(
        math.sqrt(L * np.abs(h2(grid)).max() / (G * math.tan(tilt))), rel=1e-12)


def test_presolve_bound_thrust_roots_of_a_vertical_move():
    """Up and down moves: Lemma 2's interval [F_lo, F_hi] (per unit mass) bounds g + z̈:
    up, g + L·h''/T² ≤ F_hi/m gives 1/T² ≤ (F_hi/m − g)/(L·max h''); down, g − L·|h''|/T² ≥
    F_lo/m gives 1/T² ≤ (g − F_lo/m)/(L·max|h''|), and the tilt cone (a_z < 0 tilts it)
    1/T² ≤ g/(L·max|h''|) — the smallest is the bound."""
    grid = np.linspace(0, 1, 201)
    a = np.abs(h2(grid)).max()                      # h'' is odd about ½: same peak both ways
    boom = model("quad_boom")                       # Lemma 2: [20.7, 51.3] N for 2.8 kg
    for L, vm in ((1.5, quad()), (-1.5, quad()), (8.0, quad()), (1.5, quad(mass=3.5)),
                  (1.5, boom), (-1.5, boom),        # 3.5 kg, the boom: F_hi/m − g < g binds
                  (0.1, quad(mass=3.5)), (-0.1, boom)):   # |z̈| < 1 m/s² at T = 1 s
        lo, hi = presolve_thrust(vm).interval
        path = move([0, 0, L, 1.0])                 # with a yaw turn: ψ'' is no acceleration
        sc = SegmentConstraints(vm, limits(tilt=0.3), None)
        x_up = (hi / vm.m_t - G) / (abs(L) * a)
        x_down = (G - max(lo, 0.0) / vm.m_t) / (abs(L) * a)
        x_tilt = G / (abs(L) * a)
        want = 1 / math.sqrt(min(x_up, x_down, x_tilt))
        assert tp.presolve_bound(vm, sc, path) == pytest.approx(want, rel=1e-9), L
    # a turn in place has no CoM acceleration: eq. (18) bounds nothing (the yaw rate is left
    # to the search)
    assert tp.presolve_bound(quad(), SegmentConstraints(quad(), limits(), None),
                             move([0, 0, 0, 2.0])) == 0.0


def asymmetric_gripper() -> VehicleModel:
    text = (ROOT / "plants" / "am3dof_gripper.yaml").read_text()
    text = text.replace("velocity: 5.5, effort: 6.0}", "velocity: [-0.4, 0.9], effort: 6.0}", 1)
    return VehicleModel(parse_vehicle(parse_yaml(text, "asym.yaml")))


def test_joint_velocity_lower_bound_each_way_by_its_own_limit():
    """η̇ = η'/T within [−0.4, 0.9] rad/s: T ≥ max η'/0.9 up, max |η'|/0.4 down."""
    vm = asymmetric_gripper()
    sc = SegmentConstraints(vm, limits(), None)
    for d, lim in ((1.0, 0.9), (-0.4, 0.4)):
        delta = np.zeros(4 + vm.k)
        delta[4] = d
        path = move(delta, 4 + vm.k, start=(0.0, 0.0, 1.5, 0.0, 0.5))
        want = abs(d) * 2.1875 / lim
        assert tp.lower_bound(vm, path) == pytest.approx(want, rel=1e-12)
        assert tp.rate_estimate(vm, sc, path) >= want - 1e-12
    assert tp.lower_bound(quad(), move([1, 0, 0, 0])) == 0.0


def camera_arm(yawing_shoulder: bool) -> VehicleModel:
    """am4dof_camera, or with its shoulder turned into a yaw joint (axis z_b): then the arm swings
    sideways and the CoM has a y component and a y velocity (the plant's arm moves in its xz-plane
    only)."""
    if not yawing_shoulder:
        return model("am4dof_camera")
    text = (ROOT / "plants" / "am4dof_camera.yaml").read_text()
    old = "- name: shoulder_pitch\n      type: revolute\n      axis: [0, 1, 0]"
    assert old in text
    text = text.replace(old, "- name: shoulder_pitch\n      type: revolute\n      axis: [0, 0, 1]")
    return VehicleModel(parse_vehicle(parse_yaml(text, "yaw_shoulder.yaml")))


@pytest.mark.parametrize("yawing_shoulder", [False, True])
def test_rate_estimate_of_a_yawing_offset_com(yawing_shoulder):
    """Hover attitude: p_eb = p_ec − Rz(ψ) c(η), so ṗ_eb = (σ_p' − d/ds[Rz(ψ) c])/T; the yaw
    rate ψ'/T against ω_z,max. Written here with c from the forward kinematics of conftest
    and its s-derivative by central differences."""
    vm = camera_arm(yawing_shoulder)
    sc = SegmentConstraints(vm, limits(v=0.4, rate=0.7), None)
    delta = np.r_[0.3, -0.2, 0.1, 1.2, 0.3, -0.5, 0.2, 0.4][:4 + vm.k]
    path = move(delta, 4 + vm.k, start=(0.0, 0.0, 1.5, 0.2, 0.1, 0.3, -0.2, 0.0))
    grid = np.linspace(0, 1, 201)
    d0, d1 = path.eval(grid, 0), path.eval(grid, 1)
    hs = 1e-6

    def rc(s):
        x = path.eval(np.array([s]), 0)[0]
        c = com_offset(vm.desc, x[4:])
        ps = x[3]
        return np.array([[math.cos(ps), -math.sin(ps), 0], [math.sin(ps), math.cos(ps), 0],
                         [0, 0, 1]]) @ c

    drc = np.array([(rc(min(s + hs, 1.0)) - rc(max(s - hs, 0.0))) /
                    (min(s + hs, 1.0) - max(s - hs, 0.0)) for s in grid])
    v = d1[:, :3] - drc
    want = max(np.max(np.abs(v) / 0.4), np.max(np.abs(d1[:, 3])) / 0.7,
               tp.lower_bound(vm, path))
    assert tp.rate_estimate(vm, sc, path) == pytest.approx(want, rel=1e-6)
    assert d0.shape == (201, 4 + vm.k)
    # each part alone: the base velocity where the yaw rate and the joints are far from their
    # limits, per axis (only that axis limited); the yaw rate where the base is
    for axis in range(3):
        vlim = np.full(3, 1e3)
        vlim[axis] = 0.05
        fast = SegmentConstraints(vm, Limits(None, vlim, np.full(3, 1e3), 0.8), None)
        assert np.max(np.abs(v[:, axis])) / 0.05 > 10 * tp.lower_bound(vm, path)
        assert tp.rate_estimate(vm, fast, path) == pytest.approx(
            np.max(np.abs(v[:, axis])) / 0.05, rel=1e-6), axis
    turn = SegmentConstraints(vm, Limits(None, np.full(3, 1e3), np.array([1e3, 1e3, 0.01]), 0.8),
                              None)
    assert tp.rate_estimate(vm, turn, path) == pytest.approx(
        np.max(np.abs(d1[:, 3])) / 0.01, rel=1e-9)


@pytest.mark.parametrize("T_guess", [5.0, 8.0, 12.0])
def test_certify_finds_the_same_boundary_from_any_guess(T_guess):
    vm = quad()
    path = move([2.0, 0, 0, 0])
    sc = SegmentConstraints(vm, limits(v=0.5), None)
    res = tp.certify(sc, path, RATE, T_guess, T_cap=20.0)
    assert res.T == pytest.approx(8.75, abs=MS + 1e-9)
    assert res.binding == "base_velocity" and res.T_presolve == 20.0 and res.T_lower == 0.0
    ok, below = boundary_by_evaluation(sc, path, res.T)
    assert ok and not below.feasible
    # a longer duration the objective prefers is taken; a cap below the boundary: None
    slow = tp.certify(sc, path, RATE, T_guess, T_cap=20.0, T_objective=11.2504)
    assert slow.T == pytest.approx(11.251, abs=1e-9)
    assert tp.certify(sc, path, RATE, T_guess, T_cap=8.0) is None


@pytest.mark.parametrize("T_guess", [2.0, 3.0, 8.0, 12.0])
def test_certify_descends_from_a_guess_far_above_the_boundary(T_guess):
    """A tilt-bound move whose boundary (2.764 s) lies far below a feasible guess: the
    descent by steps of 1, 2, 4 … ms must not stop above it (it once stopped where the next
    step would pass 2 ms: at 3.905 s from 8 s)."""
    vm = quad()
    path = move([1.0, 0, 0, 0])
    sc = SegmentConstraints(vm, limits(v=0.8, tilt=0.1), None)
    u = np.linspace(0, 1, 200001)
    T_star = math.sqrt(1.0 * np.abs(h2(u)).max() / (G * math.tan(0.1)))
    res = tp.certify(sc, path, RATE, T_guess, T_cap=20.0)
    assert abs(res.T - T_star) <= MS + 1e-6 and res.binding == "tilt"
    ok, below = boundary_by_evaluation(sc, path, res.T)
    assert ok and not below.feasible


def test_a_joint_beyond_its_limit_is_infeasible_at_any_duration():
    """The path ends 0.1 rad beyond the shoulder's upper limit (at rest: slowing down cannot
    help): infeasible, naming the waypoint, the joint and 0.1 rad."""
    vm = asymmetric_gripper()
    sc = SegmentConstraints(vm, limits(), None)
    delta = np.zeros(4 + vm.k)
    delta[4] = vm.eta_upper[0] + 0.1 - 0.5
    path = move(delta, 4 + vm.k, start=(0.0, 0.0, 1.5, 0.0, 0.5))
    with pytest.raises(InfeasibleError) as ei:
        tp.solve(vm, sc, path, RATE, "optimal", "reach")
    e = ei.value
    assert e.waypoint == "reach" and e.constraint == "joint_position"
    assert "joint 'shoulder_pitch' goes 0.1 rad beyond its upper limit" in e.detail
    assert f"at T = {tp.T_MAX:.0f} s" in e.detail and "the path leaves the joint limits" in e.detail


def test_violation_texts_in_physical_units():
    """value = limit·(1 − margin) for rate and input limits; the normalized margin −0.25 is a
    quarter of the limit beyond it."""
    vm = asymmetric_gripper()
    lim = limits(v=0.5, tilt=0.2, rate=2.0)
    sc = SegmentConstraints(vm, lim, None)
    ev = Evaluation(4.0, np.linspace(0, 4.0, 5), {}, None)

    def text(name, label, value=-0.25):
        return tp._violation(sc, None, ev, name, Margin(value, 2, label))

    tmax = vm.desc.body_torque_max
    assert text("joint_torque", "elbow_pitch") == \
        "joint 'elbow_pitch' needs 7.5 N·m, limit 6 N·m"
    assert text("joint_velocity", "elbow_pitch") == \
        "joint 'elbow_pitch' needs 6.88 rad/s, limit 5.5 rad/s"
    assert text("joint_velocity", "shoulder_pitch") == \
        ("joint 'shoulder_pitch' goes 0.25 of a limit beyond its velocity limits "
         "[-0.4, 0.9] rad/s")
    assert text("joint_torque", "gripper_finger") == \
        "joint 'gripper_finger' needs 10 N, limit 8 N"
    assert text("joint_velocity", "gripper_finger") == \
        "joint 'gripper_finger' needs 0.125 m/s, limit 0.1 m/s"
    half = (vm.eta_upper[3] - vm.eta_lower[3]) / 2          # 0.02 m
    assert text("joint_position", "gripper_finger lower") == \
        f"joint 'gripper_finger' goes {0.25 * half:.3g} m beyond its lower limit"
    assert text("joint_position", "nonexistent upper") == "nonexistent upper"
    assert text("body_torque", "z") == \
        f"the base needs {tmax[2] * 1.25:.3g} N·m about z_b, limit {tmax[2]:.3g} N·m"
    assert text("body_rate", "y") == "body rate about y_b 2.5 rad/s, limit 2 rad/s"
    assert text("base_velocity", "x") == "x velocity 0.625 m/s, limit 0.5 m/s"
    assert text("tilt", "pitch") == "pitch 0.25 rad, limit 0.2 rad"
    ft = vm.f_max.sum()                                        # 72 N
    assert text("total_thrust", "max") == f"total thrust 90 N, allowed (0, {ft:.3g}] N"
    # the min side's margin is f_t/Σf_max itself: −0.25 is a thrust of −18 N (pulling down)
    assert text("total_thrust", "min") == f"total thrust -18 N, allowed (0, {ft:.3g}] N"
    assert text("rotor_thrust", "rotor 2 max") == "rotor 2 needs 22.5 N, allowed [0, 18] N"
    assert text("tilt", "pitch", -np.inf) == "pitch"
    assert text("corridor", "x upper (base)") == "x upper (base)"     # no boxes
    assert text("body_torque", "x") == \
        f"the base needs {tmax[0] * 1.25:.3g} N·m about x_b, limit {tmax[0]:.3g} N·m"
    assert text("body_rate", "x") == "body rate about x_b 2.5 rad/s, limit 2 rad/s"
    assert text("joint_position", "shoulder_pitch upper") == \
        (f"joint 'shoulder_pitch' goes {0.25 * (vm.eta_upper[0] - vm.eta_lower[0]) / 2:.3g} "
         f"rad beyond its upper limit")
    # an asymmetric effort range [−6, 2] N·m
    weak = VehicleModel(parse_vehicle(parse_yaml((ROOT / "plants" / "am3dof_gripper.yaml")
                                                 .read_text().replace(
        "velocity: 5.5, effort: 6.0}", "velocity: 5.5, effort: [-6.0, 2.0]}", 1), "w.yaml")))
    sw = SegmentConstraints(weak, lim, None)
    assert tp._violation(sw, None, ev, "joint_torque", Margin(-0.25, 2, "shoulder_pitch")) == \
        ("joint 'shoulder_pitch' goes 0.25 of a limit beyond its effort limits [-6, 2] N·m")


def test_violation_texts_name_each_axis_by_its_own_limit():
    """Per-axis limits that differ on every axis: each component's text takes its own axis's
    limit (x, y, z of the base velocity, the body rate and the body torque)."""
    text = (ROOT / "plants" / "quad_boom.yaml").read_text()
    assert "body_torque_max: [1.0, 1.0, 0.15]" in text
    vm = VehicleModel(parse_vehicle(parse_yaml(
        text.replace("body_torque_max: [1.0, 1.0, 0.15]", "body_torque_max: [1.0, 2.0, 0.15]"),
        "boom.yaml")))
    lim = Limits(corridor=None, base_velocity=np.array([0.5, 0.6, 0.7]),
                 body_rate=np.array([2.0, 3.0, 4.0]), tilt=0.8)
    sc = SegmentConstraints(vm, lim, None)
    ev = Evaluation(4.0, np.linspace(0, 4.0, 5), {}, None)
    tmax = vm.desc.body_torque_max
    np.testing.assert_array_equal(tmax, [1.0, 2.0, 0.15])
    for i, axis in enumerate("xyz"):
        v, w = lim.base_velocity[i], lim.body_rate[i]
        assert tp._violation(sc, None, ev, "base_velocity", Margin(-0.5, 2, axis)) == \
            f"{axis} velocity {1.5 * v:.3g} m/s, limit {v:.3g} m/s"
        assert tp._violation(sc, None, ev, "body_rate", Margin(-0.5, 2, axis)) == \
            f"body rate about {axis}_b {1.5 * w:.3g} rad/s, limit {w:.3g} rad/s"
        assert tp._violation(sc, None, ev, "body_torque", Margin(-0.5, 2, axis)) == \
            (f"the base needs {1.5 * tmax[i]:.3g} N·m about {axis}_b, limit {tmax[i]:.3g} N·m")


def test_corridor_violation_names_the_box_of_its_piece():
    """A corridor margin of −0.25 at a sample in the second piece: a quarter of that box's
    half-width beyond it, on the labelled side and body."""
    from amplan.mission.types import Box

    vm = quad()
    boxes = (Box(np.array([-1.0, -1.0, 0.5]), np.array([1.0, 1.0, 2.5])),
             Box(np.array([0.0, -2.0, 0.5]), np.array([3.0, 2.0, 2.5])))
    sc = SegmentConstraints(vm, limits(), boxes)
    path = PiecewisePath(np.zeros((2, 8, 4)), np.array([0.0, 0.4, 1.0]))
    ev = Evaluation(5.0, np.linspace(0.0, 5.0, 11), {}, None)
    # sample 6: t = 3 s, s = 0.6, the second piece: box 2, half-width 1.5 m on x, 2 m on y
    assert tp._violation(sc, path, ev, "corridor", Margin(-0.25, 6, "x upper (base)")) == \
        "the vehicle's base leaves corridor box 2 by 0.375 m on x upper"
    assert tp._violation(sc, path, ev, "corridor", Margin(-0.25, 1, "y lower (tool)")) == \
        "the vehicle's tool leaves corridor box 1 by 0.250 m on y lower"
    zero = Evaluation(0.0, np.zeros(1), {}, None)
    assert tp._violation(sc, path, zero, "corridor", Margin(-0.1, 0, "z lower (base)")) == \
        "the vehicle's base leaves corridor box 1 by 0.100 m on z lower"
    # a segment shorter than 1 s: s = t/T = 0.6 is still the second piece
    short = Evaluation(0.8, np.linspace(0.0, 0.8, 11), {}, None)
    assert tp._violation(sc, path, short, "corridor", Margin(-0.25, 6, "x upper (base)")) == \
        "the vehicle's base leaves corridor box 2 by 0.375 m on x upper"
    # a label without a body is the base's
    assert tp._violation(sc, path, ev, "corridor", Margin(-0.25, 6, "y lower")) == \
        "the vehicle's base leaves corridor box 2 by 0.500 m on y lower"
    # one box for a path of two pieces: that box, wherever the sample; a 0.4 m wide box
    one = SegmentConstraints(vm, limits(), (Box(np.array([-0.2, -1.0, 0.5]),
                                                np.array([0.2, 1.0, 2.5])),))
    assert tp._violation(one, path, ev, "corridor", Margin(-0.25, 6, "x lower (tool)")) == \
        "the vehicle's tool leaves corridor box 1 by 0.050 m on x lower"
    # without boxes (no corridor: nothing to measure against) the label alone, path or not
    free = SegmentConstraints(vm, limits(), None)
    assert tp._violation(free, path, ev, "corridor", Margin(-0.25, 6, "x upper (base)")) == \
        "x upper (base)"


def test_infeasible_message_names_sample_time_and_hint():
    vm = asymmetric_gripper()
    sc = SegmentConstraints(vm, limits(), None)
    ev = Evaluation(600.0, np.linspace(0, 600.0, 7),
                    {"tilt": Margin(0.3, 0, "roll"),
                     "joint_torque": Margin(-0.5, 4, "elbow_pitch")}, None)
    e = tp._infeasible("grasp", ev, sc, None, "the slowest considered: at least 600 s")
    assert e.waypoint == "grasp" and e.constraint == "joint_torque"
    assert e.detail == ("violated even at T = 600 s (the slowest considered: at least 600 s): "
                        "joint 'elbow_pitch' needs 9 N·m, limit 6 N·m (elbow_pitch margin -0.5) "
                        "at t = 400.00 s (s = 0.667 of the segment): " + tp._HINTS["joint_torque"])
    e = tp._infeasible("grasp", ev, None, None, "the slowest considered: 100000 samples at 25 Hz")
    assert e.detail.startswith("violated even at T = 600 s (the slowest considered: 100000 "
                               "samples at 25 Hz): (elbow_pitch margin -0.5) at t = 400.00 s")
    assert e.detail.endswith("split the move with intermediate waypoints, or lower rate_hz, "
                             "to fly it slower")
    odd = Evaluation(600.0, np.linspace(0, 600.0, 7), {"base_velocity": Margin(-0.1, 6, "x")},
                     None)
    assert tp._infeasible("w", odd).detail == (
        "violated even at T = 600 s (slowest considered): (x margin -0.1) at t = 600.00 s "
        "(s = 1.000 of the segment): slowing down does not help")
    # a corridor violation is measured in its piece's box (the path and the samples' times)
    from amplan.mission.types import Box

    boxes = (Box(np.array([-1.0, -1.0, 0.5]), np.array([1.0, 1.0, 2.5])),
             Box(np.array([0.0, -2.0, 0.5]), np.array([3.0, 2.0, 2.5])))
    path = PiecewisePath(np.zeros((2, 8, 4)), np.array([0.0, 0.4, 1.0]))
    out = Evaluation(600.0, np.linspace(0, 600.0, 7),
                     {"corridor": Margin(-0.25, 5, "x upper (tool)")}, None)
    e = tp._infeasible("w", out, SegmentConstraints(quad(), limits(), boxes), path,
                       "the slowest considered: at least 600 s")
    assert e.constraint == "corridor" and e.detail == (
        "violated even at T = 600 s (the slowest considered: at least 600 s): the vehicle's "
        "tool leaves corridor box 2 by 0.375 m on x upper (x upper (tool) margin -0.25) at "
        "t = 500.00 s (s = 0.833 of the segment): " + tp._HINTS["corridor"])


def test_slowest_duration_three_regimes():
    assert tp.slowest_duration(100.0, 25.0) == (600.0, "the slowest considered: at least 600 s")
    T, why = tp.slowest_duration(500.0, 25.0)         # 4 × 500 s, within 100 000 samples
    assert T == 2000.0 and why == ("the slowest considered: 4 × the velocity-limit estimate "
                                   "500 s")
    T, why = tp.slowest_duration(2000.0, 25.0)        # 8000 s > 100 000 / 25 Hz = 4000 s
    assert T == 4000.0 and why == "the slowest considered: 100000 samples at 25 Hz"
    T, why = tp.slowest_duration(5000.0, 500.0)       # the budget is 200 s < 600 s
    assert T == 600.0 and why.endswith("100000 samples at 500 Hz")


def test_refine_intervals_flag_where_a_margin_can_dip():
    """A margin μ(s) = (s − 0.43)² + 0.3 sampled at 0, 0.1, … 1: its minimum between the
    samples 0.4 and 0.5 is below both, so that period is looked inside (and its neighbours,
    the second differences being taken there too); a constant margin nowhere; one within
    REFINE_ABS of 0 with curvature everywhere; anything non-finite or short: all."""
    s = np.linspace(0, 1, 11)
    mu = (s - 0.43) ** 2 + 0.3
    flags = tp.refine_intervals({"tilt": mu}, 11)
    assert flags.shape == (10,) and flags[4]
    assert not flags[0] and not flags[9]
    assert not tp.refine_intervals({"tilt": np.full(11, 0.5)}, 11).any()
    near = (s - 0.43) ** 2 * 1e-4 + 0.5e-3
    assert tp.refine_intervals({"tilt": near}, 11).all()
    flat_zero = np.zeros(11)
    assert not tp.refine_intervals({"joint_position": flat_zero}, 11).any()
    assert tp.refine_intervals({"tilt": np.r_[mu[:-1], np.inf]}, 11).all()
    assert tp.refine_intervals({"tilt": mu[:5]}, 11).all()
    assert tp.refine_intervals({}, 11).all() and tp.refine_intervals({"tilt": mu[:2]}, 2).all()
    assert tp.refine_intervals({"tilt": mu}, 1).shape == (0,)
    # a second, monotone margin adds nothing; the worst of the two decides per period
    both = tp.refine_intervals({"tilt": mu, "body_rate": 1.0 + s}, 11)
    np.testing.assert_array_equal(both, flags)


def test_inside_and_merge():
    s_c = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    s_all = np.linspace(0, 1, 21)
    got = tp._inside(s_all, s_c, np.array([False, True, False, True]))
    np.testing.assert_allclose(got, [0.3, 0.35, 0.4, 0.45, 0.8, 0.85, 0.9, 0.95])
    a = Evaluation(2.0, np.array([0.0, 1.0]), {"tilt": Margin(0.2, 1, "roll"),
                                                "body_rate": Margin(0.5, 0, "x")}, None)
    b = Evaluation(2.0, np.array([0.5, 1.5, 2.0]), {"tilt": Margin(0.1, 2, "pitch"),
                                                     "body_rate": Margin(0.6, 0, "y"),
                                                     "joint_position": Margin(0.9, 1, "j")},
                   None)
    m = tp._merge(a, b)
    np.testing.assert_array_equal(m.t, [0.0, 1.0, 0.5, 1.5, 2.0])
    assert m.margins == {"tilt": Margin(0.1, 4, "pitch"), "body_rate": Margin(0.5, 0, "x"),
                         "joint_position": Margin(0.9, 3, "j")}
    assert m.T == 2.0 and m.kin is None and m.profile is None


def _every_dense_sample(sc, path, T):
    s = np.union1d(control_samples(T, RATE, tp.DENSE), np.linspace(0, 1, tp.MIN_DENSE_SAMPLES))
    return sc.evaluate(path, T, s)


@pytest.mark.parametrize("L", [2.0, 0.4])     # 219 control periods (refined) and 29 (all dense)
def test_dense_check_equals_evaluating_every_dense_sample(L):
    """The search's dense check (only the control periods where a margin can dip, predicted
    from a neighbouring duration, completed later, …) against SegmentConstraints over every
    dense sample: the same feasibility and, when feasible, the same minimum of every
    constraint — in whatever order the searches ask (kinematic first, control rate first,
    a millisecond away from a known dense check)."""
    vm = quad()
    path = move([L, 0.3 * L, 0.0, 0.6])
    sc = SegmentConstraints(vm, limits(v=0.5, tilt=0.1, rate=0.9), None)
    T0 = tp.solve(vm, sc, path, RATE, "optimal", "w").T
    search = tp._Search(sc, path, RATE)
    trials = [(T0, False), (T0, True), (T0 - MS, True), (T0 + MS, False), (T0 + MS, True),
              (T0 + 0.5, True), (T0 + 0.501, True), (0.8 * T0, True), (1.7 * T0, False)]
    search.eval(T0 + 0.5, 1)                      # the control-rate evaluation known first
    for T, with_inputs in trials:
        ev = search.eval(T, tp.DENSE, with_inputs)
        ref = _every_dense_sample(sc, path, T)
        kin = {n: m for n, m in ref.margins.items() if n in tp.KINEMATIC}
        ref_ok = ref.feasible if with_inputs else all(m.value >= -tp.TOL for m in kin.values())
        assert ev.feasible == ref_ok, (T, with_inputs)
        if ref_ok:
            want = ref.margins if with_inputs else kin
            for name, m in want.items():
                assert ev.margins[name].value == pytest.approx(m.value, abs=1e-12), (T, name)
        assert search.ok(T, tp.DENSE, with_inputs) == ref_ok
    assert search.known_infeasible_below(int(round(T0 / MS)), tp.DENSE) == \
        int(round((T0 - MS) / MS))


@pytest.mark.parametrize("L,kw", [(2.0, {"v": 0.5}), (0.1, {"v": 5.0, "tilt": 0.05}),
                                  (1.0, {"v": 0.8, "tilt": 0.1})])
def test_the_searches_need_fewer_evaluations_than_bisection(L, kw):
    """The module's promise (docstring): trials placed from the margins find the 1 ms boundary
    with fewer constraint evaluations than bisection, which needs ⌈log2(T/1 ms)⌉ from the
    bracket (0, T] alone — here for the whole optimal search (presolve growth, boundary search,
    dense re-check)."""
    vm = quad()
    path = move([L, 0, 0, 0])
    sc = SegmentConstraints(vm, limits(**kw), None)
    res = tp.solve(vm, sc, path, RATE, "optimal", "w")
    bisection = math.ceil(math.log2(res.T / MS))
    assert res.iterations < bisection, (res.iterations, bisection)
    pre = tp.solve(vm, sc, path, RATE, "presolve", "w")
    assert pre.iterations <= res.iterations


class CountingConstraints(SegmentConstraints):
    """The real SegmentConstraints, counting its flatness-map calls (stage 1, `screen_split`:
    every evaluation the searches make starts with one) and the durations they were made at;
    `asked`: the calls made from outside (a singular evaluation re-runs its head inside), and
    `samples`: the samples of each of those."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.durations: list[float] = []
        self.samples: list[np.ndarray] = []
        self.asked_at: list[float] = []
        self.inputs_at: list[float] = []   # durations whose input margins were computed
        self._depth = 0

    @property
    def asked(self) -> int:
        return len(self.samples)

    def finish_split(self, ev, ev_head, pk, with_inputs=True):
        if with_inputs and pk is not None:
            self.inputs_at.append(round(ev.T, 9))
        return super().finish_split(ev, ev_head, pk, with_inputs)

    def screen_split(self, path, T, s, head):
        self.durations.append(round(T, 9))
        if not self._depth:
            self.samples.append(np.array(s, dtype=float))
            self.asked_at.append(round(T, 9))
        self._depth += 1
        try:
            return super().screen_split(path, T, s, head)
        finally:
            self._depth -= 1


def samples_of_the_dense_checks(sc: CountingConstraints, rate: float = RATE):
    """The samples of each call: the dense check's at its duration (the 10× dense samples, which
    include the control-rate ones, and the 41 fixed points); no duration costs more samples
    than evaluating each of those once; at a short duration (< 40 control periods) a call is the
    control samples alone (a search at the control rate) or the whole dense check (the module:
    "A short segment's dense and control-rate samples are all evaluated in one call")."""
    by: dict[float, list[np.ndarray]] = {}
    for T, s in zip(sc.asked_at, sc.samples):
        by.setdefault(T, []).append(s)
    for T, calls in by.items():
        s_all = np.union1d(control_samples(T, rate, tp.DENSE),
                           np.linspace(0, 1, tp.MIN_DENSE_SAMPLES))
        for s in calls:
            j = np.clip(np.searchsorted(s_all, s), 1, len(s_all) - 1)
            gap = np.minimum(np.abs(s - s_all[j - 1]), np.abs(s - s_all[j]))
            assert gap.max() < 1e-9, T
        assert sum(len(s) for s in calls) <= len(s_all), (T, [len(s) for s in calls])
        n_c = len(control_samples(T, rate))
        if n_c - 1 < tp.REFINE_MIN_PERIODS:    # control samples alone, or everything at once
            assert all(len(s) in (n_c, len(s_all)) for s in calls), (T, [len(s) for s in calls])


def _same_as_every_dense_sample(sc, path, res):
    """res.evaluation is the dense check at res.T: SegmentConstraints over every dense sample
    gives the same feasibility and the same minimum of every constraint."""
    ref = _every_dense_sample(sc, path, res.T)
    ev = res.evaluation
    assert ev.T == pytest.approx(res.T, abs=1e-12) and ev.feasible and ref.feasible
    assert set(ev.margins) == set(ref.margins)
    for name, m in ref.margins.items():
        assert ev.margins[name].value == pytest.approx(m.value, abs=1e-12), name


# (move, limits, the fewest flatness-map calls the presolve and the optimal search can make)
# - tilt, 1 m at 0.1 rad (69 control periods): eq. (18) is the tilt constraint itself for this
#   vehicle (CoM at the base origin, level move), so the presolve bound is the boundary: the
#   presolve evaluates it at the control rate and on the dense samples (2); the optimal search
#   only adds T − 1 ms, which a boundary needs (3).
# - tilt, 0.1 m at 0.05 rad (< 40 periods: searched on the dense samples, which include the
#   control-rate ones): the bound (1), then T − 1 ms (2).
# - base velocity, 2 m at 0.5 m/s: the first trial is 0.998 × the velocity-limit estimate (the
#   closed form L·max h'/v: infeasible by design), the 1/T scaling of the velocity margin puts
#   the next on the boundary, then T − 1 ms and the dense check at T (4); the optimal search
#   starts from the presolve's boundary and adds no flatness-map call (4).
# - the same with a yaw turn (yaw rate far from its limit): the same 4 and 4.
# - 3 m up or down in 1.5 s (< 40 periods): bound by free fall at the top (or the bottom), where
#   the thrust would have to pull down: Lemma 2's F_lo = 0 makes eq. (18) exact, the presolve
#   bound is the boundary (1); below it the flatness map is singular (margin −inf: nothing to
#   place a trial by), so the optimal search tries T − 1 ms first (2); that singular evaluation
#   re-runs its control-rate head inside SegmentConstraints (3). It once bracketed from 0
#   instead and bisected: 15 calls.
# - a 3 rad yaw turn at 20 rad/s: bound by a rotor's thrust (an input limit). The presolve
#   grows to it (its count is the growth's, not derived here) and ends on a boundary whose
#   T − 1 ms fails the rotor limit; the optimal search needs only the kinematic verdict there,
#   which the presolve's dense check at T − 1 ms settled (it covered every period the kinematic
#   margins call for): +0 (it was +1 before the dense check kept that verdict). It once stepped
#   down by 1, 2, 4 … ms while the kinematics held, to 1 ms: +13.
COUNT_CASES = [([1.0, 0, 0, 0], {"v": 0.8, "tilt": 0.1}, 2, 3),
               ([0.1, 0, 0, 0], {"v": 5.0, "tilt": 0.05}, 1, 2),
               ([2.0, 0, 0, 0], {"v": 0.5}, 4, 4),
               ([1.0, 0.3, 0, 0.6], {"v": 0.5, "tilt": 0.1, "rate": 0.9}, 4, 4),
               ([0, 0, 3.0, 0], {"v": 10.0, "tilt": 0.8, "rate": 20.0}, 1, 3),
               ([0, 0, -3.0, 0], {"v": 10.0, "tilt": 0.8, "rate": 20.0}, 1, 3),
               ([0, 0, 0, 3.0], {"rate": 20.0}, None, 0)]


@pytest.mark.parametrize("delta,kw,n_presolve,n_optimal", COUNT_CASES)
def test_the_searches_make_the_fewest_flatness_map_calls_a_boundary_needs(delta, kw, n_presolve,
                                                                           n_optimal):
    """On moves whose binding margin has a closed form (test 1, 2: the base velocity scales
    exactly as 1/T, the tilt bound is eq. (18)), the trials the margins place land on the
    boundary: each search makes no more flatness-map calls than a boundary needs (the count
    above, derived per move), counted on the real evaluator. A search that misplaces its
    trials (or forgets what the presolve established) needs more — a real slowdown, since the
    flatness-map calls are the searches' whole cost."""
    vm = quad()
    path = move(delta)
    made = {}
    for mode in ("presolve", "optimal"):
        sc = CountingConstraints(vm, limits(**kw), None)
        res = tp.solve(vm, sc, path, RATE, mode, "w")
        made[mode] = len(sc.durations)
        want = n_presolve if mode == "presolve" else \
            (n_optimal if n_presolve is not None else made["presolve"] + n_optimal)
        if want is not None:
            assert made[mode] <= want, (mode, sc.durations)
        # the search counts its flatness-map calls, all on the 1 ms grid
        assert res.iterations == sc.asked
        assert all(abs(T / MS - round(T / MS)) < 1e-6 for T in sc.durations), sc.durations
        samples_of_the_dense_checks(sc)
        _same_as_every_dense_sample(sc, path, res)
        if mode == "optimal":
            ok, below = boundary_by_evaluation(sc, path, res.T)
            assert ok and not below.feasible and res.binding == below.binding


@pytest.mark.parametrize("T_guess,want", [(8.75, 3), (5.0, 4), (2.0, 4), (8.8, 10)])
def test_certify_makes_the_fewest_flatness_map_calls_a_boundary_needs(T_guess, want):
    """certify of the velocity-bound move (boundary 8.75 s): from the boundary itself it needs
    T, T − 1 ms and the dense check (3); from an infeasible guess, even one 4× below, the 1/T
    scaling of the velocity margin puts the next trial on the boundary: the guess, the two
    sides of the boundary and the dense check (4). From a feasible guess g ms above the
    boundary b the descent steps 1, 2, 4 … ms down: ⌈log2(g − b + 1)⌉ trials pass below b (6 for
    50 ms), the boundary search in the last step then needs the two sides of the boundary at
    most, and the dense check 1: with the guess itself, 10. Its result is the dense check at T (every dense sample
    by SegmentConstraints), with its duration cap as T_presolve."""
    vm = quad()
    path = move([2.0, 0, 0, 0])
    sc = CountingConstraints(vm, limits(v=0.5), None)
    res = tp.certify(sc, path, RATE, T_guess, T_cap=20.0)
    assert res.T == pytest.approx(8.75, abs=1e-9) and res.binding == "base_velocity"
    assert len(sc.durations) <= want, sc.durations
    assert res.iterations == sc.asked
    samples_of_the_dense_checks(sc)
    assert res.T_presolve == 20.0 and res.T_lower == 0.0
    _same_as_every_dense_sample(sc, path, res)


def test_binding_is_what_t_minus_1_ms_violates_not_the_smallest_margin_at_t():
    """A velocity-bound move with the shoulder held at its upper limit all along: at T the
    smallest margin is that joint limit (0: the path touches it, feasible), but what limits T
    is the base velocity, which T − 1 ms violates (SegmentConstraints alone, every dense
    sample)."""
    vm = asymmetric_gripper()
    sc = SegmentConstraints(vm, limits(v=0.5), None)
    delta = np.zeros(4 + vm.k)
    delta[0] = 2.0
    start = np.r_[0.0, 0.0, 1.5, 0.0, vm.eta_upper[0], np.zeros(vm.k - 1)]
    path = move(delta, 4 + vm.k, start=tuple(start))
    res = tp.solve(vm, sc, path, RATE, "optimal", "w")
    ok, below = boundary_by_evaluation(sc, path, res.T)
    assert ok and not below.feasible and below.binding == "base_velocity"
    assert _every_dense_sample(sc, path, res.T).binding == "joint_position"
    assert res.binding == "base_velocity" and res.evaluation.binding == "joint_position"


def test_a_violation_only_between_control_samples_is_infeasible_at_any_duration():
    """A vertical bump (5 m up and back) under a corridor top 20 nm below the vehicle's highest
    point at the peak (s = ½, computed by SegmentConstraints): a window ~3e-5 of the segment
    wide. At 24.995 Hz the control samples at the slowest duration (600 s: 14 997 periods) sit
    1/29 994 either side of s = ½ and miss it, so some duration passes at the control rate; the
    dense check (10×, and the 41 fixed points, s = ½ among them) finds it at every duration:
    infeasible, naming the corridor and the dense check's worst sample at 600 s."""
    from amplan.mission.types import Box

    rate = 24.995
    vm = quad()
    ctrl = np.zeros((8, 4))
    ctrl[:, 2] = 1.5 + 5.0 * np.array([0.0, 0, 0, 1, 1, 0, 0, 0])
    path = PiecewisePath(ctrl[None], np.array([0.0, 1.0]))
    probe = SegmentConstraints(vm, limits(v=1.0), (Box(np.array([-5.0, -5.0, 0.0]),
                                                       np.array([5.0, 5.0, 8.0])),))
    m = probe.evaluate(path, 600.0, np.array([0.5])).margins["corridor"]
    assert m.detail == "z upper (base)"
    top = 8.0 - m.value * 4.0                          # the margin is normalized by the half-height
    box = Box(np.array([-5.0, -5.0, 0.0]), np.array([5.0, 5.0, top - 2e-8]))
    sc = SegmentConstraints(vm, limits(v=1.0), (box,))
    assert sc.evaluate(path, 600.0, control_samples(600.0, rate)).feasible
    assert not sc.evaluate(path, 600.0, control_samples(600.0, rate, tp.DENSE)).feasible
    with pytest.raises(InfeasibleError) as ei:
        tp.solve(vm, sc, path, rate, "optimal", "bump")
    e = ei.value
    assert e.waypoint == "bump" and e.constraint == "corridor"
    assert e.detail.startswith(
        "violated even at T = 600 s (the slowest considered: at least 600 s): the vehicle's base "
        "leaves corridor box 1 by 0.000 m on z upper (z upper (base) margin -9.")
    assert e.detail.endswith("at t = 300.00 s (s = 0.500 of the segment): " + tp._HINTS["corridor"])


def _first_violation(a: np.ndarray, f_lo: float, f_hi: float, tan_t: float) -> float:
    """Brute force: the smallest x = 1/T² > 0 at which some acceleration a_i·x (the samples
    σ''/T², a (n, 3)) needs a thrust per unit mass outside [f_lo, f_hi] or a tilt beyond
    atan(tan_t) (thrust direction a_i·x + g e3), by scanning x and bisecting the first
    violating step of each sample."""
    def bad(x):                                        # x (n, m) → (n, m) bool
        A = a[:, None, :] * x[..., None] + np.array([0.0, 0.0, G])
        f = np.linalg.norm(A, axis=2)
        return (f > f_hi) | (f < f_lo) | (A[..., 2] <= 0) | \
            (np.hypot(A[..., 0], A[..., 1]) > tan_t * A[..., 2])
    xs = np.geomspace(1e-6, 1e4, 3000)
    b = bad(np.broadcast_to(xs, (len(a), len(xs))))
    rows = np.flatnonzero(b.any(axis=1))
    if rows.size == 0:
        return math.inf
    a = a[rows]
    hit = b[rows].argmax(axis=1)
    lo = np.where(hit > 0, xs[np.maximum(hit - 1, 0)], 0.0)
    hi = xs[hit]
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        worse = bad(mid[:, None])[:, 0]
        lo, hi = np.where(worse, lo, mid), np.where(worse, mid, hi)
    return float(hi.min())


@pytest.mark.parametrize("delta,tilt", [([1.0, 0.0, -1.5, 0.0], 0.8), ([1.5, 0.5, 1.0, 0.0], 0.8),
                                        ([0.5, 0.0, -3.0, 0.0], 0.6), ([2.0, 0.0, 0.3, 0.0], 0.3),
                                        ([0.5, 0.0, 3.0, 0.0], 0.8)])
@pytest.mark.parametrize("name", ["quad_boom", "sym4"])
@pytest.mark.parametrize("step", [STEP, np.array([0.0, 0, 0, 0.15, 0.9, 1, 1, 1])])
def test_presolve_bound_is_the_first_violation_of_thrust_and_tilt(delta, tilt, name, step):
    """Eq. (18) with Lemma 2's thrust interval [F_lo, F_hi] on tilting moves (up and down with
    a horizontal part): the bound is where, on the 201-point unit grid, some sample's
    acceleration σ''/T² first needs a thrust outside [F_lo, F_hi]/m or a tilt beyond the limit,
    found here by brute force on x = 1/T² (on the boom, F_lo > 0 binds the two moves down, F_hi
    the steep one up; the tilt the others). Also on an asymmetric step (no sample mirrors
    another's acceleration)."""
    vm = model(name) if name != "sym4" else quad()
    lo, hi = presolve_thrust(vm).interval
    ctrl = np.array([0.0, 0.0, 1.5, 0.0]) + step[:, None] * np.asarray(delta, float)[None, :]
    path = PiecewisePath(ctrl[None], np.array([0.0, 1.0]))
    sc = SegmentConstraints(vm, limits(tilt=tilt), None)
    a2 = path.eval(np.linspace(0, 1, 201), 2)[:, :3]
    x = _first_violation(a2, max(lo, 0.0) / vm.m_t, hi / vm.m_t, math.tan(tilt))
    assert tp.presolve_bound(vm, sc, path) == pytest.approx(1 / math.sqrt(x), rel=1e-6)


# (vehicle, interior control points of the step, move, tilt limit, which bound binds)
PRESOLVE_EDGE_CASES = [
    # the steepest single-piece asymmetric step (peak up-acceleration 2.48× the peak down one):
    # on sym4 (F_hi/m − g = 15.5 m/s², free fall below) the upper thrust root binds a climb
    ("sym4", (1.0, 0.6), [0.0, 0.0, 3.0, 0.0], 1.5, "F_hi"),
    # a descent 42° below the horizontal on the boom (F_lo/m = 7.4 m/s²): the thrust magnitude
    # |g e3 + a x| dips below F_lo in a short interval of x only (the quadratic's discriminant
    # small): F_lo binds there, on both steps
    ("quad_boom", (0.0, 1.0), [1.0, 0.0, -0.9, 0.0], 1.5, "F_lo"),
    ("quad_boom", (1.0, 0.6), [1.0, 0.0, -0.9, 0.0], 1.5, "F_lo"),
]


@pytest.mark.parametrize("name,inner,delta,tilt,bound", PRESOLVE_EDGE_CASES)
def test_presolve_bound_where_one_thrust_root_binds(name, inner, delta, tilt, bound):
    """Eq. (18)'s bound against the brute-force first violation (as above) where a single
    thrust bound decides: with F_lo removed (or F_hi), the brute force moves, so that bound is
    the binding one."""
    vm = model(name) if name != "sym4" else quad()
    lo, hi = presolve_thrust(vm).interval
    step = np.array([0.0, 0, 0, *inner, 1, 1, 1])
    ctrl = np.array([0.0, 0.0, 1.5, 0.0]) + step[:, None] * np.asarray(delta, float)[None, :]
    path = PiecewisePath(ctrl[None], np.array([0.0, 1.0]))
    sc = SegmentConstraints(vm, limits(tilt=tilt), None)
    a2 = path.eval(np.linspace(0, 1, 201), 2)[:, :3]
    f_lo, f_hi, tan_t = max(lo, 0.0) / vm.m_t, hi / vm.m_t, math.tan(tilt)
    x = _first_violation(a2, f_lo, f_hi, tan_t)
    assert tp.presolve_bound(vm, sc, path) == pytest.approx(1 / math.sqrt(x), rel=1e-6)
    without = _first_violation(a2, 0.0, f_hi, tan_t) if bound == "F_lo" else \
        _first_violation(a2, f_lo, 1e9, tan_t)
    assert without > 1.01 * x


def test_a_base_torque_limit_below_the_hover_torque_is_named_with_a_hint_for_no_arm():
    """sym4 with its CoM 5 cm ahead of the rotor centre needs m·g·0.05 = 0.93 N·m about y_b at
    hover, against a 0.05 N·m limit: infeasible at any duration, bound by body torque, and the
    hint speaks of the fixed CoM offset at hover (the vehicle has no arm)."""
    text = """
name: sym4
base: {mass: 1.9, com: [0.05, 0, 0], inertia: [0.02, 0.02, 0.035]}
rotors: {layout: x, count: 4, arm_length: 0.22, max_thrust: 12.0, moment_ratio: 0.015}
body_torque_max: [0.05, 0.05, 0.05]
tool: {parent: base, origin: {xyz: [0.1, 0, 0]}}
d_am: [0.4, 0.4, 0.2]
"""
    vm = VehicleModel(parse_vehicle(parse_yaml(text, "sym4.yaml")))
    assert 1.9 * G * 0.05 > 0.05
    sc = SegmentConstraints(vm, limits(), None)
    with pytest.raises(InfeasibleError) as ei:
        tp.solve(vm, sc, move([1.0, 0, 0, 0]), RATE, "presolve", "offset")
    assert ei.value.constraint == "body_torque"
    assert str(ei.value).endswith("): the base's CoM offset needs more base torque than allowed, "
                                  "even at hover")


def test_a_vehicle_too_heavy_to_hover_has_no_presolve_bound_and_is_infeasible():
    """sym4 at 6 kg: 4 × 12 N < 6 kg·g, no thrust root is positive (x_max < 0): the bound is 0
    (nothing to start from but 1 ms), and the search finds no feasible duration: infeasible,
    naming a thrust limit."""
    vm = quad(mass=6.0)
    assert 4 * 12.0 < 6.0 * G
    sc = SegmentConstraints(vm, limits(), None)
    path = move([1.0, 0, 0.5, 0])
    assert tp.presolve_bound(vm, sc, path) == 0.0
    with pytest.raises(InfeasibleError) as ei:
        tp.solve(vm, sc, path, RATE, "presolve", "heavy")
    assert ei.value.constraint in ("rotor_thrust", "total_thrust")
    # the hint speaks of this vehicle (no arm), not of an arm's CoM offset along the path
    hint = {"rotor_thrust": "the vehicle's weight and CoM offset need more rotor thrust than "
                            "allowed, even at hover",
            "total_thrust": "the vehicle is too heavy for its rotors"}[ei.value.constraint]
    assert str(ei.value).endswith(f"): {hint}") and "arm" not in str(ei.value)
