"""The kinematic waypoint baseline (`--planner waypoint`): the paper's "wpt" comparison (Fig. 4).

Same segments and hover end configurations as the flatness planner (`planner.hover_steps`),
but each segment is planned by Ruckig in configuration space q = [p_eb (3), ψ, η (k)]:
jerk-limited, time-synchronized (all DoFs arrive together, `Synchronization.Time`), at rest
(zero velocity and acceleration) at both ends. Dynamic coupling is ignored: the base follows its
own trajectory as if the arm weighed nothing; attitude is that of a point-mass quadrotor
following the base, z_b ∝ p̈_eb + g e3 with the ZYX yaw ψ (the construction of flatness.py).

Limits (`KinematicLimits.for_mission`), per DoF, symmetric:

========== ================================ ==================================== ===============
DoF        velocity                         acceleration                         jerk
========== ================================ ==================================== ===============
base x, y  limits.base_velocity[0 | 1] m/s  g·tan(limits.tilt) m/s²                10 × accel /s
base z     limits.base_velocity[2] m/s      VERTICAL_ACCEL_G · g = 0.5 g m/s²      10 × accel /s
yaw ψ      limits.body_rate[2] rad/s        velocity / RAMP_S (0.2 s) rad/s²       10 × accel /s
joint i    joint velocity limit (URDF/YAML) velocity / RAMP_S (0.2 s)              10 × accel /s
========== ================================ ==================================== ===============

(10 × accel per second = accel / JERK_S with JERK_S = 0.1 s.) The vertical 0.5 g keeps at least
half the hover thrust when accelerating down and needs 1.5× hover thrust up (every shipped
vehicle has Σ f_max ≥ 2.2 m_t g); it is also fast enough for the baseline to be retimed to the
flatness plans' durations of the shipped missions (their vertical moves reach ≈ 6 m/s²). With
tilt = 0.35 rad: 3.58 m/s² and 35.8 m/s³ horizontally, 4.90 m/s² and 49.0 m/s³ vertically.
The per-axis horizontal bound
g·tan(tilt) is the point-mass tilt at level flight for a move along one axis; the baseline does
not couple axes, so a diagonal move at both bounds, or one while accelerating downwards, tilts
the point-mass attitude more than `tilt` (a kinematic planner does not know better).

Sampled output (`SampledPlan`, planner "waypoint", has_feedforward False, inp None: the baseline
knows no inputs and the exporter writes no feedforward for it):

- p, v, a (base) and the base jerk from the Ruckig profiles (exact: position is piecewise cubic
  in time, the jerk piecewise constant), ψ and η, η̇, η̈ likewise;
- R from z_b = (p̈_eb + g e3)/‖·‖ and ψ; ω_b and α_b analytically from the base jerk and snap
  (snap = 0 inside each Ruckig phase) by `flatness.kinematics` with a zero CoM offset, i.e.
  the exact derivatives of R between phase switches (checked against finite differences of R in
  tests/test_baseline.py). At a phase switch the jerk, hence ω_b, jumps: samples take the value
  of the phase that ends there (left-continuous), so the first sample of a move is at rest.
  Finite differences of R across a switch would give α_b spikes of Δω/h instead.
- p_ec, v_ec, a_ec = p_eb + R c(η) and its derivatives (vm.arm_jets): where the kinematic plan
  puts the CoM. It is not consistent with the attitude: m_t(p̈_ec + g e3) is not along z_b
  while the arm moves (the coupling the baseline ignores).
- kin.f_t = m_t‖p̈_eb + g e3‖ (point-mass thrust; diagnostic only, not exported as feedforward).
- tool pose from forward kinematics of the sampled base pose and η.

Corridors are not planned around (Ruckig moves between configurations); each segment reports
`corridor_excursion_m`, how far the vehicle (any of its solids) leaves the corridor boxes.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from ..errors import InfeasibleError
from ..dynamics.flatness import FlatJets, _cross, kinematics
from ..mission.types import Box, Mission
from .types import SampledPlan
from .planner import PlanResult, SegmentResult, Timeline, _segment_boxes, hover_steps, plan_fields
from ..vehicle.types import G
from ..vehicle.model import ArmJets, VehicleModel

log = logging.getLogger(__name__)

PLANNER = "waypoint"
RAMP_S = 0.2            # s: acceleration limit = velocity limit / RAMP_S (yaw and joints)
JERK_S = 0.1            # s: jerk limit = acceleration limit / JERK_S (10× per second, all DoFs)
VERTICAL_ACCEL_G = 0.5  # vertical base acceleration limit as a fraction of g (4.90 m/s²)
DURATION_TOL = 1e-6     # s: a requested duration this much below the minimum is the minimum
CORRIDOR_CHECK_HZ = 100.0  # samples per second of the corridor excursion check
_EPS_T = 1e-12


@dataclass(frozen=True, eq=False)
class KinematicLimits:
    """Symmetric Ruckig limits per configuration DoF q = [x, y, z, ψ, η (k)].

    names: (4 + k,) DoF names ('base_x', 'base_y', 'base_z', 'yaw', then the joint names);
    units: (4 + k,) 'm' or 'rad'. velocity, acceleration, jerk: shape (4 + k,), in units/s,
    units/s², units/s³.
    """

    names: tuple[str, ...]
    units: tuple[str, ...]
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    @classmethod
    def for_mission(cls, vm: VehicleModel, mission: Mission) -> "KinematicLimits":
        """The documented rules (module docstring) applied to the mission's limits."""
        lim = mission.limits
        a_h = G * math.tan(lim.tilt)
        vel = np.concatenate([np.asarray(lim.base_velocity, float), [float(lim.body_rate[2])],
                              np.asarray(vm.eta_vel, float)])
        acc = np.concatenate([[a_h, a_h, VERTICAL_ACCEL_G * G], vel[3:] / RAMP_S])
        names = ("base_x", "base_y", "base_z", "yaw") + tuple(vm.desc.joint_names)
        units = ("m", "m", "m", "rad") + tuple("m" if j.kind == "prismatic" else "rad"
                                               for j in vm.desc.joints)
        return cls(names, units, vel, acc, acc / JERK_S)

    def as_dict(self) -> dict:
        """{dof name: {unit, velocity, acceleration, jerk}} for summaries."""
        return {n: {"unit": u, "velocity": float(v), "acceleration": float(a), "jerk": float(j)}
                for n, u, v, a, j in zip(self.names, self.units, self.velocity,
                                         self.acceleration, self.jerk)}

    def describe(self, dof: int, which: str) -> str:
        """E.g. 'base_x velocity limit 1 m/s'."""
        value = {"velocity": self.velocity, "acceleration": self.acceleration,
                 "jerk": self.jerk}[which][dof]
        power = {"velocity": "/s", "acceleration": "/s²", "jerk": "/s³"}[which]
        return f"{self.names[dof]} {which} limit {value:.4g} {self.units[dof]}{power}"


@dataclass(frozen=True, eq=False)
class JerkProfile:
    """A synchronized Ruckig trajectory as arrays: per DoF 7 constant-jerk phases.

    edges: (n, 8) phase start times (edges[:, 0] = 0, edges[:, 7] = T) s; jerk: (n, 7);
    p, v, a: (n, 8) state at each phase start (index 7: the target). n = 4 + k DoFs.
    """

    T: float
    edges: np.ndarray
    jerk: np.ndarray
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray

    @classmethod
    def from_ruckig(cls, traj) -> "JerkProfile":
        profs = traj.profiles[0]
        for d, pr in enumerate(profs):
            if pr.brake.duration > 0 or pr.accel.duration > 0:
                raise RuntimeError(f"Ruckig profile of DoF {d} has a brake/accel pre-phase; "
                                   f"rest-to-rest segments should not")
        t = np.array([list(pr.t) for pr in profs])
        edges = np.concatenate([np.zeros((len(profs), 1)), np.cumsum(t, axis=1)], axis=1)
        return cls(float(traj.duration), edges, np.array([list(pr.j) for pr in profs]),
                   np.array([list(pr.p) for pr in profs]), np.array([list(pr.v) for pr in profs]),
                   np.array([list(pr.a) for pr in profs]))

    def eval(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """q, q̇, q̈, q⃛ at local times t (N,), each shape (N, n). Times are clipped to [0, T];
        the jerk is left-continuous (at a switch: the phase that ends there; 0 at t = 0)."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.T)
        N, n = t.shape[0], self.edges.shape[0]
        out = [np.empty((N, n)) for _ in range(4)]
        for d in range(n):
            e = self.edges[d]
            ph = np.clip(np.searchsorted(e, t, side="left") - 1, 0, 6)
            tau = t - e[ph]
            j = self.jerk[d, ph]
            a0, v0, p0 = self.a[d, ph], self.v[d, ph], self.p[d, ph]
            out[0][:, d] = p0 + tau * (v0 + tau * (a0 / 2 + tau * j / 6))
            out[1][:, d] = v0 + tau * (a0 + tau * j / 2)
            out[2][:, d] = a0 + tau * j
            out[3][:, d] = np.where(t > _EPS_T, j, 0.0)
        return out[0], out[1], out[2], out[3]


@dataclass(frozen=True, eq=False)
class WaypointSegmentResult(SegmentResult):
    """A baseline segment. SegmentResult fields: path None, evaluation None, T_toppra None,
    T_presolve = T_min (the time-optimal Ruckig duration), binding = the DoF whose limits set T
    ('base_x' … 'yaw', a joint name), 'duration' when retimed to a longer requested duration,
    'none' for a pure hold.

    profile: the Ruckig trajectory (None for a hold). T_min: time-optimal duration (s).
    T_requested: the requested duration (s) or None. dof_min_durations: (4 + k,) each DoF's own
    time-optimal duration (s). binding_limit: 'velocity' | 'acceleration' | 'jerk' of the
    limiting DoF in its time-optimal profile ('' for a hold). binding_detail: readable text.
    corridor_excursion_m: max distance of the vehicle (any solid) outside the corridor boxes.
    """

    profile: JerkProfile | None = None
    T_min: float = 0.0
    T_requested: float | None = None
    dof_min_durations: tuple[float, ...] = ()
    limiting_dof: str = ""
    binding_limit: str = ""
    binding_detail: str = ""
    corridor_excursion_m: float = 0.0


@dataclass(frozen=True, eq=False)
class WaypointPlanResult(PlanResult):
    """PlanResult of the baseline: mode and planner 'waypoint', the limits it used."""

    planner: str = PLANNER
    limits: KinematicLimits | None = None


# ------------------------------------------------------------------------------ planning

def _config(cfg) -> np.ndarray:
    return np.concatenate([cfg.p_eb, [cfg.psi], cfg.eta])


def _ruckig(q0: np.ndarray, q1: np.ndarray, lim: KinematicLimits, min_duration: float | None,
            name: str):
    import ruckig

    n = q0.shape[0]
    inp = ruckig.InputParameter(n)
    inp.current_position = q0.tolist()
    inp.current_velocity = [0.0] * n
    inp.current_acceleration = [0.0] * n
    inp.target_position = q1.tolist()
    inp.target_velocity = [0.0] * n
    inp.target_acceleration = [0.0] * n
    inp.max_velocity = lim.velocity.tolist()
    inp.max_acceleration = lim.acceleration.tolist()
    inp.max_jerk = lim.jerk.tolist()
    inp.synchronization = ruckig.Synchronization.Time
    if min_duration is not None:
        inp.minimum_duration = float(min_duration)
    traj = ruckig.Trajectory(n)
    res = ruckig.Ruckig(n).calculate(inp, traj)
    if res not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise InfeasibleError(name, "ruckig", f"Ruckig failed ({res.name}) between "
                              f"{np.round(q0, 4).tolist()} and {np.round(q1, 4).tolist()}")
    return traj


def _limit_kind(prof: JerkProfile, dof: int) -> str:
    """Which limit shapes a DoF's time-optimal profile: a cruise phase means it reached its
    velocity limit, a constant-acceleration phase its acceleration limit, else only jerk."""
    t = np.diff(prof.edges[dof])
    if t[3] > 1e-9:
        return "velocity"
    if t[1] > 1e-9 or t[5] > 1e-9:
        return "acceleration"
    return "jerk"


def _corridor_excursion(vm: VehicleModel, boxes: tuple[Box, ...] | None,
                        prof: JerkProfile) -> float:
    """How far the vehicle (every solid, vehicle.geometry, at the configuration's level
    attitude Rz(ψ)) leaves the union of the corridor boxes (m)."""
    if not boxes:
        return 0.0
    from ..vehicle.geometry import world_bounds

    n = max(2, int(math.ceil(prof.T * CORRIDOR_CHECK_HZ)) + 1)
    q = prof.eval(np.linspace(0.0, prof.T, n))[0]
    c, s_ = np.cos(q[:, 3]), np.sin(q[:, 3])
    R = np.zeros((3, 3, n))
    R[0, 0], R[0, 1], R[1, 0], R[1, 1], R[2, 2] = c, -s_, s_, c, 1.0
    st = vm.vdyn.chain(q[:, 4:4 + vm.k].T) if vm.k else None
    lo, hi = world_bounds(vm.geometry, R, q[:, :3].T, None if st is None else st.R,
                          None if st is None else st.p)                 # (3, G, n)
    outside = np.full(n, np.inf)
    for b in boxes:
        over = np.maximum(np.maximum(b.lo[:, None, None] - lo, hi - b.hi[:, None, None]), 0.0)
        outside = np.minimum(outside, over.max(axis=(0, 1)))
    return float(np.max(outside))


def plan_waypoint_segment(vm: VehicleModel, mission: Mission, lim: KinematicLimits, index: int,
                          step, requested: float | None = None,
                          scale: float = 1.0) -> WaypointSegmentResult:
    """One segment (a `planner.HoverStep`) by Ruckig, time-optimal or retimed.

    requested: duration to retime to (s); scale: factor on the requested (else time-optimal)
    duration. Raises InfeasibleError if the resulting duration is shorter than the time-optimal
    one, naming the limiting DoF.
    """
    t0 = time.perf_counter()
    q0, q1 = _config(step.start), _config(step.end)
    boxes = _segment_boxes(mission, step.corridor) or ()
    still = np.max(np.abs(q1 - q0)) < 1e-9
    if requested is not None and scale != 1.0:
        requested = requested * scale
    if still and not requested:
        ms = (time.perf_counter() - t0) * 1e3
        return WaypointSegmentResult(
            index, step.name, step.gripper, step.start, step.end, None, boxes, 0.0, 0.0, None,
            None, step.hold_s, {"ik": step.ik_ms, "ruckig": ms, "total": step.ik_ms + ms},
            binding="none", T_requested=requested,
            dof_min_durations=tuple(0.0 for _ in q0))
    fastest = _ruckig(q0, q1, lim, None, step.name)
    T_min = float(fastest.duration)
    dof_T = tuple(float(x) for x in fastest.independent_min_durations)
    prof = JerkProfile.from_ruckig(fastest)
    dof = int(np.argmax(dof_T))
    kind = _limit_kind(prof, dof) if not still else ""
    limiting = lim.names[dof] if not still else ""
    detail = lim.describe(dof, kind) if not still else ""
    binding = limiting if not still else "none"
    if requested is None and scale != 1.0:
        requested = T_min * scale
    if requested is not None:
        if requested < T_min - DURATION_TOL:
            raise InfeasibleError(step.name, limiting or "duration",
                                  f"requested duration {requested:.4f} s is shorter than the "
                                  f"kinematic minimum {T_min:.4f} s ({detail})")
        if requested > T_min + DURATION_TOL:
            prof = JerkProfile.from_ruckig(_ruckig(q0, q1, lim, requested, step.name))
            binding = "duration"
            detail = (f"retimed to {requested:.4f} s (kinematic minimum {T_min:.4f} s"
                      + (f", {detail})" if detail else ")"))
    exc = _corridor_excursion(vm, boxes, prof)
    if exc > 1e-6:
        log.warning("baseline segment %s: the base leaves the corridor by %.3f m (the kinematic "
                    "baseline does not plan around corridors)", step.name, exc)
    ms = (time.perf_counter() - t0) * 1e3
    return WaypointSegmentResult(
        index, step.name, step.gripper, step.start, step.end, None, boxes, prof.T, T_min, None,
        None, step.hold_s, {"ik": step.ik_ms, "ruckig": ms, "total": step.ik_ms + ms},
        binding=binding, profile=prof, T_min=T_min, T_requested=requested,
        dof_min_durations=dof_T, limiting_dof=limiting, binding_limit=kind,
        binding_detail=detail, corridor_excursion_m=exc)


def _check_options(duration_scale, durations) -> None:
    if duration_scale is not None:
        if not isinstance(duration_scale, dict):
            raise TypeError(f"duration_scale: expected a dict segment index → factor, found "
                            f"{type(duration_scale).__name__}")
        for i, f in duration_scale.items():
            if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
                raise TypeError(f"duration_scale: segment index {i!r} is not an integer")
            if not (isinstance(f, (int, float, np.number)) and math.isfinite(f) and f > 0):
                raise ValueError(f"duration_scale[{i}]: expected a finite factor > 0, found {f!r}")
    if durations is not None:
        for i, d in enumerate(durations):
            if not (isinstance(d, (int, float, np.number)) and math.isfinite(d) and d >= 0):
                raise ValueError(f"durations[{i}]: expected a finite duration ≥ 0 s, found {d!r}")


def plan_waypoint_mission(mission: Mission, duration_scale: dict[int, float] | None = None,
                          durations: list[float] | None = None) -> WaypointPlanResult:
    """Plan a mission with the kinematic waypoint baseline. Infeasibility is returned (status).

    durations: one duration per segment (s, the same segment list as `plan_mission`, e.g.
    `[s.T for s in flat.segments]`): each segment is retimed to it (Ruckig minimum_duration).
    duration_scale: segment index → factor multiplying that segment's duration (the requested
    one, else the time-optimal one). A resulting duration below the time-optimal one makes the
    mission infeasible (constraint: the limiting DoF). A segment that does not move keeps T = 0
    unless a duration > 0 is requested (it then holds still for that long).

    Raises TypeError/ValueError for malformed options (including a `durations` list whose length
    differs from the number of segments, or a `duration_scale` index that is not a segment).
    """
    _check_options(duration_scale, durations)
    scale = dict(duration_scale or {})
    vm = VehicleModel(mission.vehicle)
    lim = KinematicLimits.for_mission(vm, mission)
    t_all = time.perf_counter()
    segments: list[WaypointSegmentResult] = []

    def result(status, plan, error, timing):
        return WaypointPlanResult(mission, PLANNER, status, tuple(segments), plan, error, timing,
                                  limits=lim)

    # all hover configurations first (IK only), so that the options can be checked against the
    # segment count before anything is planned; an IK failure still reports the segments before it
    steps, ik_error = [], None
    try:
        for step in hover_steps(vm, mission):
            steps.append(step)
    except InfeasibleError as e:
        ik_error = e
    if ik_error is None:
        if durations is not None and len(durations) != len(steps):
            raise ValueError(f"durations: {len(durations)} given for {len(steps)} segments")
        unknown = sorted(i for i in scale if not 0 <= i < len(steps))
        if unknown:
            raise ValueError(f"duration_scale: segment indices {unknown} out of range "
                             f"0..{len(steps) - 1}")
    try:
        for i, step in enumerate(steps):
            req = float(durations[i]) if durations is not None and i < len(durations) else None
            segments.append(plan_waypoint_segment(vm, mission, lim, i, step, req,
                                                  float(scale.get(i, 1.0))))
        if ik_error is not None:
            raise ik_error
    except InfeasibleError as e:
        log.info("mission %s infeasible (waypoint baseline): %s", mission.name, e)
        return result("infeasible", None, e, {"total": (time.perf_counter() - t_all) * 1e3})
    t_plan = (time.perf_counter() - t_all) * 1e3
    ts = time.perf_counter()
    plan = sample_waypoint_plan(vm, mission, segments)
    return result("ok", plan, None, {"plan": t_plan, "sample": (time.perf_counter() - ts) * 1e3})


# ------------------------------------------------------------------------------ sampling

def config_jets(segments, t: np.ndarray, n: int):
    """q, q̇, q̈, q⃛ of the whole mission at times t (N,): Ruckig during moves, the end
    configuration at rest during holds. Each shape (N, n), n = 4 + k."""
    tl = Timeline(segments)
    t = np.clip(np.asarray(t, dtype=float), 0.0, tl.total)
    seg = tl.locate(t)
    out = [np.zeros((len(t), n)) for _ in range(4)]
    for j in np.unique(seg):
        s = segments[j]
        idx = np.flatnonzero(seg == j)
        local = t[idx] - tl.starts[j]
        moving = (local < s.T) if s.profile is not None else np.zeros(len(idx), bool)
        if np.any(moving):
            jets = s.profile.eval(local[moving])
            for d in range(4):
                out[d][idx[moving]] = jets[d]
        out[0][idx[~moving]] = _config(s.end)
    return out


def waypoint_kinematics(vm: VehicleModel, t: np.ndarray, q, dq, ddq, dddq):
    """FlatKinematics of the kinematic plan from configuration jets (N, 4 + k) at times t (N,).

    Attitude, ω_b, α_b of a point mass following the base (flatness.kinematics with a zero CoM
    offset and zero snap); then p_ec, v_ec, a_ec = p_eb + R c(η) and derivatives with the arm's
    real c(η), ċ, c̈; f_t = m_t‖p̈_eb + g e3‖.
    """
    N, k = len(t), vm.k
    zero3 = np.zeros((N, 3))
    s3 = dddq.copy()
    jets = FlatJets(np.asarray(t, float), q, dq, ddq, s3, np.zeros_like(q))
    kin = kinematics(vm, jets, ArmJets(zero3, zero3, zero3))
    arm = vm.arm_jets(q[:, 4:4 + k], dq[:, 4:4 + k], ddq[:, 4:4 + k])
    R, w, al = kin.R, kin.omega, kin.alpha
    c, dc, ddc = arm.c, arm.dc, arm.ddc

    def rot(x):
        return np.einsum("nij,nj->ni", R, x)

    p_ec = kin.p + rot(c)
    v_ec = kin.v + rot(_cross(w, c) + dc)
    a_ec = kin.a + rot(_cross(al, c) + _cross(w, _cross(w, c)) + 2 * _cross(w, dc) + ddc)
    return dataclasses.replace(kin, p_ec=p_ec, v_ec=v_ec, a_ec=a_ec, arm=arm)


def sample_waypoint_plan(vm: VehicleModel, mission: Mission, segments) -> SampledPlan:
    """Sample the whole baseline mission at rate_hz (holds included), as `planner.sample_plan`."""
    tl = Timeline(segments)
    n = int(np.floor(tl.total * mission.rate_hz + 1e-9))
    t = np.arange(n + 1) / mission.rate_hz
    q, dq, ddq, dddq = config_jets(segments, t, 4 + vm.k)
    kin = waypoint_kinematics(vm, t, q, dq, ddq, dddq)
    return SampledPlan(kin=kin, inp=None, base_jerk=dddq[:, :3].copy(), planner=PLANNER,
                       has_feedforward=False, **plan_fields(vm, mission, segments, tl, t, kin))
