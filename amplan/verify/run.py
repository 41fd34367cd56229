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
from typing import Callable, NamedTuple

import numpy as np

from ..errors import AmplanError, InputError
from ..rotations import quat_to_matrix
from .types import Tracking, VerifyOutcome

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


def _load_vehicle(rec):
    from ..vehicle.loader import load_vehicle, parse_vehicle
    from ..yamlio import parse_yaml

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
    from ..mission.types import VerifyOptions

    if mission is not None:
        v = mission.verify
    else:
        v = VerifyOptions()
        f = rec.metadata.get("mission_file", "")
        try:
            from ..mission import load_missions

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


class ControllerGains(NamedTuple):
    """The controller's gains from the nominal model at the plan's first sample (the controller
    does not know a mass or inertia mismatch). J: base inertia block of the mass matrix; position
    gains per unit mass; attitude gains 3 × 3; joint gains per joint; *_max: anti-windup bounds of
    the integral states (each integral term limited to a physical authority)."""

    J: np.ndarray
    Kp: float
    Kv: float
    Ki: float
    KR: np.ndarray
    Kw: np.ndarray
    KRi: np.ndarray
    Kjp: np.ndarray
    Kjd: np.ndarray
    Kji: np.ndarray
    ip_max: float
    iR_max: np.ndarray
    ij_max: np.ndarray


def controller_gains(vm, rec, gains: Gains) -> ControllerGains:
    import pinocchio as pin

    from ..vehicle.types import G

    k = vm.k
    q0 = np.concatenate([rec.base_position[0], rec.base_quat[0], rec.joint_position[0]])
    M0 = pin.crba(vm.model, vm.data, q0)
    M0 = np.triu(M0) + np.triu(M0, 1).T
    J = M0[3:6, 3:6]
    # effective joint inertia with the other joints and the floating base free: 1/(M⁻¹)_jj
    I_eff = 1.0 / np.diag(np.linalg.inv(M0))[6:] if k else np.zeros(0)
    # servo gains on the geometric mean of the effective and the locked (diagonal) inertia:
    # stable at 250 Hz for the coupled chain, stiff enough against gravity
    Ij = np.sqrt(I_eff * np.diag(M0)[6:]) if k else np.zeros(0)
    Ki = gains.pos_ki
    KRi = J * gains.att_wn ** 3 / gains.integral_div
    Kji = Ij * gains.joint_wn ** 3 / gains.integral_div
    return ControllerGains(
        J=J, Kp=gains.pos_wn ** 2, Kv=2 * gains.pos_zeta * gains.pos_wn, Ki=Ki,
        KR=J * gains.att_wn ** 2, Kw=J * 2 * gains.att_zeta * gains.att_wn, KRi=KRi,
        Kjp=Ij * gains.joint_wn ** 2, Kjd=Ij * 2 * gains.joint_zeta * gains.joint_wn, Kji=Kji,
        ip_max=0.3 * G / Ki, iR_max=vm.desc.body_torque_max / np.diag(KRi),
        ij_max=vm.eta_effort / Kji if k else np.zeros(0))


def run_verify(mcap_path: Path, out_json: Path | None, *, mission=None, feedforward: str | None = None,
               plant: Path | None = None, mass_scale: float = 1.0, inertia_scale: float = 1.0,
               progress: Callable[[float], None] | None = None, gains: Gains = Gains()) -> VerifyOutcome:
    """Co-simulate the plan in `mcap_path` and write verify.json (atomically) to `out_json`."""
    from ..export import read_mcap
    from ..plant.cache import ensure_fmu
    from .cosim import InitialState, PlantSim
    from ..vehicle.types import G
    from ..vehicle.model import VehicleModel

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
    # a user-named plant is loaded as named (its digest is reported); a cached one only when its
    # bytes are the ones amplan recorded building (PlantSim checks the bytes it loads)
    built = None if plant is not None else ensure_fmu(desc, cache_dir)
    fmu_path, fmu_sha256 = (Path(plant), None) if built is None else (built.path, built.sha256)
    k, nrot = vm.k, vm.desc.n_rotors
    N = rec.n_samples
    rate = rec.rate_hz
    dt = 1.0 / CONTROL_HZ
    t_end = float(rec.t[-1])
    n_steps = int(math.ceil(t_end / dt - 1e-9))

    m_t = vm.m_t
    J, Kp, Kv, Ki, KR, Kw, KRi, Kjp, Kjd, Kji, ip_max, iR_max, ij_max = \
        controller_gains(vm, rec, gains)
    Dp = vm.allocation_pinv
    fmax = vm.f_max

    if rec.rotor_thrust is not None:
        f0 = rec.rotor_thrust[0]
    else:
        from ..dynamics.flatness import hover_inputs

        f0 = hover_inputs(vm, rec.joint_position[0]).rotor_thrust[0]
    init = InitialState(p=rec.base_position[0], quat=rec.base_quat[0], v=rec.base_velocity[0],
                        omega=rec.body_rates[0], eta=rec.joint_position[0],
                        deta=rec.joint_velocity[0], rotor_thrust=np.clip(f0, 0, fmax))
    params = _scaled_parameters(desc, mass_scale, inertia_scale)
    Rd_all = quat_to_matrix(rec.base_quat)
    yaw_all = np.arctan2(Rd_all[:, 1, 0], Rd_all[:, 0, 0])

    base_err = np.zeros((N, 3))
    tool_err = np.zeros((N, 3))
    sat = np.zeros(N, dtype=bool)
    sat_time = 0.0
    e3 = np.array([0.0, 0.0, 1.0])
    wall0 = time.perf_counter()
    try:
        sim = PlantSim(fmu_path, initial_state=init, parameters=params, sha256=fmu_sha256)
    except AmplanError:
        raise
    n_settle = int(round(gains.settle_s / dt))
    # The loop works on Python floats, not on small numpy arrays: a numpy call on a 3-vector costs
    # ~1 µs, a float operation ~20 ns. It evaluates the expressions of the vector form (kept in
    # the comments) element by element, in the same order; only the 3-term sums of products may
    # round differently from numpy's BLAS kernels (which use FMA, and differ between CPUs),
    # which changes tracking errors by ~1e-14 relative (tests/test_verify_speed.py keeps the
    # vector form as the oracle). Setpoints per MCAP sample for this feedforward mode, as lists
    # (the loop only indexes them):
    full, none = ff == "full", ff == "none"
    P_d = rec.base_position.tolist()
    V_d = (np.zeros_like(rec.base_velocity) if none else rec.base_velocity).tolist()
    F_ff = (rec.thrust[:, None] * Rd_all[:, :, 2] if full else np.tile(m_t * G * e3, (N, 1))).tolist()
    W_d = rec.body_rates.tolist() if full else None       # None: w_d = 0
    Tau_ff = rec.torque.tolist() if full else None        # None: τ_ff = ω × Jω
    Eta_d = rec.joint_position.tolist()
    Deta_d = (np.zeros_like(rec.joint_velocity) if none else rec.joint_velocity).tolist()
    Eff_ff = (rec.joint_effort if full else np.zeros((N, k))).tolist()
    yaws = yaw_all.tolist()
    cos_yaw, sin_yaw = [math.cos(y) for y in yaws], [math.sin(y) for y in yaws]
    t_s = rec.t.tolist()
    P_s, Tool_s = rec.base_position.tolist(), rec.tool_position.tolist()
    # gains as floats: 3×3 matrices row by row, per-rotor and per-joint constants zipped
    (kr00, kr01, kr02), (kr10, kr11, kr12), (kr20, kr21, kr22) = (-KR).tolist()
    (kw00, kw01, kw02), (kw10, kw11, kw12), (kw20, kw21, kw22) = Kw.tolist()
    (ki00, ki01, ki02), (ki10, ki11, ki12), (ki20, ki21, ki22) = KRi.tolist()
    (j00, j01, j02), (j10, j11, j12), (j20, j21, j22) = J.tolist()
    irm0, irm1, irm2 = iR_max.tolist()
    Kp, Kv, Ki, ip_max, m_t = float(Kp), float(Kv), float(Ki), float(ip_max), float(m_t)
    F_min = 0.1 * m_t * G
    rotors = [(tuple(row), f_max) for row, f_max in zip(Dp.tolist(), fmax.tolist())]
    joints = list(zip(Kjp.tolist(), Kjd.tolist(), Kji.tolist(), np.asarray(ij_max).tolist(),
                      np.asarray(vm.eta_effort).tolist()))
    ip0 = ip1 = ip2 = 0.0      # integral states
    iR0 = iR1 = iR2 = 0.0
    ij = [0.0] * k
    with sim:
        # one FMI call each to set the inputs, step and read the outputs the loop needs
        io = sim.fast_io(("p", "quat", "v", "omega", "eta", "deta", "tool_position"))
        o_eta, o_deta = io.slices["eta"].start, io.slices["deta"].start
        o_tool = io.slices["tool_position"].start
        assert io.slices["omega"] == slice(10, 13) and o_eta == 13   # the unpacking below
        o = io.read()
        next_i = 0
        tnow = -n_settle * dt
        prev = (tnow, o[0:3], o[o_tool:o_tool + 3])
        for n in range(-n_settle, n_steps):
            i = max(0, min(int(math.floor(tnow * rate + 1e-9)), N - 1))   # zero-order hold
            px, py, pz, qx, qy, qz, qw, vx, vy, vz, wx, wy, wz = o[:13]
            # R = R(q) (x, y, z, w), columns c0, c1, c2
            r00, r01, r02 = 1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)
            r10, r11, r12 = 2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)
            r20, r21, r22 = 2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)
            # position: ip = clip(ip + ep dt, ±ip_max), F = m_t (−Kp ep − Kv ev − Ki ip) + F_ff
            pd, vd, ff_ = P_d[i], V_d[i], F_ff[i]
            ep0, ep1, ep2 = px - pd[0], py - pd[1], pz - pd[2]
            ev0, ev1, ev2 = vx - vd[0], vy - vd[1], vz - vd[2]
            ip0, ip1, ip2 = ip0 + ep0 * dt, ip1 + ep1 * dt, ip2 + ep2 * dt
            ip0 = -ip_max if ip0 < -ip_max else (ip_max if ip0 > ip_max else ip0)
            ip1 = -ip_max if ip1 < -ip_max else (ip_max if ip1 > ip_max else ip1)
            ip2 = -ip_max if ip2 < -ip_max else (ip_max if ip2 > ip_max else ip2)
            F0 = m_t * (-Kp * ep0 - Kv * ev0 - Ki * ip0) + ff_[0]
            F1 = m_t * (-Kp * ep1 - Kv * ev1 - Ki * ip1) + ff_[1]
            F2 = m_t * (-Kp * ep2 - Kv * ev2 - Ki * ip2) + ff_[2]
            if F2 <= F_min:
                F2 = F_min
            # R_des = [x y z] with z = F/|F| and ZYX yaw ψ: x ∝ y_c × z, y_c = (−sin ψ, cos ψ, 0)
            # (as in the flatness map), y = z × x
            nF = math.sqrt(F0 * F0 + F1 * F1 + F2 * F2)
            z0, z1, z2 = F0 / nF, F1 / nF, F2 / nF
            c, s_ = cos_yaw[i], sin_yaw[i]
            x0, x1, x2 = c * z2, s_ * z2, -s_ * z1 - c * z0
            nx = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
            x0, x1, x2 = x0 / nx, x1 / nx, x2 / nx
            y0, y1, y2 = z1 * x2 - z2 * x1, z2 * x0 - z0 * x2, z0 * x1 - z1 * x0
            f_t = F0 * r02 + F1 * r12 + F2 * r22                     # F · R e3
            # e_R = ½ vee(R_desᵀ R − Rᵀ R_des): (R_desᵀ R)_ij = col_i(R_des) · c_j
            eR0 = 0.5 * ((z0 * r01 + z1 * r11 + z2 * r21) - (y0 * r02 + y1 * r12 + y2 * r22))
            eR1 = 0.5 * ((x0 * r02 + x1 * r12 + x2 * r22) - (z0 * r00 + z1 * r10 + z2 * r20))
            eR2 = 0.5 * ((y0 * r00 + y1 * r10 + y2 * r20) - (x0 * r01 + x1 * r11 + x2 * r21))
            # e_ω = ω − Rᵀ R_des ω_d
            if W_d is not None:
                wd0, wd1, wd2 = W_d[i]
                u0 = x0 * wd0 + y0 * wd1 + z0 * wd2
                u1 = x1 * wd0 + y1 * wd1 + z1 * wd2
                u2 = x2 * wd0 + y2 * wd1 + z2 * wd2
                ew0 = wx - (r00 * u0 + r10 * u1 + r20 * u2)
                ew1 = wy - (r01 * u0 + r11 * u1 + r21 * u2)
                ew2 = wz - (r02 * u0 + r12 * u1 + r22 * u2)
            else:
                ew0, ew1, ew2 = wx, wy, wz
            iR0, iR1, iR2 = iR0 + eR0 * dt, iR1 + eR1 * dt, iR2 + eR2 * dt
            iR0 = -irm0 if iR0 < -irm0 else (irm0 if iR0 > irm0 else iR0)
            iR1 = -irm1 if iR1 < -irm1 else (irm1 if iR1 > irm1 else iR1)
            iR2 = -irm2 if iR2 < -irm2 else (irm2 if iR2 > irm2 else iR2)
            # τ = −K_R e_R − K_ω e_ω − K_Ri i_R + (τ_ff or ω × Jω)
            t0 = ((kr00 * eR0 + kr01 * eR1 + kr02 * eR2) - (kw00 * ew0 + kw01 * ew1 + kw02 * ew2)
                  - (ki00 * iR0 + ki01 * iR1 + ki02 * iR2))
            t1 = ((kr10 * eR0 + kr11 * eR1 + kr12 * eR2) - (kw10 * ew0 + kw11 * ew1 + kw12 * ew2)
                  - (ki10 * iR0 + ki11 * iR1 + ki12 * iR2))
            t2 = ((kr20 * eR0 + kr21 * eR1 + kr22 * eR2) - (kw20 * ew0 + kw21 * ew1 + kw22 * ew2)
                  - (ki20 * iR0 + ki21 * iR1 + ki22 * iR2))
            if Tau_ff is not None:
                tf = Tau_ff[i]
                t0, t1, t2 = t0 + tf[0], t1 + tf[1], t2 + tf[2]
            else:
                b0 = j00 * wx + j01 * wy + j02 * wz
                b1 = j10 * wx + j11 * wy + j12 * wz
                b2 = j20 * wx + j21 * wy + j22 * wz
                t0, t1, t2 = t0 + (wy * b2 - wz * b1), t1 + (wz * b0 - wx * b2), t2 + (wx * b1 - wy * b0)
            # rotors: f = clip(D⁺ [f_t, τ], 0, f_max)
            inputs = []
            saturated = False
            for (d0, d1, d2, d3), f_max in rotors:
                f = d0 * f_t + d1 * t0 + d2 * t1 + d3 * t2
                fc = 0.0 if f < 0.0 else (f_max if f > f_max else f)
                if abs(fc - f) > 1e-9:
                    saturated = True
                inputs.append(fc)
            # joint servos: i = clip(i + e dt, ±i_max), τ_η = clip(Kp e + Kd ė + Ki i + τ_ff, ±τ_max)
            if k:
                ed, edd, eff_ff = Eta_d[i], Deta_d[i], Eff_ff[i]
                for j, (kjp, kjd, kji, ijm, em) in enumerate(joints):
                    ejp = ed[j] - o[o_eta + j]
                    ejv = edd[j] - o[o_deta + j]
                    ij_j = ij[j] + ejp * dt
                    ij_j = -ijm if ij_j < -ijm else (ijm if ij_j > ijm else ij_j)
                    ij[j] = ij_j
                    e = kjp * ejp + kjd * ejv + kji * ij_j + eff_ff[j]
                    inputs.append(-em if e < -em else (em if e > em else e))
            o = io.step(dt, inputs)
            tnow = (n + 1) * dt
            if saturated and tnow > 0:
                sat_time += dt
            p_now, tool_now = o[0:3], o[o_tool:o_tool + 3]
            while next_i < N and t_s[next_i] <= tnow + 1e-12:
                # actual state interpolated linearly between the steps around the sample time
                t0p, p0, tool0 = prev
                a = (t_s[next_i] - t0p) / (tnow - t0p)
                ps, ts = P_s[next_i], Tool_s[next_i]
                base_err[next_i] = [p0[d] + a * (p_now[d] - p0[d]) - ps[d] for d in range(3)]
                tool_err[next_i] = [tool0[d] + a * (tool_now[d] - tool0[d]) - ts[d] for d in range(3)]
                sat[next_i] = saturated
                next_i += 1
            prev = (tnow, p_now, tool_now)
            if progress is not None and n % 250 == 0 and n >= 0:
                progress(tnow / max(t_end, 1e-9))
            if not (abs(ep0) + abs(ep1) + abs(ep2) < 50.0):   # also catches NaN
                raise VerifyError(f"{mcap_path}: the co-simulation diverged at t = {tnow:.2f} s "
                                  f"(base error {math.sqrt(ep0 * ep0 + ep1 * ep1 + ep2 * ep2):.1f} m)")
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
        "plant_sha256": sim.sha256,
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
        from ..atomic import write_text

        write_text(out_json, json.dumps(report, indent=2) + "\n")
    tracking = Tracking(rec.t, base_err, tool_err, rec.segment, sat)
    return VerifyOutcome(not failed, report, tracking,
                         "; ".join(failed) if failed else "within tolerance")
