"""amplan verify: fly a plan.mcap in closed loop against the plant FMU and measure tracking.

The plan is read back from the MCAP file (not from memory). A flight stack is emulated:
setpoints are consumed at their MCAP rate with a zero-order hold (as PX4 does with offboard
setpoints); a geometric SE(3) tracking controller on the base (Lee, Leok & McClamroch 2010) and
joint servos run at 250 Hz; the rotor allocation f = D⁺[f_t, τ_b] saturates to [0, f_max]; the
plant is the vehicle's FMU (CasADi forward dynamics, RK4 ≤ 1 ms inside fmi2DoStep).

Feedforward modes:
- none: position setpoints only (the base and joint loops see zero desired velocity); integral
  action in every loop holds static loads, like PX4's and a servo's PID;
- velocity: + base and joint velocity setpoints (the paper's "velocity FF");
- full: + base acceleration, attitude and body-rate setpoints, the planned thrust vector
  f_t R_d e3, body torques τ_b and joint efforts τ_η from the flatness map.

Gains (documented, tuned once for the shipped vehicles), with J the rigid-body inertia about the
base origin and I_j = √(M_jj / (M⁻¹)_jj) the geometric mean of the locked and the effective joint inertia
at the start configuration (Pinocchio CRBA):
position ω_n = 2 rad/s, ζ = 0.9, integral 2.5 s⁻³; attitude ω_n = 14 rad/s, ζ = 0.8, integral
ω_n³/20; joints ω_n = 25 rad/s, ζ = 1, integral ω_n³/20. Before t = 0 the vehicle hovers at
the start setpoint for 6 s (the mission starts from a settled hover, integrators converged —
this matters for a mismatched plant); errors are recorded from t = 0. Integral terms are
limited to 0.3 g, τ_b^max and the joint effort limits (anti-windup).
Tracking errors are sampled at the MCAP sample times (actual state interpolated linearly
between the two 250 Hz steps around each sample time).
"""
from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from .errors import AmplanError, InputError
from .verify_types import Tracking, VerifyOutcome

log = logging.getLogger(__name__)
SCHEMA = "amplan.verify/1"
CONTROL_HZ = 250.0
FEEDFORWARD = ("none", "velocity", "full")


class VerifyError(AmplanError, RuntimeError):
    """The co-simulation could not run (bad plan file, plant failure)."""


@dataclass(frozen=True)
class Gains:
    pos_wn: float = 2.0
    pos_zeta: float = 0.9
    pos_ki: float = 2.5
    settle_s: float = 6.0
    att_wn: float = 14.0
    att_zeta: float = 0.8
    joint_wn: float = 25.0
    joint_zeta: float = 1.0
    integral_div: float = 20.0


def _quat_to_R(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _vee(S: np.ndarray) -> np.ndarray:
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


def _cross3(a, b) -> np.ndarray:
    """Cross product of two 3-vectors (np.cross costs ~20 µs a call on tiny arrays)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _R_from_z_yaw(z: np.ndarray, psi: float) -> np.ndarray:
    """R with third column z and ZYX yaw psi: x_b ∝ y_c × z (as in the flatness map)."""
    c, s_ = math.cos(psi), math.sin(psi)
    z0, z1, z2 = float(z[0]), float(z[1]), float(z[2])
    x0, x1, x2 = c * z2, s_ * z2, -s_ * z1 - c * z0   # y_c × z with y_c = (−s, c, 0)
    n = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    x0, x1, x2 = x0 / n, x1 / n, x2 / n
    y0, y1, y2 = z1 * x2 - z2 * x1, z2 * x0 - z0 * x2, z0 * x1 - z1 * x0
    return np.array([[x0, y0, z0], [x1, y1, z1], [x2, y2, z2]])


def _load_vehicle(rec):
    from .vehicle.description import load_vehicle, parse_vehicle
    from .yamlio import parse_yaml

    f = rec.metadata.get("vehicle_file", "")
    sha = rec.metadata.get("vehicle_sha256", "")
    if f and Path(f).is_file():
        desc = load_vehicle(f)
        if desc.sha256 == sha:
            return desc
        log.warning("%s changed since planning; using the copy attached to the MCAP", f)
    if not rec.vehicle_yaml:
        raise VerifyError(f"{rec.path}: no vehicle description (file or attachment)")
    return parse_vehicle(parse_yaml(rec.vehicle_yaml, f or "vehicle.yaml"))


def _tolerances(rec, mission) -> dict:
    from .mission.types import VerifyOptions

    if mission is not None:
        v = mission.verify
    else:
        v = VerifyOptions()
        f = rec.metadata.get("mission_file", "")
        try:
            from .mission import load_missions

            if f and Path(f).is_file():
                for m in load_missions(f):
                    if m.name == rec.mission_name:
                        v = m.verify
                        break
        except InputError as e:
            log.warning("cannot read the mission's verify tolerances from %s: %s", f, e)
    return {"feedforward": v.feedforward, "tool_rms_m": v.tool_rms_m, "tool_max_m": v.tool_max_m,
            "base_rms_m": v.base_rms_m, "base_max_m": v.base_max_m,
            "final_tool_error_m": v.final_tool_error_m}


def _scaled_parameters(desc, mass_scale: float, inertia_scale: float) -> dict:
    params = {"base.mass": desc.base.mass * mass_scale}
    idx = [(1, 1), (2, 2), (3, 3), (1, 2), (1, 3), (2, 3)]
    for (i, j) in idx:
        params[f"base.inertia[{i},{j}]"] = desc.base.inertia[i - 1, j - 1] * inertia_scale
    for n, jt in enumerate(desc.joints, start=1):
        params[f"link[{n}].mass"] = jt.link.mass * mass_scale
        for (i, j) in idx:
            params[f"link[{n}].inertia[{i},{j}]"] = jt.link.inertia[i - 1, j - 1] * inertia_scale
    return params


def _stats(err: np.ndarray) -> tuple[float, float]:
    n = np.linalg.norm(err, axis=1)
    return (float(np.sqrt(np.mean(n ** 2))) if n.size else 0.0, float(n.max()) if n.size else 0.0)


def run_verify(mcap_path: Path, out_json: Path | None, *, mission=None, feedforward: str | None = None,
               plant: Path | None = None, mass_scale: float = 1.0, inertia_scale: float = 1.0,
               progress: Callable[[float], None] | None = None, gains: Gains = Gains()) -> VerifyOutcome:
    """Co-simulate the plan in `mcap_path` and write verify.json (atomically) to `out_json`."""
    import pinocchio as pin

    from .export import read_mcap
    from .plant.cache import ensure_fmu
    from .plant.cosim import InitialState, PlantSim
    from .vehicle.description import G
    from .vehicle.model import VehicleModel

    rec = read_mcap(mcap_path)
    # the vehicle the user named (through the mission) when there is one; else the MCAP's. Only a
    # user-named vehicle file decides where a cached FMU is loaded from: for a vehicle taken from
    # the MCAP the cache is ./plants/build (amplan's own), never a folder the file points to.
    if mission is not None and mission.vehicle.sha256 == rec.metadata.get("vehicle_sha256"):
        desc, cache_dir = mission.vehicle, None
    else:
        desc, cache_dir = _load_vehicle(rec), Path("plants") / "build"
    vm = VehicleModel(desc)
    tol = _tolerances(rec, mission)
    ff = feedforward or tol.pop("feedforward")
    tol.pop("feedforward", None)
    if ff not in FEEDFORWARD:
        raise InputError(f"--feedforward: expected one of {list(FEEDFORWARD)}, found {ff!r}")
    if ff == "full" and not rec.has_feedforward:
        log.info("%s carries no feedforward (kinematic plan): flying it with velocity feedforward",
                 mcap_path)
        ff = "velocity"
    fmu_path = Path(plant) if plant is not None else ensure_fmu(desc, cache_dir).path
    k, nrot = vm.k, vm.desc.n_rotors
    N = rec.n_samples
    rate = rec.rate_hz
    dt = 1.0 / CONTROL_HZ
    t_end = float(rec.t[-1])
    n_steps = int(math.ceil(t_end / dt - 1e-9))

    # nominal model quantities for the controller (it does not know the mismatch)
    m_t = vm.m_t
    q0 = np.concatenate([rec.base_position[0], rec.base_quat[0], rec.joint_position[0]])
    M0 = pin.crba(vm.model, vm.data, q0)
    M0 = np.triu(M0) + np.triu(M0, 1).T
    J = M0[3:6, 3:6]
    # effective joint inertia with the other joints and the floating base free: 1/(M⁻¹)_jj
    I_eff = 1.0 / np.diag(np.linalg.inv(M0))[6:] if k else np.zeros(0)
    # servo gains on the geometric mean of the effective and the locked (diagonal) inertia:
    # stable at 250 Hz for the coupled chain, stiff enough against gravity
    Ij = np.sqrt(I_eff * np.diag(M0)[6:]) if k else np.zeros(0)
    Kp, Kv, Ki = gains.pos_wn ** 2, 2 * gains.pos_zeta * gains.pos_wn, gains.pos_ki
    KR = J * gains.att_wn ** 2
    Kw = J * 2 * gains.att_zeta * gains.att_wn
    KRi = J * gains.att_wn ** 3 / gains.integral_div
    Kjp = Ij * gains.joint_wn ** 2
    Kjd = Ij * 2 * gains.joint_zeta * gains.joint_wn
    Kji = Ij * gains.joint_wn ** 3 / gains.integral_div
    # anti-windup: each integral term is limited to a physical authority
    ip_max = 0.3 * G / Ki
    iR_max = vm.desc.body_torque_max / np.diag(KRi)
    ij_max = vm.eta_effort / Kji if k else np.zeros(0)
    Dp = vm.allocation_pinv
    fmax = vm.f_max

    if rec.rotor_thrust is not None:
        f0 = rec.rotor_thrust[0]
    else:
        from .flatness import hover_inputs

        f0 = hover_inputs(vm, rec.joint_position[0]).rotor_thrust[0]
    init = InitialState(p=rec.base_position[0], quat=rec.base_quat[0], v=rec.base_velocity[0],
                        omega=rec.body_rates[0], eta=rec.joint_position[0],
                        deta=rec.joint_velocity[0], rotor_thrust=np.clip(f0, 0, fmax))
    params = _scaled_parameters(desc, mass_scale, inertia_scale)
    Rd_all = np.array([_quat_to_R(q) for q in rec.base_quat])
    yaw_all = np.arctan2(Rd_all[:, 1, 0], Rd_all[:, 0, 0])

    base_err = np.zeros((N, 3))
    tool_err = np.zeros((N, 3))
    sat = np.zeros(N, dtype=bool)
    sat_time = 0.0
    ip = np.zeros(3)
    iR = np.zeros(3)
    ij = np.zeros(k)
    e3 = np.array([0.0, 0.0, 1.0])
    wall0 = time.perf_counter()
    try:
        sim = PlantSim(fmu_path, initial_state=init, parameters=params)
    except AmplanError:
        raise
    n_settle = int(round(gains.settle_s / dt))
    # setpoints per MCAP sample for this feedforward mode (the loop only indexes them)
    full, none = ff == "full", ff == "none"
    p_d = rec.base_position
    v_d = np.zeros_like(rec.base_velocity) if none else rec.base_velocity
    F_ff = rec.thrust[:, None] * Rd_all[:, :, 2] if full else np.tile(m_t * G * e3, (N, 1))
    w_d = rec.body_rates if full else np.zeros((N, 3))
    tau_ff = rec.torque if full else None
    eta_d = rec.joint_position
    deta_d = np.zeros_like(rec.joint_velocity) if none else rec.joint_velocity
    eff_ff = rec.joint_effort if full else np.zeros((N, k))
    eff_max = vm.eta_effort
    with sim:
        sl = sim.output_slices
        sl_p, sl_q, sl_v, sl_w = sl["p"], sl["quat"], sl["v"], sl["omega"]
        sl_eta, sl_deta, sl_tool = sl["eta"], sl["deta"], sl["tool_position"]

        class _S:  # the outputs the loop needs, read from the FMU's buffer (no PlantState)
            __slots__ = ("p", "R", "v", "omega", "eta", "deta", "tool_position")

            def __init__(self, o):
                self.p, self.v, self.omega = o[sl_p].copy(), o[sl_v].copy(), o[sl_w].copy()
                self.eta, self.deta = o[sl_eta].copy(), o[sl_deta].copy()
                self.tool_position = o[sl_tool].copy()
                self.R = _quat_to_R(o[sl_q])

        s = _S(sim.read_outputs())
        next_i = 0
        tnow = -n_settle * dt
        prev = (tnow, s.p, s.tool_position)
        for n in range(-n_settle, n_steps):
            i = max(0, min(int(math.floor(tnow * rate + 1e-9)), N - 1))   # zero-order hold
            R = s.R
            w = s.omega
            ep = s.p - p_d[i]
            ev = s.v - v_d[i]
            ip = np.minimum(np.maximum(ip + ep * dt, -ip_max), ip_max)
            F = m_t * (-Kp * ep - Kv * ev - Ki * ip) + F_ff[i]
            if F[2] <= 0.1 * m_t * G:
                F[2] = 0.1 * m_t * G
            Rdes = _R_from_z_yaw(F / math.sqrt(float(F @ F)), yaw_all[i])
            f_t = float(F @ R[:, 2])
            eR = 0.5 * _vee(Rdes.T @ R - R.T @ Rdes)
            ew = w - R.T @ (Rdes @ w_d[i])
            iR = np.minimum(np.maximum(iR + eR * dt, -iR_max), iR_max)
            tau = -KR @ eR - Kw @ ew - KRi @ iR
            tau = tau + (tau_ff[i] if tau_ff is not None else _cross3(w, J @ w))
            cmd = Dp @ np.concatenate([[f_t], tau])
            clipped = np.minimum(np.maximum(cmd, 0.0), fmax)
            saturated = bool(np.any(np.abs(clipped - cmd) > 1e-9))
            if k:
                ejp = eta_d[i] - s.eta
                ejv = deta_d[i] - s.deta
                ij = np.minimum(np.maximum(ij + ejp * dt, -ij_max), ij_max)
                eff = Kjp * ejp + Kjd * ejv + Kji * ij + eff_ff[i]
                eff = np.minimum(np.maximum(eff, -eff_max), eff_max)
            else:
                eff = np.zeros(0)
            sim.step(dt, clipped, eff)
            tnow = (n + 1) * dt
            s = _S(sim.read_outputs())
            if saturated and tnow > 0:
                sat_time += dt
            while next_i < N and rec.t[next_i] <= tnow + 1e-12:
                t0p, p0, tool0 = prev
                a = (rec.t[next_i] - t0p) / (tnow - t0p)
                base_err[next_i] = p0 + a * (s.p - p0) - rec.base_position[next_i]
                tool_err[next_i] = tool0 + a * (s.tool_position - tool0) - rec.tool_position[next_i]
                sat[next_i] = saturated
                next_i += 1
            prev = (tnow, s.p, s.tool_position)
            if progress is not None and n % 250 == 0 and n >= 0:
                progress(tnow / max(t_end, 1e-9))
            if not (abs(ep[0]) + abs(ep[1]) + abs(ep[2]) < 50.0):   # also catches NaN
                raise VerifyError(f"{mcap_path}: the co-simulation diverged at t = {tnow:.2f} s "
                                  f"(base error {np.linalg.norm(ep):.1f} m)")
    wall = time.perf_counter() - wall0
    tool_rms, tool_max = _stats(tool_err)
    base_rms, base_max = _stats(base_err)
    final = float(np.linalg.norm(tool_err[-1]))
    segs = []
    for row in rec.segments:
        sel = rec.segment == row.index
        tr, tm = _stats(tool_err[sel])
        br, bm = _stats(base_err[sel])
        segs.append({"index": int(row.index), "name": row.name, "tool_rms_m": round(tr, 6),
                     "tool_max_m": round(tm, 6), "base_rms_m": round(br, 6), "base_max_m": round(bm, 6)})
    checks = {"tool_rms_m": tool_rms, "tool_max_m": tool_max, "base_rms_m": base_rms,
              "base_max_m": base_max, "final_tool_error_m": final}
    failed = [f"{k_} {v:.4f} m > {tol[k_]:.4f} m" for k_, v in checks.items() if v > tol[k_]]
    report = {
        "schema": SCHEMA, "passed": not failed, "feedforward": ff, "plant": str(fmu_path),
        "mission": rec.mission_name, "planner": rec.metadata.get("planner", ""),
        "tool_rms_m": round(tool_rms, 6), "tool_max_m": round(tool_max, 6),
        "base_rms_m": round(base_rms, 6), "base_max_m": round(base_max, 6),
        "final_tool_error_m": round(final, 6), "rotor_saturation_s": round(sat_time, 4),
        "realtime_factor": round((t_end + n_settle * dt) / wall, 1) if wall > 0 else None,
        "duration_s": round(t_end, 4), "mass_scale": mass_scale, "inertia_scale": inertia_scale,
        "control_rate_hz": CONTROL_HZ, "setpoint_rate_hz": rate,
        "tolerances": {k_: float(v) for k_, v in tol.items()},
        "failures": failed, "segments": segs,
    }
    if out_json is not None:
        from .atomic import write_text

        write_text(out_json, json.dumps(report, indent=2) + "\n")
    tracking = Tracking(rec.t, base_err, tool_err, rec.segment, sat)
    return VerifyOutcome(not failed, report, tracking,
                         "; ".join(failed) if failed else "within tolerance")
