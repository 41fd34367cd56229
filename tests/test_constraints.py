"""Table I margins (amplan.plan.constraints) against the definitions applied by hand.

A small two-piece Bernstein path is evaluated by SegmentConstraints on both backends; every
margin is recomputed here from the state, independently of the module's formulas:
- the jets from PiecewisePath.eval (not `path_jets`), the state from the flatness map (whose own
  oracles are in test_flatness.py), the ZYX angles read back by SciPy;
- the inputs by Pinocchio RNEA on (q, v, a) written here;
- the rotor margin as a linear program (SciPy HiGHS): the largest slack s, in units of f_max,
  of an allocation f with A f = [f_t, τ_b] and s·f_max ≤ f ≤ (1 − s)·f_max;
- the corridor from points on every solid's surface placed by the forward kinematics of
  conftest (not amplan.vehicle.geometry's closed forms).
Each margin is (limit − value)/scale at the tighter side, the worst over samples and components
(README, Table I): value, sample and component label are all checked.
"""
from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import linprog
from scipy.spatial.transform import Rotation

from amplan.dynamics.flatness import FlatJets, kinematics
from amplan.mission.types import Box, Limits
from amplan.plan.constraints import (TOL, Evaluation, Margin, SegmentConstraints, control_samples,
                                     path_jets, range_margin)
from amplan.plan.poly import PiecewisePath
from amplan.vehicle import VehicleModel
from amplan.vehicle.loader import parse_vehicle
from amplan.yamlio import parse_yaml

from conftest import G, ROOT, model, vehicle_bounds

T = 2.5
RATE = 20.0


def asymmetric_gripper() -> VehicleModel:
    """am3dof_gripper with a shoulder that turns faster one way and lifts less than it holds."""
    text = (ROOT / "plants" / "am3dof_gripper.yaml").read_text()
    text = text.replace("velocity: 5.5, effort: 6.0}",
                        "velocity: [-0.4, 0.9], effort: [-6.0, 1.5]}", 1)
    return VehicleModel(parse_vehicle(parse_yaml(text, "asym.yaml")))


def small_path(vm, seed: int, pieces: int = 2, amp: float = 0.25) -> PiecewisePath:
    """A random C⁰ path of `pieces` degree-7 pieces around hover at (0, 0, 1.5), joints inside
    their limits (the Bernstein convex hull)."""
    rng = np.random.default_rng(seed)
    n = 4 + vm.k
    ctrl = np.empty((pieces, 8, n))
    ctrl[..., :3] = rng.uniform(-amp, amp, (pieces, 8, 3)) + [0.0, 0.0, 1.5]
    ctrl[..., 3] = rng.uniform(-0.6, 0.6, (pieces, 8))
    lo, hi = vm.eta_lower, vm.eta_upper
    ctrl[..., 4:] = rng.uniform(lo + 0.2 * (hi - lo), hi - 0.2 * (hi - lo), (pieces, 8, vm.k))
    for p in range(1, pieces):
        ctrl[p, 0] = ctrl[p - 1, -1]
    return PiecewisePath(ctrl, np.linspace(0.0, 1.0, pieces + 1))


LIMITS = Limits(corridor=None, base_velocity=np.array([0.5, 0.45, 0.3]),
                body_rate=np.array([0.9, 0.8, 0.5]), tilt=0.12)
BOXES = (Box(np.array([-0.6, -0.55, 1.0]), np.array([0.5, 0.6, 2.1])),
         Box(np.array([-0.5, -0.6, 1.1]), np.array([0.55, 0.5, 2.0])))


def jets_by_hand(path, s, T):
    t = s * T
    return FlatJets(t, *(path.eval(s, d) / T ** d for d in range(5)))


def rotor_margin_lp(A, f_max, w) -> float:
    """max s: A f = w, s f_max ≤ f ≤ (1 − s) f_max (variables f, s)."""
    n = len(f_max)
    c = np.r_[np.zeros(n), -1.0]
    A_ub = np.block([[-np.eye(n), f_max[:, None]], [np.eye(n), f_max[:, None]]])
    b_ub = np.r_[np.zeros(n), f_max]
    res = linprog(c, A_ub=A_ub, b_ub=b_ub, A_eq=np.c_[A, np.zeros(4)], b_eq=w,
                  bounds=[(None, None)] * n + [(None, 0.5)], method="highs")
    assert res.status == 0, res.message
    return -res.fun


def worst(values, labels):
    """(margin, sample, label) of an (N, c) table: the sample with the smallest margin and its
    smallest component."""
    i = int(np.argmin(values.min(axis=1)))
    c = int(np.argmin(values[i]))
    return values[i, c], i, labels[c]


def oracle(vm, limits, boxes, path, s, T):
    """Every Table I margin of the path at s, by hand: {name: (values (N, c), labels)}."""
    kin = kinematics(vm, jets_by_hand(path, s, T))
    N = len(s)
    names = vm.desc.joint_names
    out = {}
    rpy = Rotation.from_matrix(kin.R).as_euler("ZYX")[:, ::-1]
    out["tilt"] = ((limits.tilt - np.abs(rpy[:, :2])) / limits.tilt, ["roll", "pitch"])
    out["base_velocity"] = ((limits.base_velocity - np.abs(kin.v)) / limits.base_velocity,
                            ["x", "y", "z"])
    out["body_rate"] = ((limits.body_rate - np.abs(kin.omega)) / limits.body_rate,
                        ["x", "y", "z"])
    half = (vm.eta_upper - vm.eta_lower) / 2
    out["joint_position"] = (np.hstack([(kin.eta - vm.eta_lower) / half,
                                        (vm.eta_upper - kin.eta) / half]),
                             [f"{n} lower" for n in names] + [f"{n} upper" for n in names])
    lo_v, hi_v = vm.eta_vel_lo, vm.eta_vel_hi
    out["joint_velocity"] = (np.where(kin.deta >= 0, (hi_v - kin.deta) / hi_v,
                                      (kin.deta - lo_v) / -lo_v), list(names))
    # inputs: Pinocchio RNEA
    data = vm.model.createData()
    tau = np.empty((N, 6 + vm.k))
    for n in range(N):
        R = kin.R[n]
        v_loc = R.T @ kin.v[n]
        q = np.r_[kin.p[n], Rotation.from_matrix(R).as_quat(), kin.eta[n]]
        a = np.r_[R.T @ kin.a[n] - np.cross(kin.omega[n], v_loc), kin.alpha[n], kin.ddeta[n]]
        tau[n] = pin.rnea(vm.model, data, q, np.r_[v_loc, kin.omega[n], kin.deta[n]], a)
    f_t = tau[:, 2]
    ft_max = vm.f_max.sum()
    out["total_thrust"] = (np.column_stack([f_t / ft_max, (ft_max - f_t) / ft_max]),
                           ["min", "max"])
    tmax = vm.desc.body_torque_max
    out["body_torque"] = ((tmax - np.abs(tau[:, 3:6])) / tmax, ["x", "y", "z"])
    lo_e, hi_e = vm.eta_effort_lo, vm.eta_effort_hi
    te = tau[:, 6:]
    out["joint_torque"] = (np.where(te >= 0, (hi_e - te) / hi_e, (te - lo_e) / -lo_e),
                           list(names))
    rotor = np.array([rotor_margin_lp(vm.allocation, vm.f_max, np.r_[f_t[n], tau[n, 3:6]])
                      for n in range(N)])
    out["rotor_thrust"] = (rotor[:, None], None)   # the value; the label: a quad's rotor below
    # corridor: per group, box by piece
    if boxes is not None:
        piece = np.minimum((s * (len(path.breaks) - 1)).astype(int), len(path.breaks) - 2)
        groups = vm.geometry.groups
        vals = np.empty((N, 6 * len(groups)))
        for n in range(N):
            b = boxes[piece[n]] if len(boxes) > 1 else boxes[0]
            half_b = (b.hi - b.lo) / 2
            glo, ghi = vehicle_bounds(vm, kin.R[n], kin.p[n], kin.eta[n], n=256)
            vals[n] = np.hstack([(glo - b.lo) / half_b, (b.hi - ghi) / half_b]).ravel()
        labels = [f"{c} {side} ({g})" for g in groups for side in ("lower", "upper")
                  for c in "xyz"]
        out["corridor"] = (vals, labels)
    return out, kin, f_t, tau


@pytest.fixture(scope="module")
def case():
    vm = asymmetric_gripper()
    path = small_path(vm, 3)
    s = control_samples(T, RATE)
    return vm, path, s, oracle(vm, LIMITS, BOXES, path, s, T)


# a capsule's extent from 256 directions is within r·(1 − cos(~2π/16)) ≈ 2 % of r ≈ 0.6 mm of the
# exact one (only inside: the points lie on the surface): over half-widths ≥ 0.5 m, < 2e-3
CORRIDOR_TOL = 2e-3


@pytest.mark.parametrize("backend", ["numpy", "native"])
def test_every_margin_equals_its_definition(case, backend):
    vm, path, s, (want, kin, f_t, tau) = case
    sc = SegmentConstraints(vm, LIMITS, BOXES, backend=backend)
    assert sc.backend == backend
    ev = sc.evaluate(path, T, s)
    np.testing.assert_allclose(ev.t, s * T, rtol=0, atol=1e-15)
    assert ev.T == T and set(ev.margins) == set(want)
    for name, (vals, labels) in want.items():
        got = ev.margins[name]
        if name == "corridor":
            v, i, lab = worst(vals, labels)
            assert got.value == pytest.approx(v, abs=CORRIDOR_TOL), name
            assert got.value <= v + 1e-12      # the sampled surface is inside the exact extent
            np.testing.assert_allclose(ev.profile[name], vals.min(axis=1), atol=CORRIDOR_TOL)
            continue
        np.testing.assert_allclose(ev.profile[name], vals.min(axis=1), atol=1e-9, err_msg=name)
        v, i, lab = worst(vals, labels or ["?"])
        assert got.value == pytest.approx(v, abs=1e-9), name
        assert got.sample == i, name
        if labels is not None:
            assert got.detail == lab, name
    # the quadrotor's allocation is unique: the binding rotor and side, by hand
    f = np.linalg.solve(vm.allocation, np.column_stack([f_t, tau[:, 3:6]]).T).T
    slack = np.hstack([f / vm.f_max, (vm.f_max - f) / vm.f_max])
    v, i, lab = worst(slack, [f"rotor {r} min" for r in range(1, 5)] +
                      [f"rotor {r} max" for r in range(1, 5)])
    assert ev.margins["rotor_thrust"] == Margin(pytest.approx(v, abs=1e-9), i, lab)
    if backend == "numpy":
        assert ev.kin is not None
        np.testing.assert_allclose(ev.kin.p, kin.p, atol=1e-12)


def test_the_head_and_the_screen_see_only_their_part(case):
    """screen_split's head margins are those of the first `head` samples alone; screen has the
    kinematic margins only; finish without inputs adds none."""
    vm, path, s, (want, *_) = case
    head = 17
    for backend in ("numpy", "native"):
        sc = SegmentConstraints(vm, LIMITS, BOXES, backend=backend)
        ev, ev_h, pk = sc.screen_split(path, T, s, head)
        assert set(ev.margins) == {"corridor", "joint_position", "tilt", "base_velocity",
                                   "body_rate", "joint_velocity"}
        assert len(ev_h.t) == head
        for name in ev.margins:
            if name == "corridor":
                continue
            vals, labels = want[name]
            v, i, lab = worst(vals[:head], labels)
            assert ev_h.margins[name] == Margin(pytest.approx(v, abs=1e-9), i, lab), name
            np.testing.assert_allclose(ev_h.profile[name], vals[:head].min(axis=1), atol=1e-9)
        full, full_h = sc.finish_split(ev, ev_h, pk)
        for name in ("joint_torque", "body_torque", "total_thrust", "rotor_thrust"):
            vals, labels = want[name]
            assert full_h.margins[name].value == pytest.approx(vals[:head].min(), abs=1e-9)
            assert full.margins[name].value == pytest.approx(vals.min(), abs=1e-9)
        kin_only = sc.finish(*sc.screen(path, T, s), with_inputs=False)
        assert set(kin_only.margins) == set(ev.margins)


def test_value_table_columns_are_the_components(case):
    """value_table (for optimizers): one column per (constraint, component) of table_columns,
    each the margin by hand at that sample (both backends)."""
    vm, path, s, (want, *_) = case
    jets = np.hstack([path.eval(s, d) / T ** d for d in range(5)])
    for backend in ("numpy", "native"):
        sc = SegmentConstraints(vm, LIMITS, BOXES, backend=backend)
        cols = sc.table_columns
        tab = sc.value_table(jets, s, path.breaks)
        assert tab.shape == (len(s), len(cols))
        for name, (vals, labels) in want.items():
            idx = [c for c, (n, _) in enumerate(cols) if n == name]
            if name == "corridor":
                np.testing.assert_allclose(tab[:, idx], vals, atol=CORRIDOR_TOL)
            elif name == "rotor_thrust":
                np.testing.assert_allclose(tab[:, idx].min(axis=1), vals[:, 0], atol=1e-9)
            else:
                assert [cols[c][1] for c in idx] == labels, name
                np.testing.assert_allclose(tab[:, idx], vals, atol=1e-9, err_msg=name)
        with pytest.raises(ValueError, match="3 pieces for 2 corridor boxes"):
            sc.value_table(jets, s, np.linspace(0, 1, 4))
        bad = jets.copy()
        bad[4, 2 * (4 + vm.k) + 2] = -G - 1.0          # p̈_z + g < 0 at sample 4
        assert sc.value_table(bad, s, path.breaks) is None


def test_free_fall_is_a_total_thrust_violation_at_its_sample():
    """A path that falls faster than g at some sample: total thrust 'min' at −∞ there (the
    thrust cannot point up), named at the sample nearest the singular time, in the head only if
    it lies in the head."""
    vm = model("quad_boom")
    ctrl = np.zeros((1, 8, 4))
    # z(s) = 1.5 − 30 s⁴ (1 − s)³-like drop: Bernstein control points of a steep dip
    ctrl[0, :, 2] = [1.5, 1.5, 1.5, 1.5, -6.0, 1.5, 1.5, 1.5]
    path = PiecewisePath(ctrl, np.array([0.0, 1.0]))
    Tn = 1.0
    s = control_samples(Tn, 20.0)
    az = path.eval(s, 2)[:, 2] / Tn ** 2 + G
    first = int(np.argmax(az <= 1e-6 * G))
    assert 0 < first < len(s) - 1
    for backend in ("numpy", "native"):
        sc = SegmentConstraints(vm, LIMITS, None, backend=backend)
        ev = sc.evaluate(path, Tn, s)
        assert ev.margins == {"total_thrust": Margin(-np.inf, first, "min")}
        assert not ev.feasible and ev.binding == "total_thrust"
        assert ev.violations() == ["total_thrust"]
        ev, ev_h, pk = sc.screen_split(path, Tn, s, first + 1)
        assert pk is None and ev_h.margins == ev.margins and len(ev_h.t) == first + 1
        ev, ev_h, pk = sc.screen_split(path, Tn, s, first)
        # the head alone does not fall: its kinematic margins, no thrust verdict yet
        assert "total_thrust" not in ev_h.margins and np.isfinite(ev_h.margins["tilt"].value)


def test_range_margin_each_side_by_its_own_limit():
    lo, hi = np.array([-2.0, -1.0]), np.array([4.0, 1.0])
    x = np.array([[3.0, -0.25], [-1.5, 0.5], [0.0, -1.5]])
    # (hi − x)/hi for x ≥ 0, (x − lo)/(−lo) below
    want = np.array([[0.25, 0.75], [0.25, 0.5], [1.0, -0.5]])
    np.testing.assert_allclose(range_margin(x, lo, hi), want, rtol=0, atol=1e-15)


def test_control_samples_at_the_rate_and_the_end():
    np.testing.assert_allclose(control_samples(1.0, 4.0), [0, 0.25, 0.5, 0.75, 1.0], atol=1e-15)
    # 1.1 s at 4 Hz: 0 … 1.0 s, then the end 1.1 s
    np.testing.assert_allclose(control_samples(1.1, 4.0) * 1.1, [0, 0.25, 0.5, 0.75, 1.0, 1.1],
                               atol=1e-12)
    np.testing.assert_allclose(control_samples(0.5, 4.0, density=2),
                               [0, 0.25, 0.5, 0.75, 1.0], atol=1e-15)
    # a duration a rounding error short of a whole number of periods keeps its last period
    assert len(control_samples(3 * 0.1 - 1e-12, 10.0)) == 4


def test_path_jets_are_the_time_derivatives_of_the_path():
    """path_jets (one basis for all derivatives) against PiecewisePath.eval scaled by T^-d, on
    pieces of unequal length, at the ends and at the breaks; a single piece too."""
    vm = model("quad_1dof")
    path = small_path(vm, 5, pieces=3)
    path = PiecewisePath(path.ctrl, np.array([0.0, 0.2, 0.7, 1.0]))
    s = np.r_[0.0, 0.2, np.linspace(0.01, 0.99, 23), 0.7, 1.0]
    for n in (3, 5):
        got = path_jets(path, s, 1.7, n)
        assert len(got) == n
        for d in range(n):
            np.testing.assert_allclose(got[d], path.eval(s, d) / 1.7 ** d, rtol=1e-10,
                                       atol=1e-10)
    one = small_path(vm, 6, pieces=1)
    got = path_jets(one, np.array([0.0, 0.5, 1.0]), 2.0)
    for d in range(5):
        np.testing.assert_allclose(got[d], one.eval(np.array([0.0, 0.5, 1.0]), d) / 2.0 ** d,
                                   rtol=1e-10, atol=1e-10)
    # degree 3 asks for a 4th derivative that is zero
    cubic = PiecewisePath(one.ctrl[:, ::2], np.array([0.0, 1.0]))
    assert np.abs(path_jets(cubic, np.array([0.3, 0.8]), 1.0)[4]).max() == 0


def test_evaluation_verdicts_use_the_tolerance():
    m = {"tilt": Margin(-0.5 * TOL, 3, "roll"), "body_rate": Margin(0.2, 0, "x"),
         "rotor_thrust": Margin(-2 * TOL, 1, "rotor 2 max")}
    ev = Evaluation(1.0, np.zeros(4), m, None)
    assert not ev.feasible and ev.violations() == ["rotor_thrust"]
    assert ev.binding == "rotor_thrust"
    ok = Evaluation(1.0, np.zeros(4), {k: v for k, v in m.items() if k != "rotor_thrust"}, None)
    assert ok.feasible and ok.violations() == [] and ok.binding == "tilt"


def test_unknown_backend_and_no_arm():
    vm = model("quad_boom")
    with pytest.raises(ValueError, match="'fortran'"):
        SegmentConstraints(vm, LIMITS, None, backend="fortran")
    path = small_path(vm, 7, pieces=1)
    s = control_samples(T, RATE)
    for backend in ("numpy", "native"):
        ev = SegmentConstraints(vm, LIMITS, None, backend=backend).evaluate(path, T, s)
        for name in ("corridor", "joint_position", "joint_velocity", "joint_torque"):
            assert ev.margins[name] == Margin(np.inf, 0, "")


def test_corridor_values_of_a_full_state(case):
    """corridor_values takes the full state too (FlatKinematics, the chain state it carries or,
    without one, the arm's configuration): the same values as the surface points give, with
    one box or a box per sample."""
    from amplan.plan.constraints import corridor_values
    from amplan.vehicle.model import ArmJets

    vm, path, s, (want, kin, *_) = case
    b = BOXES[0]
    half = (b.hi - b.lo) / 2
    groups = vm.geometry.groups
    by_hand = np.array([np.hstack([(lo - b.lo) / half, (b.hi - hi) / half]).ravel()
                        for lo, hi in (vehicle_bounds(vm, kin.R[n], kin.p[n], kin.eta[n], n=256)
                                       for n in range(len(s)))])
    assert by_hand.shape == (len(s), 6 * len(groups))
    stateless = dataclasses.replace(kin, arm=ArmJets(kin.arm.c, kin.arm.dc, kin.arm.ddc, None))
    for k in (kin, stateless):
        got = corridor_values(vm, k, b.lo, b.hi, half)
        np.testing.assert_allclose(got, by_hand, atol=CORRIDOR_TOL)
        assert (got <= by_hand + 1e-12).all()
        per_sample = corridor_values(vm, k, np.tile(b.lo, (len(s), 1)), np.tile(b.hi, (len(s), 1)),
                                     np.tile(half, (len(s), 1)))
        np.testing.assert_array_equal(per_sample, got)
    # no arm: the base's solids alone
    q = model("quad_boom")
    qpath = small_path(q, 7, pieces=1)
    qkin = kinematics(q, jets_by_hand(qpath, s, T))
    got = corridor_values(q, qkin, b.lo, b.hi, half)
    for n in (0, 20, len(s) - 1):
        lo, hi = vehicle_bounds(q, qkin.R[n], qkin.p[n], np.zeros(0), n=256)
        np.testing.assert_allclose(got[n], np.hstack([(lo - b.lo) / half, (b.hi - hi) / half])
                                   .ravel(), atol=CORRIDOR_TOL)


@pytest.mark.parametrize("backend", ["numpy", "native"])
def test_one_box_for_every_piece_and_empty_heads(case, backend):
    """A single corridor box holds for every piece (value_table too); a head of 0 samples has
    no worst sample (every margin +inf at sample 0, no label); evaluate without inputs has the
    kinematic margins only; one sample with one component (a 1-joint arm's velocity) is a
    margin like any other."""
    vm, path, s, (want, *_) = case
    sc = SegmentConstraints(vm, LIMITS, BOXES[:1], backend=backend)
    ev = sc.evaluate(path, T, s)
    b = BOXES[0]
    half = (b.hi - b.lo) / 2
    kin = kinematics(vm, jets_by_hand(path, s, T))
    v = min(np.hstack([(lo - b.lo) / half, (b.hi - hi) / half]).min()
            for lo, hi in (vehicle_bounds(vm, kin.R[n], kin.p[n], kin.eta[n], n=256)
                           for n in range(len(s))))
    assert ev.margins["corridor"].value == pytest.approx(v, abs=CORRIDOR_TOL)
    jets = np.hstack([path.eval(s, d) / T ** d for d in range(5)])
    assert sc.value_table(jets, s, path.breaks).shape[0] == len(s)
    ev0, ev_h, _ = sc.screen_split(path, T, s, 0)
    assert len(ev_h.t) == 0
    assert all(m == Margin(np.inf, 0, "") for m in ev_h.margins.values())
    _, none_h, _ = sc.screen_split(path, T, s, None)
    assert none_h is None
    kin_only = sc.evaluate(path, T, s, with_inputs=False)
    assert "joint_torque" not in kin_only.margins and "rotor_thrust" not in kin_only.margins
    one = model("quad_1dof")
    p1 = small_path(one, 2, pieces=1)
    ev1 = SegmentConstraints(one, LIMITS, None, backend=backend).evaluate(p1, T, np.array([0.4]))
    d = p1.eval(np.array([0.4]), 1)[0, 4] / T
    lim = one.eta_vel_hi[0] if d >= 0 else -one.eta_vel_lo[0]
    assert ev1.margins["joint_velocity"] == Margin(pytest.approx((lim - abs(d)) / lim), 0,
                                                   one.desc.joint_names[0])


@pytest.mark.parametrize("backend", ["numpy", "native"])
def test_singular_at_the_first_sample_and_non_finite_values(backend):
    """Free fall at t = 0 is named at sample 0; non-finite jets are a total-thrust violation
    whose detail says so, at the first bad sample; the Evaluation keeps T and the times."""
    vm = model("quad_boom")
    ctrl = np.zeros((1, 8, 4))
    ctrl[0, :, 2] = [1.5, 9.0, 1.5, 1.5, 1.5, 1.5, 1.5, 1.5]   # z̈(0) = 42·(1.5 − 18 + 1.5) < −g
    path = PiecewisePath(ctrl, np.array([0.0, 1.0]))
    s = control_samples(1.0, 20.0)
    assert path.eval(s[:1], 2)[0, 2] + G < 0
    sc = SegmentConstraints(vm, LIMITS, None, backend=backend)
    ev = sc.evaluate(path, 1.0, s)
    assert ev.margins == {"total_thrust": Margin(-np.inf, 0, "min")}
    assert ev.T == 1.0 and np.array_equal(ev.t, s)
    ev, ev_h, _ = sc.screen_split(path, 1.0, s, 5)
    assert ev_h.T == 1.0 and len(ev_h.t) == 5 and ev_h.margins == ev.margins
    # the second of two pieces has a NaN control point: its samples (from s = 0.5 on) are bad
    two = np.full((2, 8, 4), 1.5)
    two[1, 3, 0] = np.nan
    ev = sc.evaluate(PiecewisePath(two, np.array([0.0, 0.5, 1.0])), 2.0, s)
    first = int(np.argmax(s >= 0.5))
    assert ev.margins == {"total_thrust": Margin(-np.inf, first, "NaN or inf in σ-jets")}


def test_the_violation_boundary_is_minus_tol():
    ev = Evaluation(1.0, np.zeros(2), {"tilt": Margin(-TOL, 0, "roll")}, None)
    assert ev.feasible and ev.violations() == []


def test_a_duration_just_over_whole_periods_keeps_them_all():
    """T = 3 periods + 0.05 ns: the 4 period samples (the last 0.05 ns before the end) and the
    end itself."""
    s = control_samples(0.3 + 5e-11, 10.0)
    assert len(s) == 5 and s[-1] == 1.0 and s[-2] < 1.0


def test_native_backend_unavailable_is_said_and_the_default_falls_back(tmp_path):
    """Without a C compiler: backend="native" is an error naming why, the default is numpy."""
    code = ("import sys; sys.path.insert(0, 'tests')\n"
            "from conftest import model\n"
            "from amplan.plan.constraints import SegmentConstraints\n"
            "from test_constraints import LIMITS\n"
            "vm = model('quad_boom')\n"
            "print(SegmentConstraints(vm, LIMITS, None).backend)\n"
            "try:\n"
            "    SegmentConstraints(vm, LIMITS, None, backend='native')\n"
            "except RuntimeError as e:\n"
            "    print(e)\n")
    env = dict(os.environ, CC="no-such-compiler-amplan", AMPLAN_NATIVE_DIR=str(tmp_path))
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       cwd=ROOT)
    assert r.returncode == 0, r.stderr
    out = r.stdout.splitlines()
    assert out[0] == "numpy"
    assert out[1].startswith("the compiled flatness map is unavailable: ")
    assert "no-such-compiler-amplan" in out[1] or "compiler" in out[1]


def test_finish_defaults_and_what_each_backend_keeps(case):
    vm, path, s, (want, *_) = case
    for backend in ("numpy", "native"):
        sc = SegmentConstraints(vm, LIMITS, BOXES, backend=backend)
        ev, pk = sc.screen(path, T, s)
        full = sc.finish(ev, pk)                       # inputs by default
        assert full.margins["joint_torque"].value == pytest.approx(
            want["joint_torque"][0].min(), abs=1e-9)
        assert (full.kin is None) == (backend == "native")
        _, ev_h, _ = sc.screen_split(path, T, s, 9)
        assert ev_h.T == T and np.array_equal(ev_h.t, (s * T)[:9])


def test_path_jets_on_pieces_without_samples_and_low_degrees():
    """Pieces with no sample, or one, between others; a cubic's 3rd derivative (constant) and
    4th (zero) — every one against PiecewisePath.eval."""
    vm = model("quad_1dof")
    path = small_path(vm, 5, pieces=3)
    path = PiecewisePath(path.ctrl, np.array([0.0, 0.2, 0.7, 1.0]))
    s = np.array([0.05, 0.1, 0.15, 0.8])           # none in the middle piece, one in the last
    got = path_jets(path, s, 1.3)
    for d in range(5):
        np.testing.assert_allclose(got[d], path.eval(s, d) / 1.3 ** d, rtol=1e-10, atol=1e-10)
    cubic = PiecewisePath(path.ctrl[:, ::2], path.breaks)
    assert cubic.order == 3
    s = np.linspace(0, 1, 9)
    got = path_jets(cubic, s, 0.9)
    for d in range(5):
        np.testing.assert_allclose(got[d], cubic.eval(s, d) / 0.9 ** d, rtol=1e-10, atol=1e-10)
    assert np.abs(got[3]).min() > 0 and np.abs(got[4]).max() == 0
