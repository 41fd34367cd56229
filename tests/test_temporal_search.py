"""The temporal searches' trial placement (amplan.plan.temporal._Search) against closed forms.

The searches promise a 1 ms boundary in fewer evaluations than bisection by placing trials
from the margins: a margin that is exactly a power law in T, 1 − μ = (T*/T)ᵖ, is fitted exactly
through any two trials (the secant lands on T* at once), and one trial of a margin whose
exponent the scaling guess assumes (base velocity: p = 1 exactly for a vehicle without arm,
v = L·h'/T) places the next on T*. Where the margins say nothing (−inf below a free-fall
boundary) the safeguard is bisection, whose count ⌈log2(width)⌉ is exact. The evaluations are
the real SegmentConstraints' (or Evaluations written here with margins of a stated power law).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from amplan.plan import temporal as tp
from amplan.plan.constraints import TOL, Evaluation, Margin, SegmentConstraints, control_samples

from test_temporal import (RATE, CountingConstraints, asymmetric_gripper, boundary_by_evaluation,
                           limits, move, quad, samples_of_the_dense_checks)

MS = 1e-3


def power(ms: float, roots: dict[str, tuple[float, float]]) -> Evaluation:
    """An Evaluation at ms whose margin c is 1 − (T_c/T)^p_c, roots = {c: (T_c ms, p_c)}."""
    return Evaluation(ms * MS, np.zeros(1),
                      {c: Margin(1.0 - (Tc / ms) ** p, 0, c) for c, (Tc, p) in roots.items()}, None)


def pt(ms: float, ev: Evaluation, mu: float | None = None) -> tuple:
    return (ms, min(m.value for m in ev.margins.values()) if mu is None else mu, ev)


def search_of(sc=None, path=None) -> tp._Search:
    vm = quad()
    return tp._Search(sc or SegmentConstraints(vm, limits(), None), path or move([1.0, 0, 0, 0]),
                      RATE)


def test_secant_lands_on_the_largest_root_of_power_law_margins():
    """Per constraint the fit 1 − μ = K·T^−p through two trials is exact for a power law: the
    estimate is the largest T_c (all must hold), from trials on either side of the roots."""
    s = search_of()
    roots = {"base_velocity": (8000.0, 1.0), "tilt": (6000.0, 2.0), "body_torque": (9000.0, 4.0)}
    for a, b in ((3000, 5000), (12000, 10000), (5000, 11000)):
        got = s._secant([pt(a, power(a, roots)), pt(b, power(b, roots))])
        assert got == pytest.approx(9000.0, rel=1e-12), (a, b)
    # the last two trials of finite margin decide (an earlier one, a singular one between)
    far = power(100, {"base_velocity": (50.0, 1.0)})
    sing = Evaluation(4.5, np.zeros(1), {"total_thrust": Margin(-np.inf, 0, "min")}, None)
    got = s._secant([pt(100, far), pt(3000, power(3000, roots)), pt(4500, sing, -np.inf),
                     pt(5000, power(5000, roots))])
    assert got == pytest.approx(9000.0, rel=1e-12)
    # infeasible trials (μ < 0) are trials like any other
    low = {"body_rate": (7000.0, 3.0)}
    got = s._secant([pt(2000, power(2000, low)), pt(4000, power(4000, low))])
    assert got == pytest.approx(7000.0, rel=1e-12)


def test_secant_leaves_out_what_cannot_be_fitted():
    """Position constraints (barely depend on T), a margin that varies as T^−p with p < 0.2
    (a thrust margin near hover), margins ≥ 1 (no demand: log(1 − μ) undefined), non-finite
    ones, equal ones and ones of one trial only are not fitted; the others' root stands."""
    s = search_of()
    roots = {"tilt": (6000.0, 2.0)}

    def ev(ms, extra):
        e = power(ms, roots)
        e.margins.update(extra)
        return e

    a, b = 3000, 5000
    pts = [pt(a, ev(a, {"corridor": Margin(0.9, 0, "x"), "joint_position": Margin(0.2, 0, "j"),
                        "rotor_thrust": Margin(1.0 - (1e6 / a) ** 0.1, 0, "r"),
                        "total_thrust": Margin(1.5, 0, "min"),
                        "joint_torque": Margin(0.3, 0, "j"),
                        "base_velocity": Margin(np.inf, 0, "x")})),
           pt(b, ev(b, {"corridor": Margin(0.1, 0, "x"), "joint_position": Margin(0.6, 0, "j"),
                        "rotor_thrust": Margin(1.0 - (1e6 / b) ** 0.1, 0, "r"),
                        "total_thrust": Margin(0.5, 0, "min"),
                        "joint_torque": Margin(0.3, 0, "j"),
                        "base_velocity": Margin(0.5, 0, "x"),
                        "body_rate": Margin(-3.0, 0, "x")}))]
    assert s._secant(pts) == pytest.approx(6000.0, rel=1e-12)
    # a margin ≥ 1 at the later trial only is left out too
    pts[1][2].margins["total_thrust"] = Margin(1.5, 0, "min")
    pts[0][2].margins["total_thrust"] = Margin(0.5, 0, "min")
    assert s._secant(pts) == pytest.approx(6000.0, rel=1e-12)


def test_secant_falls_back_to_the_line_in_1_over_T():
    """Nothing fittable (position constraints only): the root of μ on the line in 1/T, exact
    for μ = 1 − c/T; None where two trials cannot place one."""
    s = search_of()

    def pos(ms, c):
        mu = 1.0 - c / ms
        return (ms, mu, Evaluation(ms * MS, np.zeros(1), {"corridor": Margin(mu, 0, "x")}, None))

    for a, b in ((3000, 7000), (9000, 6000), (2000, 3000)):
        assert s._secant([pos(a, 5000.0), pos(b, 5000.0)]) == pytest.approx(5000.0, rel=1e-12)
    assert s._secant([pos(3000, 5000.0)]) is None                       # one trial
    assert s._secant([pos(3000, 5000.0), pos(3000, 5000.0)]) is None    # the same trial twice
    flat = [(3000, 0.2, pos(3000, 1.0)[2]), (7000, 0.2, pos(7000, 1.0)[2])]
    assert s._secant(flat) is None                                      # μ equal: no line
    # a line whose root lies at 1/T ≤ 0 (μ falling as T grows): no duration
    rising = [(ms, 0.5 + 1000.0 / ms, pos(ms, 1.0)[2]) for ms in (3000, 7000)]
    assert s._secant(rising) is None
    # a trial at 0 ms is no trial (1/T undefined); 1 ms is
    zero = (0, -1.0, Evaluation(0.0, np.zeros(1), {"corridor": Margin(-1.0, 0, "x")}, None))
    assert s._secant([zero, pos(3000, 5000.0)]) is None
    assert s._secant([pos(1, 5.0), pos(3, 5.0)]) == pytest.approx(5.0, rel=1e-12)


def test_guess_places_a_velocity_bound_trial_on_the_closed_form():
    """The base velocity scales exactly as 1/T here (v = L·h'/T, no arm): from one trial at any
    T its scaling guess T·(1 − μ) is the closed form L·max h'/v_max = 8.75 s; the tilt's (p = 2)
    lies below it, so the largest is the velocity's. Margins ≥ 1 and non-finite ones say
    nothing: None."""
    vm = quad()
    sc = SegmentConstraints(vm, limits(v=0.5), None)
    s = tp._Search(sc, move([2.0, 0, 0, 0]), RATE)
    for ms in (4000, 6000, 8000, 12000):             # T·25 Hz even: s = ½ (the peak) a sample
        assert s.guess(ms, 1, True) == pytest.approx(8750.0, rel=1e-9), ms
    t = tp._Search(sc, move([2.0, 0, 0, 0]), RATE)
    key = (tp._key(5.0), 1, True)
    t.cache[key] = power(5000, {"tilt": (4000.0, 2.0), "body_torque": (6000.0, 2.0)})
    assert t.guess(5000, 1, True) == pytest.approx(6000.0, rel=1e-12)
    t.cache[key] = power(5000, {"body_rate": (7000.0, 2.0), "joint_velocity": (5500.0, 1.0)})
    assert t.guess(5000, 1, True) == pytest.approx(7000.0, rel=1e-12)
    t.cache[key] = Evaluation(5.0, np.zeros(1), {"tilt": Margin(1.0, 0, "roll"),
                                                 "body_rate": Margin(np.nan, 0, "x"),
                                                 "base_velocity": Margin(-np.inf, 0, "x"),
                                                 "corridor": Margin(-0.5, 0, "x")}, None)
    assert t.guess(5000, 1, True) is None


def test_margin_is_the_feasibility_margin_over_what_depends_on_T():
    """μ(T) + TOL ≥ 0 exactly when feasible. The shoulder held at its upper limit (joint margin
    0 at every T) is left out while it holds: μ is the smallest of the others; a path
    beyond the limit is infeasible whatever the others: μ is that violation."""
    vm = asymmetric_gripper()
    sc = SegmentConstraints(vm, limits(v=0.5), None)
    delta = np.zeros(4 + vm.k)
    delta[0] = 2.0
    start = np.r_[0.0, 0.0, 1.5, 0.0, vm.eta_upper[0], np.zeros(vm.k - 1)]
    s = tp._Search(sc, move(delta, 4 + vm.k, start=tuple(start)), RATE)
    for ms in (6000, 8750, 12000):
        ev = sc.evaluate(s.path, ms * MS, control_samples(ms * MS, RATE))
        assert ev.margins["joint_position"].value == pytest.approx(0.0, abs=1e-12)
        want = min(m.value for n, m in ev.margins.items() if n != "joint_position")
        assert s.margin(ms) == pytest.approx(want + TOL, abs=1e-15), ms
        assert (s.margin(ms) >= 0) == ev.feasible
    beyond = start.copy()
    beyond[4] = vm.eta_upper[0] + 0.1
    b = tp._Search(sc, move(delta, 4 + vm.k, start=tuple(beyond)), RATE)
    ev = sc.evaluate(b.path, 12.0, control_samples(12.0, RATE))
    assert ev.margins["joint_position"].value < -TOL and not ev.feasible
    assert b.margin(12000) == pytest.approx(ev.margins["joint_position"].value + TOL, abs=1e-15)
    # the kinematic margin alone (no inputs asked) is the same search quantity
    assert b.margin(12000, 1, False) == pytest.approx(b.margin(12000), abs=1e-15)


def test_boundary_search_bisects_where_the_margins_say_nothing():
    """Below the free-fall boundary of a 3 m climb in ~1.5 s every duration is singular (the
    thrust would have to pull down at the top: margin −inf), so the secant has no two finite
    trials, and the scaling guess from hi (the rate limits' roots, none of them the thrust's)
    lies below the bracket: the boundary search is bisection, ⌈log2(hi − lo)⌉ trials on the
    1 ms grid, ending on the boundary that SegmentConstraints confirms."""
    vm = quad()
    path = move([0, 0, 3.0, 0])
    lim = limits(v=10.0, tilt=0.8, rate=20.0)
    sc = CountingConstraints(vm, lim, None)
    hi = round(tp.solve(vm, SegmentConstraints(vm, lim, None), path, RATE, "presolve", "w").T / MS)
    lo = 700
    s = tp._Search(sc, path, RATE)
    assert s.ok(hi * MS, 1) and s.guess(hi, 1, True) < lo
    sc.durations.clear()
    got = s.smallest_ms(lo, hi, 1)
    trials = list(sc.durations)
    below = sc.evaluate(path, (got - 1) * MS, control_samples((got - 1) * MS, RATE))
    at = sc.evaluate(path, got * MS, control_samples(got * MS, RATE))
    assert at.feasible and not below.feasible
    assert below.margins["total_thrust"].value == -np.inf
    assert len(trials) == math.ceil(math.log2(hi - lo)), trials
    assert all(abs(T / MS - round(T / MS)) < 1e-6 for T in trials)


# A body-torque-bound move: 1 m along x on a quad whose torque authority is 0.01 N·m (inertia
# 0.02 kg·m²): no closed form places a trial. The presolve bound (eq. (18), tilt 0.8 rad: 0.863
# s, < 40 control periods, so searched on the dense samples) is kinematically feasible; the
# torque fails there. The growth's first step is capped at 4× (the torque's guess lies beyond);
# the secant through those two trials (the torque margin's power fit) lands on the boundary;
# T − 1 ms. Checked here: 4 × 0.863 s is infeasible, and the power law through the two trials
# (computed here from SegmentConstraints) predicts the boundary to within 1 ms.
def torque_quad(tmax=0.01):
    from amplan.vehicle import VehicleModel
    from amplan.vehicle.loader import parse_vehicle
    from amplan.yamlio import parse_yaml

    text = f"""
name: stiff
base: {{mass: 1.9, com: [0, 0, 0], inertia: [0.02, 0.02, 0.034]}}
rotors: {{layout: x, count: 4, arm_length: 0.22, max_thrust: 12.0, moment_ratio: 0.015}}
body_torque_max: [{tmax}, {tmax}, {tmax}]
tool: {{parent: base, origin: {{xyz: [0.1, 0, 0]}}}}
d_am: [0.4, 0.4, 0.2]
"""
    return VehicleModel(parse_vehicle(parse_yaml(text, "stiff.yaml")))


def test_a_torque_bound_move_needs_the_cap_one_secant_step_and_t_minus_1_ms():
    vm = torque_quad()
    path = move([1.0, 0, 0, 0])
    lim = limits(v=5.0, tilt=0.8, rate=50.0)
    ref = SegmentConstraints(vm, lim, None)
    made = {}
    for mode in ("presolve", "optimal"):
        sc = CountingConstraints(vm, lim, None)
        res = tp.solve(vm, sc, path, RATE, mode, "w")
        made[mode] = list(sc.durations)
        assert res.iterations == sc.asked == len(made[mode])
        samples_of_the_dense_checks(sc)
        ok, below = boundary_by_evaluation(ref, path, res.T)
        assert ok and not below.feasible and below.binding == "body_torque"
        assert res.binding == "body_torque"
    T_ps = tp.presolve_bound(vm, ref, path)
    a = math.ceil(T_ps / MS - 1e-9)
    b = 4 * a + 1                                     # the growth's cap: ×4 (+1 ms) per step
    b_ms = round(res.T / MS)
    assert b < b_ms
    ev_a = ref.evaluate(path, a * MS, np.union1d(control_samples(a * MS, RATE, tp.DENSE),
                                                 np.linspace(0, 1, tp.MIN_DENSE_SAMPLES)))
    ev_b = ref.evaluate(path, b * MS, control_samples(b * MS, RATE))
    ma, mb = ev_a.margins["body_torque"].value, ev_b.margins["body_torque"].value
    p = -(math.log(1 - mb) - math.log(1 - ma)) / (math.log(b) - math.log(a))
    root = b * (1 - mb) ** (1 / p)
    assert b_ms - 1 < root <= b_ms
    # presolve: T_ps (one call: a short segment's dense and control samples together), the cap,
    # the boundary (control rate, then the dense samples its margins call for), T − 1 ms (its
    # control-rate samples with the periods the boundary's dense check looked inside): 5.
    # optimal: nothing more (its boundary search needs T − 1 ms infeasible and whether it fails
    # an input limit only: that dense check covered every period its kinematic margins call
    # for, so it settled them too).
    want = [round(x * MS, 9) for x in (a, b, b_ms, b_ms, b_ms - 1)]
    assert made["presolve"] == want, made
    assert made["optimal"] == want, made


def test_a_body_rate_bound_move_costs_less_than_bisection_and_optimal_adds_nothing():
    """1 m along x with a 0.3 rad/s body-rate limit (the roll/pitch rate follows the jerk, ~1/T³:
    no closed form places a trial). The presolve (eq. (18)'s 0.863 s, the ×4 cap, the
    boundary search from the body rate's power fit) needs fewer flatness-map calls than
    bisection's ⌈log2(T/1 ms)⌉ from (0, T]; its boundary is the 1 ms one (T − 1 ms infeasible on
    the dense samples, by SegmentConstraints), so the optimal search has nothing left to
    evaluate: the same calls."""
    vm = quad()
    path = move([1.0, 0, 0, 0])
    lim = limits(v=5.0, tilt=0.8, rate=0.3)
    ref = SegmentConstraints(vm, lim, None)
    made = {}
    for mode in ("presolve", "optimal"):
        sc = CountingConstraints(vm, lim, None)
        res = tp.solve(vm, sc, path, RATE, mode, "w")
        made[mode] = list(sc.durations)
        assert res.iterations == sc.asked
        samples_of_the_dense_checks(sc)
        ok, below = boundary_by_evaluation(ref, path, res.T)
        assert ok and not below.feasible and below.binding == "body_rate"
        assert res.binding == "body_rate" and res.T_presolve == res.T
        assert len(made[mode]) < math.ceil(math.log2(res.T / MS)), made[mode]
    assert made["optimal"] == made["presolve"]
