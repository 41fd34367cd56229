"""A SampledPlan made without the planner, for the export tests.

Two segments of smooth polynomial flat outputs σ = [p_ec, ψ, η] between three hover states:
σ(t) = σ_a + (σ_b − σ_a)·s(t/T) with the degree-9 smoothstep s (s⁽ʲ⁾ = 0 at both ends for
j = 1..4, so each move starts and ends at hover with zero body rates), each move followed by a
hover hold. The flatness map gives state and inputs; the tool pose is base pose ∘ tool_in_body(η);
the base jerk is the central difference of the base acceleration.
"""
from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

# smoothstep of degree 9: coefficients of τ^5..τ^9
_S = np.array([0, 0, 0, 0, 0, 126, -420, 540, -315, 70], dtype=float)


def _smoothstep(tau: np.ndarray, j: int) -> np.ndarray:
    c = _S.copy()
    for _ in range(j):
        c = c[1:] * np.arange(1, c.shape[0])
    return np.polynomial.polynomial.polyval(tau, c)


@lru_cache(maxsize=None)
def vehicle_model(vehicle_yaml: str):
    from amplan.vehicle import VehicleModel, load_vehicle

    path = Path(vehicle_yaml)
    if not path.is_absolute():
        path = ROOT / path
    return VehicleModel(load_vehicle(path))


def _waypoints(vm) -> list[tuple[np.ndarray, float, np.ndarray]]:
    """Three hover states (p_ec, ψ, η). ψ crosses −π/2 so that yaw_ned wraps past ±π."""
    lo, hi = vm.eta_lower, vm.eta_upper
    mid = 0.5 * (lo + hi)
    span = hi - lo
    etas = [mid + 0.10 * span, mid - 0.15 * span, mid + 0.20 * span]
    g = vm.desc.gripper
    if g is not None:  # the finger follows the commands: open at waypoint 1, closed at 2
        etas[0][g.joint], etas[1][g.joint], etas[2][g.joint] = g.closed, g.open, g.closed
    return [(np.array([0.0, 0.0, 1.5]), 0.3, etas[0]),
            (np.array([1.6, -0.8, 2.1]), -1.0, etas[1]),
            (np.array([0.4, 1.2, 1.8]), -2.2, etas[2])]


def synthetic_plan(vehicle_yaml: str = "plants/am4dof_camera.yaml", rate_hz: float = 20,
                   move_s: tuple[float, float] = (2.5, 3.0),
                   hold_s: tuple[float, float] = (1.0, 0.5),
                   feedforward: bool = True, mission_name: str = "synthetic two-segment"):
    """SampledPlan of two move+hold segments, sampled at rate_hz from t = 0 to the last hold end.

    feedforward=False gives a kinematic-baseline-like plan: planner 'waypoint',
    has_feedforward False, inp None (the exporter must not touch it).
    The matching VehicleModel is `vehicle_model(vehicle_yaml)` (cached).
    """
    from amplan.dynamics.flatness import FlatJets, flat_map, kinematics, rotation_to_quat
    from amplan.mission.types import Box
    from amplan.plan.types import SampledPlan, SegmentInfo

    vm = vehicle_model(vehicle_yaml)
    wps = _waypoints(vm)
    sig = [np.concatenate([p, [psi], eta]) for p, psi, eta in wps]
    bounds = []
    t = 0.0
    for T, H in zip(move_s, hold_s):
        bounds.append((t, t + T, t + T + H))
        t += T + H
    total = bounds[-1][2]
    N = int(round(total * rate_hz)) + 1
    ts = np.arange(N) / rate_hz
    jets = [np.zeros((N, 4 + vm.k)) for _ in range(5)]
    segment = np.zeros(N, dtype=int)
    moving = np.zeros(N, dtype=bool)
    for j, (t0, t1, t2) in enumerate(bounds):
        inside = (ts >= t0 - 1e-12) & ((ts < t2 - 1e-12) | (j == len(bounds) - 1))
        segment[inside] = j
        T = t1 - t0
        tau = np.clip((ts[inside] - t0) / T, 0.0, 1.0)
        d = sig[j + 1] - sig[j]
        for k in range(5):
            base = sig[j] if k == 0 else 0.0
            jets[k][inside] = base + np.outer(_smoothstep(tau, k) / T ** k, d)
        moving[inside] = ts[inside] < t1 - 1e-12
    fj = FlatJets(ts, *jets)
    if feedforward:
        st = flat_map(vm, fj)
        kin, inp = st.kin, st.inp
    else:
        kin, inp = kinematics(vm, fj), None

    tool_p = np.empty((N, 3))
    tool_R = np.empty((N, 3, 3))
    for i in range(N):
        R_bt, p_bt = vm.tool_in_body(kin.eta[i])
        tool_p[i] = kin.p[i] + kin.R[i] @ p_bt
        tool_R[i] = kin.R[i] @ R_bt
    tool_q = rotation_to_quat(tool_R)
    jerk = np.gradient(kin.a, ts, axis=0)

    has_gripper = vm.desc.gripper is not None
    seg_grip = ["open", "closed"] if has_gripper else [None, None]
    gripper = np.empty(N, dtype=object)
    in_force = None
    for i in range(N):
        j = segment[i]
        if not moving[i] and seg_grip[j] is not None:
            in_force = seg_grip[j]
        gripper[i] = in_force

    segments = []
    names = ["reach_shelf", "inspect_corner"]
    for j, (t0, t1, t2) in enumerate(bounds):
        i_end = int(np.argmin(np.abs(ts - t1)))
        sel = segment == j
        lo = kin.p[sel].min(axis=0) - 0.5
        hi = kin.p[sel].max(axis=0) + 0.5
        segments.append(SegmentInfo(index=j, name=names[j], t_start=t0, t_move_end=t1, t_end=t2,
                                    gripper=seg_grip[j], target_position=tool_p[i_end].copy(),
                                    target_quat=tool_q[i_end].copy(),
                                    corridor=(Box(lo, hi),)))

    mission_text = (f"# synthetic mission for the export tests\nname: {mission_name}\n"
                    f"plant: {vehicle_yaml}\nrate_hz: {rate_hz}\nwaypoints:\n"
                    + "".join(f"  - name: {n}\n" for n in names)).encode()
    desc = vm.desc
    plan = SampledPlan(
        mission_name=mission_name, rate_hz=float(rate_hz), t=ts, kin=kin, inp=inp,
        base_jerk=jerk, tool_position=tool_p, tool_quat=tool_q, segment=segment, moving=moving,
        gripper=gripper, segments=tuple(segments),
        planner="flatness" if feedforward else "waypoint", has_feedforward=feedforward,
        mission_file="tasks/synthetic.yaml", mission_text=mission_text,
        vehicle_file=str(vehicle_yaml), vehicle_text=desc.source_text,
        mission_sha256=hashlib.sha256(mission_text).hexdigest(), vehicle_sha256=desc.sha256)
    return plan
