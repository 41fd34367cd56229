"""Issue 16, items 3, 4 and 8: hover ends that are hover (σ⁽³⁾ = σ⁽⁴⁾ = 0, not only Lemma 1's
σ̇ = σ̈ = 0), Lemma 2's interval when it excludes hover, and the binding constraint of a descent
limited by free fall."""
from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from amplan.dynamics.flatness import FlatJets, flat_map, hover_inputs
from amplan.errors import MissionError
from amplan.mission import load_missions
from amplan.plan import spatial
from amplan.plan.constraints import SegmentConstraints, control_samples, path_jets
from amplan.plan.planner import plan_mission
from amplan.report.summary import summary_dict
from amplan.vehicle import VehicleModel

from conftest import G, ROOT

# A quadrotor without an arm whose body-torque budget is large for its rotors: Lemma 2's interval
# is [19.83, 28.17] N, its hover thrust 2.0 kg · g = 19.61 N (f_i = f_t/4 ± τ_x/(4·0.177)
# ± τ_y/(4·0.177) ± τ_z/(4·0.016): the box shifts a rotor by 4.96 N, so f_t ≥ 4 · 4.96 N).
PURE_QUAD = """\
name: pure_quad
base: {mass: 2.0, inertia: [0.02, 0.02, 0.035]}
rotors: {layout: x, count: 4, arm_length: 0.25, max_thrust: 12.0, moment_ratio: 0.016}
body_torque_max: [1.2, 1.2, 0.1]
tool: {name: camera, kind: camera, parent: base, origin: {xyz: [0.2, 0, 0]}}
"""
# Straight down 2 m (vertical speed limit out of the way), then 2 m east.
DROP = """\
name: drop
plant: quad.yaml
start: {base_position: [0, 0, 3.0]}
limits: {base_velocity: [1.0, 1.0, 20.0], body_rate: 5.0}
waypoints:
  - {name: down, position: [0.2, 0, 1.0], rpy: [0, 0, 0]}
  - {name: east, position: [2.2, 0, 1.0], rpy: [0, 0, 0]}
"""


@pytest.fixture(scope="module")
def drop(tmp_path_factory):
    d = tmp_path_factory.mktemp("drop")
    (d / "quad.yaml").write_text(PURE_QUAD)
    (d / "drop.yaml").write_text(DROP)
    return load_missions(d / "drop.yaml")[0]


# ------------------------------------------------------------------ item 4: Lemma 2
def test_lemma2_excluding_hover_is_said_and_not_used(drop, caplog):
    from amplan.plan import lemma2

    vm = VehicleModel(drop.vehicle)
    lo, hi = vm.thrust_bounds_tightened
    assert lo == pytest.approx(4 * (1.2 / (4 * 0.25 / math.sqrt(2)) * 2 + 0.1 / (4 * 0.016)))
    assert lo > vm.hover_thrust == pytest.approx(2.0 * G)
    lemma2._TOLD.clear()
    with caplog.at_level(logging.WARNING, logger="amplan.plan.lemma2"):
        res = plan_mission(drop, mode="presolve", toppra=False)
        plan_mission(drop, toppra=False)  # said once per vehicle
    assert res.status == "ok"
    (rec,) = [r for r in caplog.records if "Lemma 2" in r.getMessage()]
    assert "Lemma 2's interval [19.83, 28.17] N excludes the hover thrust 19.61 N" in rec.getMessage()
    s = summary_dict(res)["lemma2"]
    assert s["applies"] is False and s["interval_N"] == [pytest.approx(lo, abs=1e-4),
                                                        pytest.approx(hi, abs=1e-4)]
    assert s["presolve_interval_N"] == [0.0, 48.0] and "excludes the hover thrust" in s["note"]
    # the presolve duration is feasible, and not the one Lemma 2's upper side alone would give
    # (the smallest T with |σ̈_u/T² + g e3| ≤ 28.17 N / m_t on the presolve path: 2.09 s for
    # "down")
    seg = res.segments[0]
    assert seg.T == seg.T_presolve and seg.evaluation.feasible
    a = path_jets(seg.path, np.linspace(0, 1, 2001), 1.0, n=3)[2][:, :3]
    F = hi / vm.m_t
    Ts = np.linspace(0.5, 5.0, 4501)
    ok = [np.all(np.linalg.norm(a / T ** 2 + [0, 0, G], axis=1) <= F) for T in Ts]
    T_upper = Ts[np.argmax(ok)]
    assert seg.T_presolve < T_upper - 0.3, (seg.T_presolve, T_upper)


def test_lemma2_is_the_papers_where_it_holds_hover():
    res = plan_mission(load_missions(ROOT / "tasks" / "recon_4dof.yaml")[0], toppra=False)
    s = summary_dict(res)["lemma2"]
    assert s["applies"] is True and s["note"] == ""
    assert s["presolve_interval_N"] == s["interval_N"]


# ------------------------------------------------------------------ item 8: free fall
def test_a_descent_limited_by_free_fall_is_bound_by_the_minimum_total_thrust(drop):
    """Straight down as fast as possible: one millisecond faster the thrust would have to point
    down (p̈_z + g ≤ 0). The segment is named bound by the total thrust at its minimum, with the
    total-thrust margin (≈ 0), not by the tilt (a vertical descent stays level: tilt margin 1).
    That is the presolve's single piece, uniformly dilated; the optimal mode's time law falls
    faster and then brakes at full thrust: bound by the thrust's maximum (the rotors' and the
    total's coincide on a level quadrotor: four equal rotors), still level."""
    opt = plan_mission(drop, toppra=False)
    o = opt.segments[0]
    orow = summary_dict(opt)["segments"][0]
    assert o.T < o.T_presolve and o.binding in ("total_thrust", "rotor_thrust")
    assert orow["binding_detail"].endswith("max") and 0 <= orow["margins"][o.binding] < 1e-3
    assert orow["margins"]["tilt"] == pytest.approx(1.0, abs=1e-6)
    res = plan_mission(drop, mode="presolve", toppra=False)
    seg = res.segments[0]
    assert seg.binding == "total_thrust"
    row = summary_dict(res)["segments"][0]
    assert row["binding_constraint"] == "total_thrust" and row["binding_detail"] == "min"
    assert 0 <= row["margins"]["total_thrust"] < 1e-3
    assert row["margins"]["tilt"] == pytest.approx(1.0, abs=1e-6)
    vm = VehicleModel(drop.vehicle)
    sc = SegmentConstraints(vm, drop.limits, None)
    below = sc.evaluate(seg.path, seg.T - 1e-3, control_samples(seg.T - 1e-3, drop.rate_hz, 10))
    assert set(below.margins) == {"total_thrust"} and below.margins["total_thrust"].value == -np.inf
    assert below.binding == "total_thrust" and below.margins["total_thrust"].detail == "min"


# ------------------------------------------------------------------ item 3: hover ends
def test_fewer_than_four_hover_derivatives_are_bad_input(tmp_path):
    text = (ROOT / "tasks" / "recon_4dof.yaml").read_text().replace(
        "../plants/", str(ROOT / "plants") + "/")
    for h in (1, 2, 3):
        (tmp_path / "m.yaml").write_text(text.replace("hover_derivatives: 4",
                                                      f"hover_derivatives: {h}"))
        with pytest.raises(MissionError, match=r"planner\.hover_derivatives: expected an integer "
                                               r"≥ 4 \(a hover end needs σ̇ = σ̈ = σ⁽³⁾ = σ⁽⁴⁾ = 0"):
            load_missions(tmp_path / "m.yaml")


def _ends(vm, path, T):
    """The flatness map at the two ends and 10 ns inside them."""
    s = np.array([0.0, 1e-8 / T, 1.0 - 1e-8 / T, 1.0])
    return flat_map(vm, FlatJets(s * T, *path_jets(path, s, T)))


def _assert_hover_ends(vm, st, seg, path=None, T=None):
    """At the ends exactly: hover; 10 ns inside, ω grows as t² and α as t (σ⁽⁵⁾ ≠ 0): α and the
    torque it takes at most ~ |p⁽⁵⁾|/g · 10 ns (the tilt's second derivative: snap over g; 10×
    for the arm's share), 1e-5 at least. At the ends exactly 1e-9, or the rounding of the path's
    snap there if larger (1e3 ulps of its control points through the 4th differences over a
    piece of length h: 16·9·8·7·6/(hT)⁴, over g)."""
    inside, end = 1e-5, 1e-9
    if path is not None:
        p5 = np.abs(path.eval(np.array([0.0, 1.0]), 5)[:, :3]).max() / T ** 5
        inside = max(inside, 10.0 * p5 / G * 1e-8)
        h = min(np.diff(path.breaks)[[0, -1]]) * T
        snap_ulps = 1e3 * np.finfo(float).eps * np.abs(path.ctrl).max() * 16 * 3024 / h ** 4
        end = max(end, 10.0 * snap_ulps / G)
    for i, cfg, tol in ((0, seg.start, end), (1, seg.start, inside), (2, seg.end, inside),
                        (3, seg.end, end)):
        h = hover_inputs(vm, cfg.eta, cfg.psi)
        assert np.abs(st.kin.omega[i]).max() < 1e-9 and np.abs(st.kin.alpha[i]).max() < tol
        assert np.abs(st.kin.rpy[i, :2]).max() < 1e-9
        np.testing.assert_allclose(st.inp.tau_b[i], h.tau_b[0], atol=tol)


def test_the_ends_are_hover_and_lemma_1s_are_not():
    """With h = 4 (the planner's) body rate, angular acceleration, attitude and body torque are
    those of hover at both ends and a microsecond inside; with Lemma 1's h = 2 the same segment
    starts with a body-rate and torque step (the paper's ends are not hover). The flown path
    (the optimal mode's pieces) and the presolve path alike."""
    m = load_missions(ROOT / "tasks" / "recon_4dof.yaml")[0]
    res = plan_mission(m, toppra=False)
    vm = VehicleModel(m.vehicle)
    seg = res.segments[0]
    for mode_res in (res, plan_mission(m, mode="presolve", toppra=False)):
        s0 = mode_res.segments[0]
        st = _ends(vm, s0.path, s0.T)
        _assert_hover_ends(vm, st, seg, s0.path, s0.T)
    qp = spatial.SpatialProblem(seg.start.sigma, seg.end.sigma,
                                (spatial.Box(seg.start.sigma[:3] - 5, seg.start.sigma[:3] + 5),),
                                vm.eta_lower, vm.eta_upper, np.array([0.0, 1.0]))
    lemma1 = spatial.solve(qp, 9, 2, m.planner.weights).path
    st2 = _ends(vm, lemma1, seg.T)
    h0 = hover_inputs(vm, seg.start.eta, seg.start.psi)
    assert np.abs(st2.kin.omega[1]).max() > 0.05           # rad/s: a step at t = 0⁺
    assert np.abs(st2.inp.tau_b[1] - h0.tau_b[0]).max() > 0.05  # N·m


# ------------------------------------------------------------------ item 5: the PX4 jerk
def test_the_px4_jerk_is_not_controlled_because_the_base_jerk_steps(tmp_path):
    """At a hover end σ⁽⁵⁾ ≠ 0, so the base jerk d³/dt³(p_ec − R c) jumps from 0 (hover) to
    a finite value as a move starts (here its limit just inside the segment, from the flatness
    map's jets: 0.1–0.6 m/s³ on recon_4dof). A stepping feedforward is worse than none: the
    file sends NaN, "not controlled", on /fmu/in/trajectory_setpoint.jerk, lead-in and tail
    included, and `verify` flies such a file."""
    from amplan.export import read_mcap, write_mcap

    m = load_missions(ROOT / "tasks" / "recon_4dof.yaml")[0]
    res = plan_mission(m, toppra=False)
    vm = VehicleModel(m.vehicle)
    seg = res.segments[0]
    h = 1e-4
    s = np.array([h, 2 * h, 3 * h]) / seg.T     # the base acceleration just inside the move
    acc = [flat_map(vm, FlatJets(x * seg.T, *path_jets(seg.path, x, seg.T))).kin.a
           for x in (s,)][0]
    jerk0 = (acc[2] - acc[0]) / (2 * h)          # → the jerk at t = 0⁺ (the hover's is 0)
    assert np.linalg.norm(jerk0) > 0.05
    path = write_mcap(res.plan, vm, tmp_path / "plan.mcap", mission=m)
    rec = read_mcap(path)
    assert np.isnan(rec.px4_jerk).all() and np.isfinite(rec.px4_acceleration).all()
