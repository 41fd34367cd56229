"""amplan plan: mission → IK → spatial QP → time dilation → flatness map → sampled plan."""
from __future__ import annotations

import logging
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from . import ik, spatial, temporal, trajopt
from . import corridor as whole_vehicle  # (plan_segment has a parameter named corridor)
from .rotor_text import hover_rotor_problem
from .constraints import Evaluation, SegmentConstraints
from ..errors import InfeasibleError
from ..dynamics.flatness import FlatJets, flat_map, kinematics
from ..mission.types import Box, Mission
from .types import SampledPlan, SegmentInfo
from .poly import PiecewisePath, speed_energy
from .toppra_bound import toppra_duration
from ..vehicle.model import VehicleModel

log = logging.getLogger(__name__)
JERK_H = 1e-4  # s, central-difference step for the base jerk


@dataclass(frozen=True)
class OptimizerInfo:
    """What the optimal mode's optimizer did for one segment (summary.json `optimizer`).

    status: "improved" (its path is flown), "fallback: …" (its start, the presolve path or on
    several boxes the kinetic-energy path, is flown at its exact dilation; and why), or
    "presolve mode". proposed_T: its duration before the
    certificate (s). improvement: 1 − T/T_presolve of the flown segment."""

    name: str
    status: str
    iterations: int = 0
    evaluations: int = 0
    proposed_T: float | None = None
    improvement: float = 0.0
    ms: float = 0.0


@dataclass(frozen=True, eq=False)
class SegmentResult:
    index: int
    name: str
    gripper: str | None
    start: ik.HoverConfig
    end: ik.HoverConfig
    path: PiecewisePath | None
    boxes: tuple[Box, ...]        # corridor boxes (untightened) for this segment
    T: float
    T_presolve: float
    T_toppra: float | None
    evaluation: Evaluation | None
    hold_s: float
    timing_ms: dict
    qp_iterations: int = 0
    binding: str = "none"          # what limits T (violated at T − 1 ms); "none" for a hold
    optimizer: OptimizerInfo | None = None
    energy: float = 0.0            # E = ∫σ̇ᵀWσ̇ dt of the flown move (planner weights W)
    piece_boxes: tuple[Box, ...] = ()  # the corridor box of each piece of `path` (untightened)

    @property
    def pieces(self) -> int:
        return 0 if self.path is None else int(self.path.ctrl.shape[0])

    @property
    def piece_durations(self) -> tuple[float, ...]:
        """Duration of each piece of the flown path (s)."""
        return () if self.path is None else tuple(float(x) for x in self.T * np.diff(self.path.breaks))


@dataclass(frozen=True, eq=False)
class PlanResult:
    mission: Mission
    mode: str
    status: str                    # "ok" | "infeasible"
    segments: tuple[SegmentResult, ...]
    plan: SampledPlan | None
    error: InfeasibleError | None = None
    timing_ms: dict = field(default_factory=dict)


def _segment_boxes(mission: Mission, corridor: tuple[Box, ...]) -> tuple[Box, ...] | None:
    glob = mission.limits.corridor
    boxes = corridor or ((glob,) if glob is not None else ())
    if not boxes:
        return None
    if glob is not None:
        boxes = tuple(Box(np.maximum(b.lo, glob.lo), np.minimum(b.hi, glob.hi)) for b in boxes)
    return boxes


def _qp_boxes(vm: VehicleModel, boxes: tuple[Box, ...] | None, start: np.ndarray,
              end: np.ndarray, waypoint: str, tilt: float,
              margin: np.ndarray | None = None) -> tuple[Box, ...]:
    """p_ec boxes for the QP: tightened by how far the whole vehicle reaches from its CoM
    (plan.corridor.qp_bounds; the paper's eq. 11 with d_am + d_CoM); a box is widened just enough to
    contain a hover end point that the conservative margin excludes (the exact corridor check on
    the whole vehicle decides)."""
    if boxes is None:  # no corridor: a box around both ends (a 10,000 km move stays inside)
        return (Box(np.minimum(start, end) - spatial.BIG, np.maximum(start, end) + spatial.BIG),)
    margin = whole_vehicle.qp_margin(vm, tilt) if margin is None else margin
    out = []
    for j, b in enumerate(boxes):
        lo, hi = b.lo + margin, b.hi - margin
        narrow = lo > hi
        if np.any(narrow):
            a = int(np.argmax(narrow))
            need, width = 2 * margin[a], float((b.hi - b.lo)[a])
            raise InfeasibleError(waypoint, "corridor",
                                  f"corridor box {j + 1} is {width:.2f} m wide on {'xyz'[a]}; the "
                                  f"vehicle needs more than {need:.2f} m (twice its reach from "
                                  f"its CoM, any arm pose, tilted up to the limit): widen "
                                  f"the box by {need - width:.2f} m on {'xyz'[a]}")
        for pt, use in ((start, j == 0), (end, j == len(boxes) - 1)):
            if use:
                lo, hi = np.minimum(lo, pt), np.maximum(hi, pt)
        if out:  # the path passes from box j to box j + 1 at a point inside both (tightened)
            gap = np.maximum(out[-1].lo, lo) - np.minimum(out[-1].hi, hi)
            if np.any(gap > 0):
                a = int(np.argmax(gap))
                overlap = float(min(boxes[j - 1].hi[a], b.hi[a]) - max(boxes[j - 1].lo[a], b.lo[a]))
                raise InfeasibleError(waypoint, "corridor",
                                      f"corridor boxes {j} and {j + 1} overlap by {overlap:.2f} m on "
                                      f"{'xyz'[a]}; the vehicle needs more than {overlap + gap[a]:.2f} m "
                                      f"(twice its reach from its CoM) to pass from one to the next: widen the "
                                      f"overlap by {gap[a]:.2f} m on {'xyz'[a]}")
        out.append(Box(lo, hi))
    return tuple(out)


def _check_endpoint(vm: VehicleModel, boxes, cfg: ik.HoverConfig, which: int, waypoint: str):
    err = whole_vehicle.endpoint_error(vm, boxes, cfg, which, waypoint)  # the whole vehicle at hover
    if err is not None:
        raise err


def check_hover(vm: VehicleModel, cfg: ik.HoverConfig, waypoint: str, where: str = "at hover") -> None:
    """The inputs that hold a hover configuration must be within limits: no duration helps.

    Raises InfeasibleError with a hint, e.g. "shoulder_pitch needs 3.10 N·m at hover, limit 2.50 N·m".
    """
    from ..dynamics.flatness import hover_inputs
    from ..text import fixed

    h = hover_inputs(vm, cfg.eta, cfg.psi)
    for j, (tau, lo, hi) in enumerate(zip(h.tau_eta[0], vm.eta_effort_lo, vm.eta_effort_hi)):
        if not lo <= tau <= hi:
            unit = "N·m" if vm.desc.joints[j].kind == "revolute" else "N"
            lim = f"limit {fixed(hi)} {unit}" if lo == -hi else \
                f"limits [{fixed(lo)}, {fixed(hi)}] {unit}"
            amount = fixed(abs(tau)) if lo == -hi else fixed(tau)
            raise InfeasibleError(waypoint, "joint_torque",
                                  f"{vm.desc.joints[j].name} needs {amount} {unit} {where}, "
                                  f"{lim} (joints {np.round(cfg.eta, 3).tolist()})")
    rotors = hover_rotor_problem(vm, h.f_t[0], h.tau_b[0], where)
    if rotors is not None:  # no allocation within [0, f_max] holds the hover (exact test)
        raise InfeasibleError(waypoint, "rotor_thrust",
                              f"{rotors} (CoM offset {np.round(vm.com_offset(cfg.eta), 3).tolist()} m)")
    tmax = vm.desc.body_torque_max
    for a, (tau, lim) in enumerate(zip(h.tau_b[0], tmax)):
        if abs(tau) > lim:
            raise InfeasibleError(waypoint, "body_torque",
                                  f"the base needs {fixed(abs(tau))} N·m about {'xyz'[a]}_b {where} to "
                                  f"hold the arm's CoM offset, limit {fixed(lim)} N·m")


def plan_segment(vm: VehicleModel, mission: Mission, index: int, name: str, start: ik.HoverConfig,
                 end: ik.HoverConfig, corridor: tuple[Box, ...], hold_s: float,
                 gripper: str | None, mode: str, ik_ms: float, toppra: bool = True) -> SegmentResult:
    opts = mission.planner
    t0 = time.perf_counter()
    boxes = _segment_boxes(mission, corridor)
    if index == 0:
        check_hover(vm, start, name, "at the start hover")
    check_hover(vm, end, name)
    _check_endpoint(vm, boxes, start, 0, name)
    _check_endpoint(vm, boxes, end, -1, name)
    s0, s1 = start.sigma, end.sigma
    if np.max(np.abs(s1 - s0)) < 1e-9:  # nothing moves: a pure hold
        return SegmentResult(index, name, gripper, start, end, None, boxes or (), 0.0, 0.0, 0.0,
                             None, hold_s, {"ik": ik_ms, "spatial": 0.0, "temporal": 0.0,
                                            "toppra": 0.0, "total": ik_ms})
    margin, eta_lo, eta_hi = whole_vehicle.qp_bounds(vm, boxes, s0, s1, mission.limits.tilt)
    qp_boxes = _qp_boxes(vm, boxes, s0[:3], s1[:3], name, mission.limits.tilt, margin)
    problem = spatial.SpatialProblem(s0, s1, qp_boxes, eta_lo, eta_hi,
                                     spatial.breaks_for(s0[:3], s1[:3], qp_boxes))
    # the presolve path (paper eqs 16–17): flown in presolve mode, the optimizer's start and
    # fallback in optimal mode
    sp = spatial.solve(problem, opts.order, opts.hover_derivatives, opts.weights,
                       mode="presolve", waypoint=name)
    t1 = time.perf_counter()
    sc = SegmentConstraints(vm, mission.limits, boxes)
    tr = temporal.solve(vm, sc, sp.path, mission.rate_hz, mode, name, T_toppra=None)
    flown = _Flown(sp.path, tr.T, tr.evaluation, tr.binding,
                   OptimizerInfo("none", "presolve mode"))
    if mode == "optimal":
        init = _best_start(vm, mission, sc, problem, flown, name)
        flown = _optimize(vm, mission, sc, boxes, qp_boxes, init, tr.T_presolve, s0, s1,
                          (eta_lo, eta_hi))
    t2 = time.perf_counter()
    T_tp, ttp = None, 0.0
    if toppra:  # TOPPRA's bound on the path that is flown
        T_tp = toppra_duration(vm, flown.path, mission.limits.tilt, limits=mission.limits)
        ttp = (time.perf_counter() - t2) * 1e3
    spatial_ms = (t1 - t0) * 1e3
    temporal_ms = (t2 - t1) * 1e3
    timing = {"ik": ik_ms, "spatial": spatial_ms, "temporal": temporal_ms,
              "optimizer": flown.info.ms, "toppra": ttp,
              "total": ik_ms + spatial_ms + temporal_ms}
    energy = speed_energy(flown.path, opts.weights) / flown.T
    piece_boxes = flown.boxes if flown.boxes is not None else (boxes or ())
    return SegmentResult(index, name, gripper, start, end, flown.path, boxes or (), flown.T,
                         tr.T_presolve, T_tp, flown.evaluation, hold_s, timing, sp.iterations,
                         flown.binding, flown.info, energy, tuple(piece_boxes))


@dataclass(frozen=True, eq=False)
class _Flown:
    path: PiecewisePath
    T: float
    evaluation: Evaluation
    binding: str
    info: OptimizerInfo
    boxes: tuple[Box, ...] | None = None   # one per piece (None: the segment's)


def _best_start(vm: VehicleModel, mission: Mission, sc: SegmentConstraints,
                problem: spatial.SpatialProblem, presolve: _Flown, name: str) -> _Flown:
    """The optimizer's start and fallback: the presolve path at its exact dilation, or, where
    the corridor leaves the spatial QP freedom (several boxes), the kinetic-energy path
    (eq. 14a) at its exact dilation when that is shorter."""
    opts = mission.planner
    if len(problem.boxes) == 1:
        return presolve
    ke = spatial.solve(problem, opts.order, opts.hover_derivatives, opts.weights,
                       mode="optimal", waypoint=name)
    tr = temporal.solve(vm, sc, ke.path, mission.rate_hz, "optimal", name, T_toppra=None)
    if tr.T < presolve.T:
        return _Flown(ke.path, tr.T, tr.evaluation, tr.binding, presolve.info)
    return presolve


def _optimize(vm: VehicleModel, mission: Mission, sc: SegmentConstraints, boxes, qp_boxes,
              init: _Flown, T_presolve: float, s0: np.ndarray, s1: np.ndarray,
              eta_bounds: tuple[np.ndarray, np.ndarray]) -> _Flown:
    """Optimal mode: the optimizer's path (trajopt) once the certificate (temporal.certify, the
    exact dilation and the dense re-check) has found its duration, when its objective is
    smaller than the start's (`_best_start`: the presolve path, or the kinetic-energy path, at
    its exact dilation), which is flown otherwise. eta_bounds: the joints' bounds of the spatial
    QP (plan.corridor.qp_bounds: between the hover ends where a corridor is tight)."""
    opts = mission.planner
    w = opts.objective.kinetic_energy
    t0 = time.perf_counter()

    def keep(status: str, **kw) -> _Flown:
        info = OptimizerInfo("scp", f"fallback: {status}",
                             improvement=1.0 - init.T / T_presolve,
                             ms=(time.perf_counter() - t0) * 1e3, **kw)
        return _Flown(init.path, init.T, init.evaluation, init.binding, info)

    res = trajopt.optimize(sc, s0, s1, init.path, init.T, qp_boxes, *eta_bounds,
                           opts.weights, opts.objective)
    stats = dict(iterations=res.iterations, evaluations=res.evaluations)
    if res.path is None:
        return keep(res.status, **stats)
    stats["proposed_T"] = res.T
    Q = speed_energy(res.path, opts.weights)
    cert = temporal.certify(res.constraints, res.path, mission.rate_hz, res.T, T_presolve,
                            T_objective=math.sqrt(w * Q) if w > 0 else 0.0)
    if cert is None:
        return keep("its path has no certified duration up to the presolve's", **stats)
    J_opt = cert.T + w * Q / cert.T
    J_fb = init.T + w * speed_energy(init.path, opts.weights) / init.T
    if not J_opt < J_fb:
        return keep(f"no improvement (objective {J_opt:.4g} against {J_fb:.4g})", **stats)
    info = OptimizerInfo("scp", "improved", improvement=1.0 - cert.T / T_presolve,
                         ms=(time.perf_counter() - t0) * 1e3, **stats)
    return _Flown(res.path, cert.T, cert.evaluation, cert.binding, info, res.constraints.boxes)


def _start_config(vm: VehicleModel, mission: Mission) -> ik.HoverConfig:
    st = mission.start
    if st.base_position is not None:
        return ik.config_from_base(vm, st.base_position, float(st.yaw or 0.0), st.joints)
    eta0 = np.clip(np.zeros(vm.k), vm.eta_lower, vm.eta_upper)
    fixed = {}
    if vm.desc.gripper is not None:
        fixed[vm.desc.gripper.joint] = vm.desc.gripper.open
    return ik.solve(vm, "start", st.tool_position, st.tool_quat, 0.0, eta0, fixed,
                    _ik_weights(mission))


def _ik_weights(mission: Mission) -> np.ndarray:
    return np.asarray(mission.planner.weights)[3:]


@dataclass(frozen=True, eq=False)
class HoverStep:
    """One segment of a mission before planning: the hover configurations it connects.

    name: the waypoint name, or `<wp>/gripper_<cmd>` for the gripper actuation segment that
    follows a waypoint changing the gripper state (base and yaw fixed, only the gripper joint
    moves). corridor: the waypoint's boxes (the last one for an actuation segment). hold_s: the
    hold after the move (0 before an actuation segment, which then holds). gripper: the command
    in force during the segment ('open' | 'closed' | None). ik_ms: time spent in IK.
    """

    name: str
    start: ik.HoverConfig
    end: ik.HoverConfig
    corridor: tuple[Box, ...]
    hold_s: float
    gripper: str | None
    ik_ms: float


def hover_steps(vm: VehicleModel, mission: Mission) -> Iterator[HoverStep]:
    """The mission's segments as hover-to-hover steps, solved lazily (IK of waypoint i + 1 runs
    only after the consumer has handled step i). Raises InfeasibleError from the IK.

    Shared by the flatness planner and the kinematic baseline (amplan.plan.waypoint_baseline) so both plan
    the same segment list between the same hover configurations.
    """
    cfg = _start_config(vm, mission)
    grip = vm.desc.gripper
    grip_state = None
    if grip is not None:
        grip_state = "open" if abs(cfg.eta[grip.joint] - grip.open) <= \
            abs(cfg.eta[grip.joint] - grip.closed) else "closed"
    for wp in mission.waypoints:
        t0 = time.perf_counter()
        fixed = {grip.joint: cfg.eta[grip.joint]} if grip is not None else {}
        end = ik.solve(vm, wp.name, wp.position, wp.quat, cfg.psi, cfg.eta, fixed,
                       _ik_weights(mission))
        ik_ms = (time.perf_counter() - t0) * 1e3
        actuate = grip is not None and wp.gripper is not None and wp.gripper != grip_state
        yield HoverStep(wp.name, cfg, end, wp.corridor, 0.0 if actuate else wp.hold_s,
                        grip_state, ik_ms)
        cfg = end
        if actuate:
            eta = cfg.eta.copy()
            eta[grip.joint] = grip.open if wp.gripper == "open" else grip.closed
            end = ik.config_from_base(vm, cfg.p_eb, cfg.psi, eta)
            end = ik.HoverConfig(end.p_ec, end.psi, end.eta, end.p_eb, end.tool_position,
                                 end.tool_R, cfg.position_error_m, cfg.orientation_error_rad)
            grip_state = wp.gripper
            yield HoverStep(f"{wp.name}/gripper_{wp.gripper}", cfg, end,
                            wp.corridor[-1:] if wp.corridor else (), wp.hold_s, grip_state, 0.0)
            cfg = end


def plan_mission(mission: Mission, mode: str | None = None, toppra: bool = True) -> PlanResult:
    """Plan every segment of a mission. Infeasibility is returned (status), not raised."""
    mode = mode or mission.planner.mode
    vm = VehicleModel(mission.vehicle)
    t_all = time.perf_counter()
    segments: list[SegmentResult] = []
    try:
        for st in hover_steps(vm, mission):
            segments.append(plan_segment(vm, mission, len(segments), st.name, st.start, st.end,
                                         st.corridor, st.hold_s, st.gripper, mode, st.ik_ms,
                                         toppra))
    except InfeasibleError as e:
        log.info("mission %s infeasible: %s", mission.name, e)
        return PlanResult(mission, mode, "infeasible", tuple(segments), None, e,
                          {"total": (time.perf_counter() - t_all) * 1e3})
    t_plan = (time.perf_counter() - t_all) * 1e3
    ts = time.perf_counter()
    plan = sample_plan(vm, mission, segments)
    return PlanResult(mission, mode, "ok", tuple(segments), plan, None,
                      {"plan": t_plan, "sample": (time.perf_counter() - ts) * 1e3})


# ------------------------------------------------------------------------------ sampling

class Timeline:
    """Piecewise description of the whole mission in time: moves and holds."""

    def __init__(self, segments: list[SegmentResult] | tuple[SegmentResult, ...]):
        self.segments = list(segments)
        starts, t = [], 0.0
        for s in self.segments:
            starts.append(t)
            t += s.T + s.hold_s
        self.starts = np.array(starts)
        self.total = t

    def locate(self, t: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, len(self.segments) - 1)

    def jets(self, t: np.ndarray, n_out: int) -> FlatJets:
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.total)
        seg = self.locate(t)
        out = [np.zeros((len(t), n_out)) for _ in range(5)]
        for j in np.unique(seg):
            sel = seg == j
            s = self.segments[j]
            tl = t[sel] - self.starts[j]
            moving = (tl < s.T) & (s.path is not None) if s.T > 0 else np.zeros(len(tl), bool)
            if np.any(moving):
                jt = s.path.jets(tl[moving] / s.T, s.T)
                idx = np.flatnonzero(sel)[moving]
                for d in range(5):
                    out[d][idx] = jt[d]
            idx = np.flatnonzero(sel)[~moving]
            out[0][idx] = s.end.sigma
        return FlatJets(t, *out)


def sample_plan(vm: VehicleModel, mission: Mission, segments) -> SampledPlan:
    """Sample the whole mission at rate_hz (hover holds included) through the flatness map."""
    tl = Timeline(segments)
    n = int(np.floor(tl.total * mission.rate_hz + 1e-9))
    t = np.arange(n + 1) / mission.rate_hz
    n_out = 4 + vm.k
    state = flat_map(vm, tl.jets(t, n_out))
    kin = state.kin
    kp = kinematics(vm, tl.jets(t + JERK_H, n_out))
    km = kinematics(vm, tl.jets(np.maximum(t - JERK_H, 0.0), n_out))
    dt = (t + JERK_H).clip(max=tl.total) - np.maximum(t - JERK_H, 0.0)
    jerk = (kp.a - km.a) / np.where(dt > 0, dt, 1.0)[:, None]
    jerk[dt <= 0] = 0.0
    return SampledPlan(kin=kin, inp=state.inp, base_jerk=jerk,
                       **plan_fields(vm, mission, segments, tl, t, kin))


def plan_fields(vm: VehicleModel, mission: Mission, segments, tl: Timeline, t: np.ndarray,
                kin) -> dict:
    """The SampledPlan fields every planner fills the same way: tool pose (E) from the base pose
    and the arm's FK, per-sample segment/moving/gripper, the segment table, mission and vehicle
    identity. t (N,) s; kin: FlatKinematics at t."""
    from ..rotations import rotation_to_quat

    R_bt, p_bt = vm.vdyn.tool(kin.eta)  # vectorized FK (= Pinocchio, tests/test_vdyn.py)
    tool_p = kin.p + np.einsum("nij,nj->ni", kin.R, p_bt)
    tool_R = np.einsum("nij,njk->nik", kin.R, R_bt)
    seg = tl.locate(t)
    local = t - tl.starts[seg]
    moving = local < np.array([s.T for s in segments])[seg]
    grip = np.array([s.gripper for s in segments], dtype=object)[seg]
    infos = []
    for j, s in enumerate(segments):
        wp_q = rotation_to_quat(s.end.tool_R[None])[0]
        infos.append(SegmentInfo(j, s.name, float(tl.starts[j]), float(tl.starts[j] + s.T),
                                 float(tl.starts[j] + s.T + s.hold_s), s.gripper,
                                 s.end.tool_position, wp_q, tuple(s.boxes)))
    d = mission.vehicle
    return dict(mission_name=mission.name, rate_hz=mission.rate_hz, t=t, tool_position=tool_p,
                tool_quat=rotation_to_quat(tool_R), segment=seg, moving=moving, gripper=grip,
                segments=tuple(infos), mission_file=mission.file, mission_text=mission.text,
                vehicle_file=d.file, vehicle_text=d.source_text, mission_sha256=mission.sha256,
                vehicle_sha256=d.sha256)
