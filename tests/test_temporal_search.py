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
from amplan.errors import InfeasibleError
from amplan.plan.constraints import TOL, Evaluation, Margin, SegmentConstraints, control_samples
from amplan.vehicle import VehicleModel
from amplan.vehicle.loader import parse_vehicle
from amplan.yamlio import parse_yaml

from conftest import ROOT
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
    roots = {"body_torque": (9000.0, 4.0), "base_velocity": (8000.0, 1.0), "tilt": (6000.0, 2.0)}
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
    # a margin ≥ 1 at the later trial only is left out too (exactly 1: no demand at all)
    pts[1][2].margins["total_thrust"] = Margin(1.0, 0, "min")
    pts[0][2].margins["total_thrust"] = Margin(0.5, 0, "min")
    assert s._secant(pts) == pytest.approx(6000.0, rel=1e-12)
    # a singular margin (−inf) at one trial only: left out, also when the trials bracket beyond
    # the root (8000 ms: a fit through −inf would put the root there)
    c, d = 3000, 8000
    two = [pt(c, ev(c, {"total_thrust": Margin(-np.inf, 0, "min")}), 0.1),
           pt(d, ev(d, {"total_thrust": Margin(0.3, 0, "min")}))]
    assert s._secant(two) == pytest.approx(6000.0, rel=1e-12)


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
    # a line through the origin of 1/T: its root is T = ∞, no duration either
    assert s._secant([(1, 2.0, pos(1, 1.0)[2]), (2, 1.0, pos(2, 1.0)[2])]) is None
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
    text = f"""
name: stiff
base: {{mass: 1.9, com: [0, 0, 0], inertia: [0.02, 0.02, 0.034]}}
rotors: {{layout: x, count: 4, arm_length: 0.22, max_thrust: 12.0, moment_ratio: 0.015}}
body_torque_max: [{tmax}, {tmax}, {tmax}]
tool: {{parent: base, origin: {{xyz: [0.1, 0, 0]}}}}
d_am: [0.4, 0.4, 0.2]
"""
    return VehicleModel(parse_vehicle(parse_yaml(text, "stiff.yaml")))


def both_searches(vm, lim, path, binding: str):
    """The presolve and the optimal search on the counting SegmentConstraints: the durations of
    their flatness-map calls per mode, and the optimal result. Each counts its calls, evaluates
    only the dense checks' samples, and ends on a boundary that `binding` limits (T feasible on
    the dense samples, T − 1 ms not, by SegmentConstraints alone)."""
    ref = SegmentConstraints(vm, lim, None)
    made = {}
    for mode in ("presolve", "optimal"):
        sc = CountingConstraints(vm, lim, None)
        res = tp.solve(vm, sc, path, RATE, mode, "w")
        made[mode] = list(sc.durations)
        assert res.iterations == sc.asked == len(made[mode])
        samples_of_the_dense_checks(sc)
        ok, below = boundary_by_evaluation(ref, path, res.T)
        assert ok and not below.feasible and below.binding == binding
        assert res.binding == binding
    return made, res


def test_a_torque_bound_move_needs_the_cap_one_secant_step_and_t_minus_1_ms():
    vm = torque_quad()
    path = move([1.0, 0, 0, 0])
    lim = limits(v=5.0, tilt=0.8, rate=50.0)
    ref = SegmentConstraints(vm, lim, None)
    made, res = both_searches(vm, lim, path, "body_torque")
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
    made, res = both_searches(quad(), limits(v=5.0, tilt=0.8, rate=0.3), move([1.0, 0, 0, 0]),
                              "body_rate")
    assert res.T_presolve == res.T
    for calls in made.values():
        assert len(calls) < math.ceil(math.log2(res.T / MS)), calls
    assert made["optimal"] == made["presolve"]


def test_a_dense_check_within_a_quarter_period_predicts_the_periods_to_look_inside():
    """A dense check at T evaluates, in the control-rate call, the periods that the nearest dense
    check within a quarter control period (10 ms at 25 Hz) looked inside (its flags, the last,
    partial period always), and after it only the periods the margins at T call for beyond
    those: one call, or two. Farther away there is nothing to predict from: the control samples
    first, then the periods their margins call for (two calls). Flags from SegmentConstraints'
    control-rate margins (`refine_intervals`); results against every dense sample."""
    vm = quad()
    path = move([2.0, 0.6, 0.0, 0.6])
    lim = limits(v=0.5, tilt=0.1, rate=0.9)
    ref = SegmentConstraints(vm, lim, None)
    sc = CountingConstraints(vm, lim, None)
    s = tp._Search(sc, path, RATE)
    T0 = 9.0

    def flags(T):
        s_c = control_samples(T, RATE)
        return s_c, tp.refine_intervals(ref.evaluate(path, T, s_c).profile, len(s_c))

    looked: dict[float, np.ndarray] = {}
    # (offset from T0 in ms, the offset it predicts from or None)
    for off, near in ((0, None), (9, 0), (20, None), (14, 9), (29, 20), (40, None), (-11, None),
                      (-2, 0)):
        T = T0 + off * MS
        n0 = sc.asked
        ev = s.eval(T, tp.DENSE)
        calls = sc.samples[n0:]
        s_c, f = flags(T)
        s_all = np.union1d(control_samples(T, RATE, tp.DENSE),
                           np.linspace(0, 1, tp.MIN_DENSE_SAMPLES))
        if near is None:
            assert len(calls) == 2, (off, len(calls))
            np.testing.assert_allclose(calls[0], s_c, atol=1e-12)
            np.testing.assert_allclose(calls[1], tp._inside(s_all, s_c, f), atol=1e-12)
            looked[off] = f
        else:
            w = looked[near]
            pred = np.ones(len(s_c) - 1, dtype=bool)
            m = min(len(s_c) - 1, len(w))
            pred[:m] = w[:m]
            pred[m - 1] = True
            more = f & ~pred
            assert len(calls) == 1 + bool(more.any()), (off, len(calls))
            np.testing.assert_allclose(calls[0], np.r_[s_c, tp._inside(s_all, s_c, pred)],
                                       atol=1e-12)
            if more.any():
                np.testing.assert_allclose(calls[1], tp._inside(s_all, s_c, more), atol=1e-12)
            looked[off] = f
        want = ref.evaluate(path, T, s_all)
        assert ev.feasible == want.feasible
        for name, m_ in want.margins.items():
            assert ev.margins[name].value == pytest.approx(m_.value, abs=1e-12), (off, name)


def _flags_by_loop(profile: dict[str, np.ndarray], n: int) -> np.ndarray:
    """refine_intervals' rule (its docstring) written period by period: the dip bound of period
    i is the largest second difference |μ_{j−1} − 2μ_j + μ_{j+1}| at the samples j of periods
    i − 1 … i + 1 (an end sample takes its neighbour's); the period is looked inside when
    min(μ_i, μ_{i+1}) − bound falls below the constraint's lowest sample, or to REFINE_ABS
    with some curvature."""
    out = np.zeros(n - 1, dtype=bool)
    for mu in profile.values():
        d2 = [abs(mu[j - 1] - 2 * mu[j] + mu[j + 1]) for j in range(1, n - 1)]
        at = [d2[0]] + d2 + [d2[-1]]                     # at every sample
        per = [max(at[i], at[i + 1]) for i in range(n - 1)]
        for i in range(n - 1):
            w = max(per[max(i - 1, 0)], per[i], per[min(i + 1, n - 2)])
            low = min(mu[i], mu[i + 1]) - w
            if low < min(mu) - 1e-12 or (low <= tp.REFINE_ABS and w > 1e-12):
                out[i] = True
    return out


def test_refine_intervals_is_its_rule_period_by_period():
    """Random margins of one to three constraints on 3 … 14 samples (smooth, kinked, near 0,
    flat) against the rule written as a loop; a boolean per period, whatever n."""
    rng = np.random.default_rng(7)
    for trial in range(300):
        n = int(rng.integers(3, 15))
        s = np.linspace(0, 1, n)
        prof = {}
        for c in ("tilt", "body_rate", "joint_position")[:int(rng.integers(1, 4))]:
            kind = trial % 4
            if kind == 0:
                mu = rng.uniform(0.0, 1.0) + rng.normal(size=n).cumsum() * 0.05
            elif kind == 1:
                mu = np.abs(s - rng.uniform()) * rng.uniform(0.1, 2) + rng.uniform(0, 0.01)
            elif kind == 2:
                mu = (s - rng.uniform()) ** 2 * rng.uniform(0, 1e-2) + rng.uniform(-1e-3, 2e-3)
            else:
                mu = np.full(n, rng.uniform(-0.5, 0.5))
            prof[c] = mu
        got = tp.refine_intervals(prof, n)
        assert got.dtype == bool and got.shape == (n - 1,)
        np.testing.assert_array_equal(got, _flags_by_loop(prof, n), err_msg=str((trial, prof)))
    # three samples of a straight margin: nothing to look inside (two or fewer: everything)
    assert not tp.refine_intervals({"tilt": np.array([0.2, 0.4, 0.6])}, 3).any()
    for n in (0, 1, 2):
        got = tp.refine_intervals({"tilt": np.full(n, 0.5)}, n)
        assert got.dtype == bool and got.shape == (max(n - 1, 0),) and got.all()
    for bad in ({}, {"tilt": np.r_[0.2, np.nan, 0.3, 0.4]}, {"tilt": np.ones(3)}):
        got = tp.refine_intervals(bad, 4)
        assert got.dtype == bool and got.shape == (3,) and got.all()


def weak_yaw_quad():
    """sym4 with a rotor moment ratio of 0.001 m: a yaw turn is bound by the rotors' thrust (the
    yaw torque needs a large thrust difference), an input limit none of the scaling guesses
    models."""
    text = """
name: weakyaw
base: {mass: 1.9, com: [0, 0, 0], inertia: [0.02, 0.02, 0.035]}
rotors: {layout: x, count: 4, arm_length: 0.22, max_thrust: 12.0, moment_ratio: 0.001}
tool: {parent: base, origin: {xyz: [0.1, 0, 0]}}
d_am: [0.4, 0.4, 0.2]
"""
    return VehicleModel(parse_vehicle(parse_yaml(text, "weakyaw.yaml")))


def test_the_dense_recheck_steps_by_milliseconds_from_the_control_rate_boundary():
    """A 6 rad yaw turn at 5 Hz bound by rotor thrust, with a 1.5 rad/s yaw-rate limit (8.75 s:
    ≥ 40 control periods, so searched at the control rate). The control samples miss the thrust
    peak: the control-rate boundary b_c fails the dense check (by SegmentConstraints). The
    presolve's dense re-check then steps +1 ms first (nothing models the rotor margin's scaling:
    the yaw rate's guess lies below b_c), then the secant through those two dense trials places
    the boundary b, then b − 1 ms: its last four calls. certify with a cap below b (b_c passes
    the control samples, the dense check nothing up to the cap): None."""
    rate = 5.0
    vm = weak_yaw_quad()
    path = move([0, 0, 0, 6.0])
    lim = limits(rate=1.5)
    ref = SegmentConstraints(vm, lim, None)

    def dense(ms):
        T = ms * MS
        return ref.evaluate(path, T, np.union1d(control_samples(T, rate, tp.DENSE),
                                                np.linspace(0, 1, tp.MIN_DENSE_SAMPLES)))

    def ctrl(ms):
        return ref.evaluate(path, ms * MS, control_samples(ms * MS, rate))

    for mode in ("presolve", "optimal"):
        sc = CountingConstraints(vm, lim, None)
        res = tp.solve(vm, sc, path, rate, mode, "w")
        b = round(res.T / MS)
        assert res.binding == "rotor_thrust" and res.iterations == sc.asked
        samples_of_the_dense_checks(sc, rate)
        assert dense(b).feasible and not dense(b - 1).feasible
        b_c = round(sc.asked_at[-4] / MS)
        assert ctrl(b_c).feasible and not ctrl(b_c - 1).feasible and b_c < b - 1
        assert not dense(b_c).feasible and not dense(b_c + 1).feasible
        assert sc.asked_at[-4:] == [round(x * MS, 9) for x in (b_c, b_c + 1, b, b - 1)], \
            sc.asked_at
        assert res.T_presolve == res.T
    s_guess = tp._Search(ref, path, rate)
    assert s_guess.guess(b_c, 1, True) < b_c
    assert tp.certify(ref, path, rate, b_c * MS, T_cap=(b - 1) * MS) is None
    got = tp.certify(ref, path, rate, b_c * MS, T_cap=b * MS)
    assert got is not None and got.T == pytest.approx(b * MS, abs=1e-12)


def test_certify_at_the_edges_of_its_cap_and_objective():
    """The velocity-bound move (boundary 8.75 s): a cap exactly at the boundary admits it, 1 ms
    below does not (from a guess at the cap too); a duration the objective prefers exactly on
    the grid is taken as it is; with no objective the boundary itself, also below 1 s (a tilt
    bound 0.05 m move: T* = √(L·max|h''|/(g tan θ)) ≈ 0.875 s, searched on the dense samples)."""
    vm = quad()
    path = move([2.0, 0, 0, 0])
    sc = SegmentConstraints(vm, limits(v=0.5), None)
    for guess in (5.0, 8.75):
        got = tp.certify(sc, path, RATE, guess, T_cap=8.75)
        assert got is not None and got.T == pytest.approx(8.75, abs=1e-12), guess
        assert tp.certify(sc, path, RATE, guess, T_cap=8.749) is None, guess
    assert tp.certify(sc, path, RATE, 5.0, T_cap=20.0, T_objective=11.25).T == \
        pytest.approx(11.25, abs=1e-12)
    assert tp.certify(sc, path, RATE, 5.0, T_cap=20.0, T_objective=30.0).T == \
        pytest.approx(20.0, abs=1e-12)                  # the objective's duration, capped
    L, tilt = 0.05, 0.05
    u = np.linspace(0, 1, 200001)
    h2 = 420 * u ** 2 * (1 - u) ** 2 * (1 - 2 * u)
    T_star = math.sqrt(L * np.abs(h2).max() / (9.80665 * math.tan(tilt)))
    assert T_star < 1.0
    short = move([L, 0, 0, 0])
    sct = SegmentConstraints(vm, limits(v=5.0, tilt=tilt), None)
    for guess in (0.5, T_star, 1.5):
        got = tp.certify(sct, short, RATE, guess, T_cap=5.0)
        assert abs(got.T - T_star) <= MS + 1e-6 and got.binding == "tilt", guess
        ok, below = boundary_by_evaluation(sct, short, got.T)
        assert ok and not below.feasible


def test_binding_is_the_most_violated_constraint_of_an_evaluation_made_at_t_minus_1_ms():
    """_binding looks up what the search already evaluated at T − 1 ms — control rate first, with
    inputs or kinematic only, then the dense samples — and names its most violated constraint
    (not the first by name); nothing there (or T = 1 ms, whose T − 1 ms is no duration): the
    smallest margin at T."""
    at_T = Evaluation(5.0, np.zeros(1), {"rotor_thrust": Margin(0.01, 0, "r"),
                                         "tilt": Margin(0.2, 0, "roll")}, None)

    def viol(**m):
        return Evaluation(4.999, np.zeros(1), {k: Margin(v, 0, k) for k, v in m.items()}, None)

    below = tp._key(5.0 - MS)
    cases = [({(below, 1, True): viol(tilt=-0.3, base_velocity=-0.1, corridor=0.5)}, "tilt"),
             ({(below, 1, False): viol(joint_velocity=-0.4, body_rate=-0.2)}, "joint_velocity"),
             ({(below, tp.DENSE, True): viol(tilt=-0.1, rotor_thrust=-0.2)}, "rotor_thrust"),
             ({(below, tp.DENSE, False): viol(corridor=-0.1, base_velocity=-0.05)}, "corridor"),
             ({(below, 1, True): viol(tilt=0.1),
               (below, tp.DENSE, True): viol(tilt=-0.01, body_torque=-0.02)}, "body_torque"),
             ({(below, 1, True): viol(tilt=-0.1), (below, 1, False): viol(body_rate=-0.9)},
              "tilt"),
             ({(tp._key(5.0), 1, True): viol(tilt=-0.1)}, "rotor_thrust"),
             ({}, "rotor_thrust")]
    for entries, want in cases:
        s = search_of()
        s.cache.update(entries)
        assert tp._binding(s, 5.0, at_T) == want, entries
    s = search_of()
    s.cache[(tp._key(0.0), 1, True)] = viol(tilt=-0.5)
    assert tp._binding(s, MS, at_T) == "rotor_thrust"


def test_merge_keeps_the_first_sample_of_a_tie():
    """Like argmin: where the extra samples only equal the minimum, the base's sample stays."""
    a = Evaluation(2.0, np.array([0.0, 1.0]), {"tilt": Margin(0.2, 1, "roll")}, None)
    b = Evaluation(2.0, np.array([0.5, 1.5]), {"tilt": Margin(0.2, 0, "pitch")}, None)
    assert tp._merge(a, b).margins["tilt"] == Margin(0.2, 1, "roll")


def test_below_a_conservative_presolve_the_kinematic_boundary_comes_first():
    """quad_boom climbing 1.5 m while moving 1 m (tilt limit 0.8 rad): eq. (18)'s bound (Lemma 2's
    thrust interval, conservative for the boom's offset CoM) is feasible at once and 1 ms below
    it too, so the optimal search looks below it: first the kinematic boundary Tk (stage 1 of
    the flatness map only), then the input boundary in (Tk, T_ps]. Checked by SegmentConstraints:
    Tk − 1 ms kinematically infeasible, Tk not; the result a boundary bound by the body torque,
    below the presolve; and no input margin computed at any duration below Tk."""
    from conftest import model

    vm = model("quad_boom")
    path = move([1.0, 0, 1.5, 0], 4 + vm.k)
    lim = limits(tilt=0.8, v=5.0, rate=20.0)
    ref = SegmentConstraints(vm, lim, None)
    T_ps = tp.presolve_bound(vm, ref, path)
    sc = CountingConstraints(vm, lim, None)
    res = tp.solve(vm, sc, path, RATE, "optimal", "w")
    ps = math.ceil(T_ps / MS - 1e-9)
    assert res.T_presolve == pytest.approx(ps * MS, abs=1e-12)
    assert ref.evaluate(path, (ps - 1) * MS, control_samples((ps - 1) * MS, RATE)).feasible
    ok, below = boundary_by_evaluation(ref, path, res.T)
    assert ok and not below.feasible and res.binding == below.binding == "body_torque"
    assert res.T < res.T_presolve - 0.1

    def kin_ok(ms):
        ev = ref.screen(path, ms * MS, control_samples(ms * MS, RATE))[0]
        return all(m.value >= -tp.TOL for m in ev.margins.values())

    Tk = min(T for T in sc.asked_at if kin_ok(round(T / MS)))
    assert not kin_ok(round(Tk / MS) - 1)
    assert min(sc.inputs_at) >= Tk, (Tk, sc.inputs_at)
    assert res.iterations == sc.asked
    samples_of_the_dense_checks(sc)


def _every_dense(ref, path, T, rate=RATE):
    return ref.evaluate(path, T, np.union1d(control_samples(T, rate, tp.DENSE),
                                            np.linspace(0, 1, tp.MIN_DENSE_SAMPLES)))


def _same_margins(ev, want, names=None):
    assert ev.feasible == want.feasible
    for name, m in want.margins.items():
        if names is None or name in names:
            assert ev.margins[name].value == pytest.approx(m.value, abs=1e-12), name


def test_what_a_dense_check_evaluated_answers_the_control_rate_questions_without_a_call():
    """After the dense check at T (its control samples screened in the same call as the
    predicted periods, or first), the control-rate evaluations at T — kinematic only and with
    the inputs — are known: no further flatness-map call (the inputs completed from the kept
    stage-1 state), equal to SegmentConstraints at the control samples."""
    vm = quad()
    path = move([2.0, 0.6, 0.0, 0.6])
    lim = limits(v=0.5, tilt=0.1, rate=0.9)
    ref = SegmentConstraints(vm, lim, None)
    for first in (False, True):                     # the dense check kinematic only, or full
        sc = CountingConstraints(vm, lim, None)
        s = tp._Search(sc, path, RATE)
        s.eval(9.0, tp.DENSE)                       # periods known for 9.005 s (5 ms away)
        n0 = sc.asked
        ev = s.eval(9.005, tp.DENSE, first)
        assert sc.asked - n0 in (1, 2)
        n1 = sc.asked
        ctrl = ref.evaluate(path, 9.005, control_samples(9.005, RATE))
        kin = s.eval(9.005, 1, False)
        full = s.eval(9.005, 1, True)
        assert sc.asked == n1, (first, sc.asked_at[n1:])
        _same_margins(full, ctrl)
        _same_margins(kin, ctrl, tp.KINEMATIC)
        assert set(kin.margins) <= set(tp.KINEMATIC)
        _same_margins(ev, _every_dense(ref, path, 9.005), None if first else tp.KINEMATIC)
        # the kinematic verdict of the full dense check (every period it looked inside covers
        # those the kinematic margins call for): known too, kinematic margins only
        if first:
            dense_kin = s.eval(9.005, tp.DENSE, False)
            assert sc.asked == n1 and set(dense_kin.margins) <= set(tp.KINEMATIC)
            _same_margins(dense_kin, _every_dense(ref, path, 9.005), tp.KINEMATIC)


def test_a_dense_check_after_the_control_rate_one_evaluates_only_the_dense_samples():
    """The control-rate evaluation at T known first: the dense check adds one call with the
    dense samples of the periods the margins call for (none of the control samples again), or
    none at all where no period needs looking into (hover: every margin constant); at a short
    duration it is one call of every dense sample. Results against every dense sample."""
    vm = quad()
    lim = limits(v=0.5, tilt=0.1, rate=0.9)
    ref = SegmentConstraints(vm, lim, None)
    for path, T in ((move([2.0, 0.6, 0.0, 0.6]), 9.0), (move([0.0, 0.0, 0.0, 0.0]), 9.0),
                    (move([0.2, 0.05, 0.0, 0.1]), 1.5)):
        sc = CountingConstraints(vm, lim, None)
        s = tp._Search(sc, path, RATE)
        assert s.eval(T, 1).feasible
        n0 = sc.asked
        ev = s.eval(T, tp.DENSE)
        s_c = control_samples(T, RATE)
        s_all = np.union1d(control_samples(T, RATE, tp.DENSE),
                           np.linspace(0, 1, tp.MIN_DENSE_SAMPLES))
        calls = sc.samples[n0:]
        if len(s_c) - 1 < tp.REFINE_MIN_PERIODS:
            assert len(calls) == 1 and len(calls[0]) == len(s_all)
        else:
            flags = tp.refine_intervals(ref.evaluate(path, T, s_c).profile, len(s_c))
            want = tp._inside(s_all, s_c, flags)
            assert len(calls) == (1 if want.size else 0)
            if want.size:
                np.testing.assert_allclose(calls[0], want, atol=1e-12)
        _same_margins(ev, _every_dense(ref, path, T))


def test_forty_control_periods_are_refined_fewer_are_evaluated_whole():
    """REFINE_MIN_PERIODS = 40: at 1.6 s (25 Hz: exactly 40 periods) the dense check refines
    (the control samples first, then the periods their margins call for: two calls); at
    1.56 s (39 periods) it evaluates every dense sample in one call."""
    vm = quad()
    path = move([0.2, 0.05, 0.0, 0.1])
    lim = limits(v=0.5, tilt=0.1, rate=0.9)
    ref = SegmentConstraints(vm, lim, None)
    for T, periods, calls in ((1.6, 40, 2), (1.56, 39, 1)):
        assert len(control_samples(T, RATE)) - 1 == periods
        sc = CountingConstraints(vm, lim, None)
        ev = tp._Search(sc, path, RATE).eval(T, tp.DENSE)
        assert sc.asked == calls, (T, [len(x) for x in sc.samples])
        if calls == 2:
            np.testing.assert_allclose(sc.samples[0], control_samples(T, RATE), atol=1e-12)
        _same_margins(ev, _every_dense(ref, path, T))


def test_the_presolve_finds_the_kinematic_boundary_before_it_computes_an_input():
    """The velocity-bound move on a quad whose CoM hangs 0.1 m below the base (the base swings
    with the tilt: the hover-attitude estimate L·max h'/v = 8.75 s is 28 ms long). Its first
    trial, 0.998 × the estimate, is feasible; the velocity margin's 1/T scaling from it (checked
    here from SegmentConstraints' margin) rounds to the boundary b; then b − 1 ms and b's dense
    check: four calls, and the input margins computed only at b (its control samples and its
    dense check), none at the kinematic trials above it."""
    vm = quad(com=(0.0, 0.0, -0.1))
    path = move([2.0, 0, 0, 0])
    lim = limits(v=0.5)
    ref = SegmentConstraints(vm, lim, None)
    sc = CountingConstraints(vm, lim, None)
    res = tp.solve(vm, sc, path, RATE, "presolve", "w")
    b = round(res.T / MS)
    ok, below = boundary_by_evaluation(ref, path, res.T)
    assert ok and not below.feasible and res.binding == "base_velocity"
    first = math.floor(0.998 * tp.rate_estimate(vm, ref, path) / MS)
    assert first > b
    mu = ref.evaluate(path, first * MS, control_samples(first * MS, RATE)).margins
    assert round(first * (1 - mu["base_velocity"].value)) == b
    assert sc.asked_at == [round(x * MS, 9) for x in (first, b, b - 1, b)], sc.asked_at
    assert sc.inputs_at == [round(b * MS, 9)] * 2, sc.inputs_at


def test_certify_descends_a_hover_to_one_millisecond_by_doubling_steps():
    """A hover (the path never moves: feasible at any duration): from a 5 s guess the descent
    steps 1, 2, 4 … ms down, the last one to 1 ms — ⌈log2(5000)⌉ = 13 trials after the guess —
    and the dense check at 1 ms: 15 flatness-map calls, T = 1 ms."""
    vm = quad()
    path = move([0.0, 0, 0, 0])
    sc = CountingConstraints(vm, limits(), None)
    res = tp.certify(sc, path, RATE, 5.0, T_cap=20.0)
    assert res.T == pytest.approx(MS, abs=1e-15) and res.evaluation.feasible
    assert res.iterations == sc.asked == 1 + math.ceil(math.log2(5000)) + 1, sc.asked_at
    steps = np.diff(np.array(sc.asked_at[:-1]) / MS)
    np.testing.assert_allclose(steps[:-1], -(2.0 ** np.arange(len(steps) - 1)), atol=1e-6)


def test_the_slowest_duration_at_its_regime_edges_and_a_move_slower_than_600_s():
    """4 × the estimate exactly 600 s is still "at least 600 s"; exactly the sample budget
    (100 000 samples at 25 Hz: 4000 s) is still 4 × the estimate. A 200 m move at 0.5 m/s needs
    L·max h'/v = 875 s: the search goes up to 4 × 875 s, not 600 s, and ends there."""
    assert tp.slowest_duration(150.0, 25.0) == (600.0, "the slowest considered: at least 600 s")
    assert tp.slowest_duration(1000.0, 25.0) == (
        4000.0, "the slowest considered: 4 × the velocity-limit estimate 1000 s")
    vm = quad()
    sc = SegmentConstraints(vm, limits(v=0.5), None)
    res = tp.solve(vm, sc, move([200.0, 0, 0, 0]), RATE, "presolve", "w")
    assert abs(res.T - 200.0 * 2.1875 / 0.5) <= MS and res.binding == "base_velocity"


def weak_shoulder():
    text = (ROOT / "plants" / "am3dof_gripper.yaml").read_text()
    old = "limits: {lower: -0.5, upper: 2.0, velocity: 5.5, effort: 6.0}"
    assert old in text
    text = text.replace(old, "limits: {lower: -0.5, upper: 2.0, velocity: 5.5, effort: 0.05}")
    return VehicleModel(parse_vehicle(parse_yaml(text, "weak.yaml")))


def test_an_input_limit_violated_at_rest_is_infeasible_at_any_duration():
    """The shoulder's effort limit 0.05 N·m is below the static torque of holding the arm out:
    every kinematic constraint holds slowly, the joint torque at no duration: infeasible,
    naming the joint torque at the slowest duration (the dense check there) with its hint."""
    vm = weak_shoulder()
    sc = SegmentConstraints(vm, limits(), None)
    delta = np.zeros(4 + vm.k)
    delta[0] = 0.5
    path = move(delta, 4 + vm.k, start=(0.0, 0.0, 1.5, 0.0, 0.5))
    slow = sc.evaluate(path, 600.0, control_samples(600.0, RATE))
    assert slow.violations() == ["joint_torque"]
    with pytest.raises(InfeasibleError) as ei:
        tp.solve(vm, sc, path, RATE, "presolve", "arm")
    e = ei.value
    assert e.waypoint == "arm" and e.constraint == "joint_torque"
    assert e.detail.startswith("violated even at T = 600 s (the slowest considered: at least "
                               "600 s): joint 'shoulder_pitch' needs")
    assert e.detail.endswith(tp._HINTS["joint_torque"])


def test_a_path_out_of_its_corridor_at_the_control_samples_names_the_box():
    """A 1 m move whose box ends 0.5 m short (the base's own margin goes through every control
    sample): kinematically infeasible at every duration, the message measured in that box."""
    from amplan.mission.types import Box

    vm = quad()
    box = Box(np.array([-1.0, -1.0, 0.5]), np.array([0.5, 1.0, 2.5]))
    sc = SegmentConstraints(vm, limits(), (box,))
    with pytest.raises(InfeasibleError) as ei:
        tp.solve(vm, sc, move([1.0, 0, 0, 0]), RATE, "optimal", "out")
    e = ei.value
    assert e.constraint == "corridor" and "(the slowest considered: at least 600 s)" in e.detail
    assert "the vehicle's base leaves corridor box 1 by " in e.detail
    assert " m on x upper" in e.detail
    assert e.detail.endswith(tp._HINTS["corridor"])
