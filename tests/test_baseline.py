"""The Ruckig kinematic waypoint baseline (amplan.plan.waypoint_baseline, `--planner waypoint`).

Oracles: Ruckig itself (a second, independent calculation with the documented limits, evaluated
with Ruckig's own `at_time`), finite differences of the sampled attitude and CoM, the hover IK
configurations of the flatness planner, the MCAP reader, and Newton's law for the CoM (the
flatness plan satisfies it, the kinematic baseline does not).
"""
from __future__ import annotations

import dataclasses
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
import ruckig

from amplan.plan.waypoint_baseline import (JERK_S, RAMP_S, VERTICAL_ACCEL_G, KinematicLimits,
                                           config_jets, plan_waypoint_mission, waypoint_kinematics)
from amplan.export import mcap_info, read_mcap, write_mcap
from amplan.mission import load_missions
from amplan.plan.planner import plan_mission
from amplan.vehicle import VehicleModel

ROOT = Path(__file__).resolve().parents[1]
G = 9.80665  # ARCHITECTURE.md, written here on purpose rather than imported
E3 = np.array([0.0, 0.0, 1.0])
FINE = 10  # × the mission rate for limit checks
REL = 1e-9  # relative slack on the limits (floating point)
MISSIONS = ["pick_place_3dof", "recon_4dof", "case1_boom", "case2_tilt"]


@lru_cache(maxsize=None)
def mission(name: str):
    return load_missions(ROOT / "tasks" / f"{name}.yaml")[0]


@lru_cache(maxsize=None)
def vehicle(name: str) -> VehicleModel:
    return VehicleModel(mission(name).vehicle)


@lru_cache(maxsize=None)
def baseline(name: str):
    res = plan_waypoint_mission(mission(name))
    assert res.status == "ok", res.error
    return res


@lru_cache(maxsize=None)
def flatness(name: str):
    """The flatness plan in presolve mode: every move is slower than the baseline's own minimum,
    so the baseline can be retimed to it (the optimal mode flies faster than the baseline's
    kinematic limits allow on some segments: test_optimal_plan_is_faster_than_the_baseline_can)."""
    res = plan_mission(mission(name), mode="presolve", toppra=False)
    assert res.status == "ok", res.error
    return res


@lru_cache(maxsize=None)
def retimed(name: str):
    """The baseline retimed to the flatness plan's durations (the fair comparison)."""
    res = plan_waypoint_mission(mission(name), durations=[s.T for s in flatness(name).segments])
    assert res.status == "ok", res.error
    return res


def config(cfg) -> np.ndarray:
    return np.concatenate([cfg.p_eb, [cfg.psi], cfg.eta])


def ruckig_oracle(seg, lim: KinematicLimits, duration: float | None = None):
    """Ruckig's own trajectory between the segment's hover configurations."""
    n = len(lim.names)
    inp = ruckig.InputParameter(n)
    inp.current_position = config(seg.start).tolist()
    inp.target_position = config(seg.end).tolist()
    inp.current_velocity = inp.current_acceleration = [0.0] * n
    inp.target_velocity = inp.target_acceleration = [0.0] * n
    inp.max_velocity, inp.max_acceleration = lim.velocity.tolist(), lim.acceleration.tolist()
    inp.max_jerk = lim.jerk.tolist()
    inp.synchronization = ruckig.Synchronization.Time
    if duration is not None:
        inp.minimum_duration = duration
    traj = ruckig.Trajectory(n)
    assert ruckig.Ruckig(n).calculate(inp, traj) == ruckig.Result.Working
    return traj


def moving_segments(res):
    return [s for s in res.segments if s.profile is not None and s.T > 0]


def fine_times(T: float, rate_hz: float) -> np.ndarray:
    return np.linspace(0.0, T, max(3, int(np.ceil(T * rate_hz * FINE)) + 1))


def check_limits(res, lim: KinematicLimits) -> None:
    """|q̇|, |q̈|, |q⃛| ≤ limits at 10× the mission rate, both on amplan's evaluation of each
    segment and on Ruckig's own (at_time; the jerk from finite differences of its acceleration)."""
    rate = res.mission.rate_hz
    for s in moving_segments(res):
        t = fine_times(s.T, rate)
        _, v, a, j = s.profile.eval(t)
        for name, x, bound in (("velocity", v, lim.velocity), ("acceleration", a, lim.acceleration),
                               ("jerk", j, lim.jerk)):
            worst = np.max(np.abs(x) / bound, axis=0)
            assert np.all(worst <= 1 + REL), (s.name, name, dict(zip(lim.names, worst)))
        traj = ruckig_oracle(s, lim, s.T if s.T_requested is not None else None)
        assert traj.duration == pytest.approx(s.T, abs=1e-9)
        pva = np.array([np.concatenate(traj.at_time(float(x))[:3]) for x in t])
        n = len(lim.names)
        rv, ra = pva[:, n:2 * n], pva[:, 2 * n:]
        assert np.all(np.abs(rv) <= lim.velocity * (1 + REL)), s.name
        assert np.all(np.abs(ra) <= lim.acceleration * (1 + REL)), s.name
        rj = np.diff(ra, axis=0) / np.diff(t)[:, None]
        assert np.all(np.abs(rj) <= lim.jerk * (1 + 1e-6)), s.name


# ---------------------------------------------------------------------------------- limits

def test_limit_rules_documented_numbers():
    m, vm = mission("pick_place_3dof"), vehicle("pick_place_3dof")
    lim = KinematicLimits.for_mission(vm, m)
    assert lim.names == ("base_x", "base_y", "base_z", "yaw", "shoulder_pitch", "elbow_pitch",
                         "wrist_roll", "gripper_finger")
    assert lim.units == ("m", "m", "m", "rad", "rad", "rad", "rad", "m")
    vel = [1.0, 1.0, 1.0, 1.0, 5.5, 5.5, 5.5, 0.1]  # base_velocity, body_rate z, URDF joints
    a_h = G * np.tan(0.35)                             # 3.58 m/s²
    acc = [a_h, a_h, 0.5 * G] + [v / 0.2 for v in vel[3:]]
    np.testing.assert_allclose(lim.velocity, vel, rtol=1e-12)
    np.testing.assert_allclose(lim.acceleration, acc, rtol=1e-12)
    np.testing.assert_allclose(lim.jerk, 10 * np.array(acc), rtol=1e-12)
    assert (RAMP_S, JERK_S, VERTICAL_ACCEL_G) == (0.2, 0.1, 0.5)
    assert lim.as_dict()["gripper_finger"] == {"unit": "m", "velocity": 0.1,
                                               "acceleration": pytest.approx(0.5),
                                               "jerk": pytest.approx(5.0)}


@pytest.mark.parametrize("name", MISSIONS)
def test_respects_limits_at_fine_samples(name):
    res = baseline(name)
    check_limits(res, res.limits)


@pytest.mark.parametrize("name", MISSIONS)
def test_profile_matches_ruckig_at_time(name):
    """amplan's closed-form evaluation of the Ruckig phases = Ruckig's own at_time."""
    res = baseline(name)
    for s in moving_segments(res):
        traj = ruckig_oracle(s, res.limits)
        t = fine_times(s.T, res.mission.rate_hz)
        q, v, a, _ = s.profile.eval(t)
        ref = [np.array([traj.at_time(float(x))[i] for x in t]) for i in range(3)]
        for mine, theirs in zip((q, v, a), ref):
            np.testing.assert_allclose(mine, theirs, atol=1e-9, rtol=0)


def test_binding_names_the_limiting_dof():
    res = baseline("pick_place_3dof")
    by = {s.name: s for s in res.segments}
    # 1.95 m along x at ≤ 1 m/s: cruises at the velocity limit
    assert (by["approach"].binding, by["approach"].binding_limit) == ("base_x", "velocity")
    assert by["approach"].binding_detail == "base_x velocity limit 1 m/s"
    # the finger moves 0.035 m at ≤ 0.1 m/s while nothing else moves
    g = by["pick/gripper_closed"]
    assert g.binding == "gripper_finger" and g.limiting_dof == "gripper_finger"
    for s in res.segments:
        assert s.T == pytest.approx(max(s.dof_min_durations), abs=1e-12)
        assert s.T_presolve == s.T_min == s.T and s.evaluation is None and s.path is None
    assert baseline("case1_boom").segments[-1].binding == "yaw"  # π rad at ≤ 1 rad/s


# ---------------------------------------------------------------------------------- segments

@pytest.mark.parametrize("name", ["pick_place_3dof", "recon_4dof"])
def test_same_segments_and_hover_configurations_as_flatness(name):
    wp, fl = baseline(name), flatness(name)
    assert [s.name for s in wp.segments] == [s.name for s in fl.segments]
    assert [(s.gripper, s.hold_s) for s in wp.segments] == [(s.gripper, s.hold_s)
                                                            for s in fl.segments]
    for a, b in zip(wp.segments, fl.segments):
        for cfg_a, cfg_b in ((a.start, b.start), (a.end, b.end)):
            np.testing.assert_allclose(config(cfg_a), config(cfg_b), atol=1e-12)
    if name == "pick_place_3dof":
        assert "pick/gripper_closed" in [s.name for s in wp.segments]


@pytest.mark.parametrize("name", MISSIONS)
def test_segments_start_and_end_at_rest_at_the_ik_configurations(name):
    res = baseline(name)
    for s in moving_segments(res):
        q, v, a, j = s.profile.eval(np.array([0.0, s.T]))
        np.testing.assert_allclose(q[0], config(s.start), atol=1e-12)
        np.testing.assert_allclose(q[1], config(s.end), atol=1e-9)
        np.testing.assert_allclose(v, 0.0, atol=1e-9)
        np.testing.assert_allclose(a, 0.0, atol=1e-9)
        assert np.all(j[0] == 0.0)  # left-continuous: at rest up to the first instant
    # the sampled plan: every hold sample is at rest at the segment's end configuration
    plan = res.plan
    kin = plan.kin
    hold = ~plan.moving
    for i in np.flatnonzero(hold):
        s = res.segments[plan.segment[i]]
        np.testing.assert_allclose(kin.p[i], s.end.p_eb, atol=1e-9)
        np.testing.assert_allclose(kin.eta[i], s.end.eta, atol=1e-9)
        np.testing.assert_allclose(kin.p_ec[i], s.end.p_ec, atol=1e-9)
        np.testing.assert_allclose(plan.tool_position[i], s.end.tool_position, atol=1e-9)
    for x in (kin.v, kin.a, kin.omega, kin.alpha, kin.deta, kin.ddeta, plan.base_jerk, kin.v_ec,
              kin.a_ec):
        np.testing.assert_allclose(x[hold], 0.0, atol=1e-9)
    np.testing.assert_allclose(kin.rpy[hold, :2], 0.0, atol=1e-9)  # level at hover


@pytest.mark.parametrize("name", MISSIONS)
def test_time_synchronized_all_dofs_arrive_at_T(name):
    res = baseline(name)
    for s in moving_segments(res):
        np.testing.assert_allclose(s.profile.edges[:, -1], s.T, atol=1e-9)
        traj = ruckig_oracle(s, res.limits)
        moved = np.abs(config(s.end) - config(s.start)) > 1e-6
        before = np.array(traj.at_time(0.98 * s.T)[0])
        # a DoF that moves is still on its way shortly before T (Time synchronization)
        assert np.all(np.abs(before - config(s.end))[moved] > 0), s.name
        q, v, _, _ = s.profile.eval(np.array([0.98 * s.T]))
        assert np.all(np.abs(v[0][moved]) > 0), s.name
        # …and the slowest DoF alone takes T; the others could have been faster on their own
        assert max(s.dof_min_durations) == pytest.approx(s.T, abs=1e-12)


# ---------------------------------------------------------------------------------- retiming

def test_durations_retime_exactly_and_respect_limits():
    fl = flatness("pick_place_3dof")
    res = retimed("pick_place_3dof")
    for a, b in zip(res.segments, fl.segments):
        assert a.T == pytest.approx(b.T, abs=1e-3), a.name
        assert a.T_requested == b.T
        if b.T > a.T_min + 1e-6:
            assert a.binding == "duration" and "retimed to" in a.binding_detail
    # every move of this mission is slower in the flatness plan than the baseline's minimum
    assert [s.binding for s in res.segments].count("duration") == len(res.segments)
    check_limits(res, res.limits)
    # the sampled timeline is the flatness plan's
    np.testing.assert_allclose(res.plan.t, fl.plan.t, atol=0)
    for sa, sb in zip(res.plan.segments, fl.plan.segments):
        assert sa.t_move_end == pytest.approx(sb.t_move_end, abs=1e-3)
        assert sa.t_end == pytest.approx(sb.t_end, abs=1e-3)


def test_optimal_plan_is_faster_than_the_baseline_can():
    """The optimal mode uses the vehicle (Table I); the baseline's kinematic limits are more
    conservative (e.g. |p̈_z| ≤ g/2): retimed to the optimal durations it is infeasible, naming
    the segment and its limit, and the study retimes it to its own minimum there."""
    fast = plan_mission(mission("pick_place_3dof"), toppra=False)
    own = baseline("pick_place_3dof")
    slower = [s.name for s, w in zip(fast.segments, own.segments) if s.T < w.T - 1e-9]
    assert slower
    res = plan_waypoint_mission(mission("pick_place_3dof"), durations=[s.T for s in fast.segments])
    assert res.status == "infeasible" and res.error.waypoint == slower[0]
    assert "shorter than the kinematic minimum" in str(res.error)
    ok = plan_waypoint_mission(mission("pick_place_3dof"),
                               durations=[max(s.T, w.T) for s, w in zip(fast.segments, own.segments)])
    assert ok.status == "ok"


def test_duration_scale_stretches_the_time_optimal_duration():
    fast = baseline("case2_tilt")
    res = plan_waypoint_mission(mission("case2_tilt"), duration_scale={0: 2.0, 3: 1.5})
    assert res.status == "ok"
    T = [s.T for s in res.segments]
    assert T[0] == pytest.approx(2 * fast.segments[0].T, abs=1e-6)
    assert T[3] == pytest.approx(1.5 * fast.segments[3].T, abs=1e-6)
    assert T[1:3] == pytest.approx([s.T for s in fast.segments[1:3]], abs=1e-12)
    check_limits(res, res.limits)
    both = plan_waypoint_mission(mission("case2_tilt"), duration_scale={1: 2.0},
                                 durations=[5.0, 4.0, 6.0, 7.0])
    assert [s.T for s in both.segments] == pytest.approx([5.0, 8.0, 6.0, 7.0], abs=1e-6)


def test_requested_duration_below_the_kinematic_minimum_is_infeasible():
    fast = baseline("case2_tilt")
    short = [s.T for s in fast.segments]
    short[1] *= 0.9
    res = plan_waypoint_mission(mission("case2_tilt"), durations=short)
    assert res.status == "infeasible" and res.plan is None
    assert res.error.waypoint == "look_up" and res.error.constraint == fast.segments[1].binding
    assert "shorter than the kinematic minimum" in str(res.error)
    assert len(res.segments) == 1  # the segments planned before the failure
    res = plan_waypoint_mission(mission("case2_tilt"), duration_scale={2: 0.5})
    assert res.status == "infeasible" and res.error.waypoint == "look_level"


@pytest.mark.parametrize("kwargs, error, match", [
    ({"durations": [1.0, 2.0]}, ValueError, "durations: 2 given for 4 segments"),
    ({"durations": [5.0] * 5}, ValueError, "durations: 5 given for 4 segments"),
    ({"durations": [5.0, float("nan"), 5.0, 5.0]}, ValueError, r"durations\[1\]"),
    ({"durations": [5.0, -1.0, 5.0, 5.0]}, ValueError, r"durations\[1\]: expected"),
    ({"duration_scale": {7: 2.0}}, ValueError, r"indices \[7\] out of range 0..3"),
    ({"duration_scale": {0: 0.0}}, ValueError, r"duration_scale\[0\]: expected a finite factor"),
    ({"duration_scale": {"a": 2.0}}, TypeError, "segment index 'a' is not an integer"),
    ({"duration_scale": [2.0]}, TypeError, "expected a dict"),
])
def test_malformed_options_are_rejected(kwargs, error, match):
    with pytest.raises(error, match=match):
        plan_waypoint_mission(mission("case2_tilt"), **kwargs)


# ---------------------------------------------------------------------------------- sampled plan

def test_sampled_plan_fields():
    res = baseline("pick_place_3dof")
    plan, kin, vm = res.plan, res.plan.kin, vehicle("pick_place_3dof")
    assert (res.mode, res.planner, plan.planner, plan.has_feedforward) == \
        ("waypoint", "waypoint", "waypoint", False)
    assert plan.inp is None  # the kinematic baseline knows no inputs
    N = len(plan.t)
    total = sum(s.T + s.hold_s for s in res.segments)
    assert plan.t[-1] <= total + 1e-9 and total - plan.t[-1] < 1 / plan.rate_hz
    np.testing.assert_allclose(np.diff(plan.t), 1 / plan.rate_hz, atol=1e-12)
    # point-mass attitude: z_b ∥ p̈_eb + g e3, ZYX yaw = ψ
    f = kin.a + G * E3
    np.testing.assert_allclose(kin.R[:, :, 2], f / np.linalg.norm(f, axis=1)[:, None], atol=1e-12)
    q, _, _, _ = config_jets(res.segments, plan.t, 4 + vm.k)
    np.testing.assert_allclose(np.unwrap(kin.rpy[:, 2]), np.unwrap(q[:, 3]), atol=1e-9)
    np.testing.assert_allclose(kin.p, q[:, :3], atol=0)
    np.testing.assert_allclose(kin.f_t, vm.m_t * np.linalg.norm(f, axis=1), rtol=1e-12)
    # the recorded CoM is where the kinematic plan puts it: p_eb + R c(η)
    for i in range(0, N, 7):
        np.testing.assert_allclose(kin.p_ec[i], kin.p[i] + kin.R[i] @ vm.com_offset(kin.eta[i]),
                                   atol=1e-12)
        R_bt, p_bt = vm.tool_in_body(kin.eta[i])
        np.testing.assert_allclose(plan.tool_position[i], kin.p[i] + kin.R[i] @ p_bt, atol=1e-12)
    # each move ends on its waypoint's tool pose
    for s, info in zip(res.segments, plan.segments):
        assert (info.t_move_end - info.t_start) == pytest.approx(s.T, abs=1e-12)
        np.testing.assert_allclose(info.target_position, s.end.tool_position)
    assert set(plan.gripper) == {"open", "closed"}
    np.testing.assert_allclose(plan.base_jerk[~plan.moving], 0.0, atol=0)


def _times_away_from_switches(res, h: float, rng) -> np.ndarray:
    """Random mission times inside moves, ≥ 5h from any Ruckig phase switch."""
    starts = np.cumsum([0.0] + [s.T + s.hold_s for s in res.segments])[:-1]
    out = []
    for s, t0 in zip(res.segments, starts):
        if s.profile is None or s.T == 0:
            continue
        edges = np.unique(s.profile.edges)
        for x in rng.uniform(0, s.T, 40):
            if np.min(np.abs(edges - x)) > 5 * h:
                out.append(t0 + x)
    return np.array(sorted(out))


@pytest.mark.parametrize("name", ["recon_4dof", "pick_place_3dof"])
def test_body_rates_and_com_derivatives_against_finite_differences(name):
    """ω_b, α_b (analytic, from the Ruckig jerk) = finite differences of the sampled R; v_ec,
    a_ec = finite differences of p_ec; base jerk = finite differences of p̈_eb."""
    res, vm = baseline(name), vehicle(name)
    h = 1e-5
    t = _times_away_from_switches(res, h, np.random.default_rng(0))
    assert len(t) > 50

    def kin_at(x):
        return waypoint_kinematics(vm, x, *config_jets(res.segments, x, 4 + vm.k))

    k0, kp, km = kin_at(t), kin_at(t + h), kin_at(t - h)
    kpp, kmm = kin_at(t + 2 * h), kin_at(t - 2 * h)

    def vee_rate(Rc, Rp, Rm):  # ω from Rᵀ Ṙ with the central difference of R
        W = np.einsum("nji,njk->nik", Rc, (Rp - Rm) / (2 * h))
        return np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=1)

    np.testing.assert_allclose(k0.omega, vee_rate(k0.R, kp.R, km.R), atol=1e-6)
    alpha_fd = (vee_rate(kp.R, kpp.R, k0.R) - vee_rate(km.R, k0.R, kmm.R)) / (2 * h)
    np.testing.assert_allclose(k0.alpha, alpha_fd, atol=1e-4)
    assert np.max(np.abs(k0.omega)) > 0.05  # the check is not vacuous
    np.testing.assert_allclose(k0.v_ec, (kp.p_ec - km.p_ec) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(k0.a_ec, (kp.p_ec - 2 * k0.p_ec + km.p_ec) / h ** 2, atol=2e-3)
    _, _, a_p, _ = config_jets(res.segments, t + h, 4 + vm.k)
    _, _, a_m, _ = config_jets(res.segments, t - h, 4 + vm.k)
    _, _, _, j0 = config_jets(res.segments, t, 4 + vm.k)
    np.testing.assert_allclose(j0, (a_p - a_m) / (2 * h), atol=1e-6)


# ---------------------------------------------------------------------------------- export

def test_mcap_export_has_no_feedforward_and_reads_back(tmp_path):
    res = baseline("pick_place_3dof")
    vm = vehicle("pick_place_3dof")
    path = write_mcap(res.plan, vm, tmp_path / "plan.mcap", start_time_ns=1_700_000_000_000_000_000,
                      mission=res.mission)
    info = mcap_info(path)
    topics = {t.name for t in info.topics}
    assert "/amplan/feedforward" not in topics and "/amplan/rotor_thrust" not in topics
    assert {"/fmu/in/trajectory_setpoint", "/amplan/base_pose", "/amplan/joint_setpoint",
            "/amplan/tool_pose", "/tf"} <= topics
    rec = read_mcap(path)
    assert (rec.planner, rec.has_feedforward) == ("waypoint", False)
    assert rec.thrust is None and rec.torque is None and rec.rotor_thrust is None
    assert rec.joint_effort is None
    plan = res.plan
    m = rec.in_mission   # the plan's own samples, between the lead-in and the tail
    assert m.sum() == len(plan.t) and rec.n_samples > len(plan.t)
    np.testing.assert_allclose(rec.t[m], plan.t, atol=1e-9)
    np.testing.assert_allclose(rec.base_position[m], plan.kin.p, atol=1e-12)
    np.testing.assert_allclose(rec.base_velocity[m], plan.kin.v, atol=1e-12)
    np.testing.assert_allclose(rec.joint_position[m], plan.kin.eta, atol=1e-12)
    np.testing.assert_allclose(rec.tool_position[m], plan.tool_position, atol=1e-12)
    np.testing.assert_allclose(rec.body_rates[m], plan.kin.omega, atol=1e-9)
    assert [r.name for r in rec.segments] == [s.name for s in res.segments]


# ---------------------------------------------------------------------------------- no dynamics

def _com_force_misalignment(kin) -> np.ndarray:
    """|sin| of the angle between m_t(p̈_ec + g e3), the force the CoM motion needs, and z_b,
    the only direction the rotors can push (N,)."""
    f = kin.a_ec + G * E3
    return np.linalg.norm(np.cross(f, kin.R[:, :, 2]), axis=1) / np.linalg.norm(f, axis=1)


@pytest.mark.parametrize("name", ["pick_place_3dof", "recon_4dof"])
def test_baseline_ignores_dynamics(name):
    """Retimed to the flatness plan's durations (same timeline, same hover end points), the two
    plans differ in between. The flatness plan is dynamically consistent: its CoM accelerates
    exactly along the thrust axis (Newton for the whole vehicle). The baseline moves the base as
    if the arm weighed nothing and tilts like a point mass at the base, so the CoM it implies
    (p_eb + R c(η), with the arm's CoM offset swinging with attitude and joints) would need a
    force off the thrust axis: the coupling it ignores. Its base path also differs."""
    fl, wp = flatness(name), retimed(name)
    P, Q = fl.plan, wp.plan
    np.testing.assert_allclose(P.t, Q.t, atol=0)
    mis_fl, mis_wp = _com_force_misalignment(P.kin), _com_force_misalignment(Q.kin)
    assert np.max(mis_fl) < 1e-6
    moving = Q.moving & P.moving
    assert np.max(mis_wp[moving]) > 0.05  # > 2.9° off the thrust axis somewhere
    # at hover both agree (same IK configurations, both at rest)
    rest = ~(Q.moving | P.moving)
    np.testing.assert_allclose(Q.kin.p[rest], P.kin.p[rest], atol=1e-9)
    np.testing.assert_allclose(Q.kin.p_ec[rest], P.kin.p_ec[rest], atol=1e-9)
    # in between, the base and the CoM follow different paths
    assert np.max(np.linalg.norm(Q.kin.p - P.kin.p, axis=1)) > 0.05
    assert np.max(np.linalg.norm(Q.kin.p_ec - P.kin.p_ec, axis=1)) > 0.05


def test_baseline_base_path_does_not_depend_on_the_arm_masses():
    """Tripling every link mass moves the CoM the baseline records but not its base trajectory:
    the kinematic plan has no dynamics in it (the hover IK and Ruckig see only geometry)."""
    m = mission("recon_4dof")
    d = m.vehicle
    heavy = dataclasses.replace(d, joints=tuple(
        dataclasses.replace(j, link=dataclasses.replace(j.link, mass=3 * j.link.mass))
        for j in d.joints))
    res_h = plan_waypoint_mission(dataclasses.replace(m, vehicle=heavy))
    res = baseline("recon_4dof")
    assert res_h.status == "ok"
    a, b = res.plan.kin, res_h.plan.kin
    np.testing.assert_allclose(b.p, a.p, atol=1e-12)
    np.testing.assert_allclose(b.R, a.R, atol=1e-12)
    np.testing.assert_allclose(b.eta, a.eta, atol=1e-12)
    assert np.max(np.linalg.norm(b.p_ec - a.p_ec, axis=1)) > 0.01


def test_cli_planner_waypoint_writes_a_kinematic_plan(tmp_path):
    """`amplan plan --planner waypoint`: summary says so, the MCAP carries no feedforward."""
    import json
    import subprocess
    import sys

    from amplan.export import read_mcap

    root = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, "-m", "amplan.cli", "plan", str(root / "tasks/case2_tilt.yaml"),
                        "--planner", "waypoint", "--no-verify", "--no-plots", "-o", str(tmp_path)],
                       capture_output=True, text=True, cwd=root)
    assert r.returncode == 0, r.stderr
    d = json.loads((tmp_path / "case2_tilt" / "summary.json").read_text())
    assert d["planner"] == "waypoint" and d["status"] == "ok"
    rec = read_mcap(tmp_path / "case2_tilt" / "plan.mcap")
    assert rec.metadata["planner"] == "waypoint" and not rec.has_feedforward
    assert rec.rotor_thrust is None and rec.joint_effort is None
