"""amplan verify: fly a plan.mcap in closed loop against the plant FMU and measure tracking.

The plan is read back from the MCAP file (not from memory), and what is flown is what PX4 is
sent (setpoints.py: the PX4 setpoints converted back to ENU, the joint setpoints, the
feedforward topics; all checked against the plan's own copies first). A flight stack is
emulated: setpoints are consumed at their MCAP times with a zero-order hold (as PX4 does with
offboard setpoints), the whole file, lead-in and tail included; a geometric SE(3) tracking controller on the base (Lee, Leok & McClamroch 2010) and
joint servos run at 250 Hz; the rotor allocation is f = D⁺[f_t, τ_b], or where that leaves
[0, f_max] the one within the limits the planner's exact test finds (vehicle.allocation), else
that of the wrench with its yaw torque reduced until it is realizable (as PX4 desaturates); the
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
ω_n³/20; joints ω_n = 25 rad/s, ζ = 1, integral ω_n³/20. Before the file's first sample the
vehicle hovers at the start setpoint for 6 s (a settled hover, integrators converged — this
matters for a mismatched plant); errors are recorded from the first sample on. Integral terms are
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
from .types import Tracking, VerifyError, VerifyOutcome

log = logging.getLogger(__name__)
SCHEMA = "amplan.verify/1"
CONTROL_HZ = 250.0
FEEDFORWARD = ("none", "velocity", "full")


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
                found = [m for m in load_missions(f) if m.name == rec.mission_name]
                # the file the plan names is a path on this machine, from an untrusted file:
                # its tolerances count only when it is the very file that was planned
                if found and found[0].sha256 == rec.metadata.get("mission_sha256"):
                    v = found[0].verify
                elif found:
                    log.warning("%s changed since planning; verifying with the default "
                                "tolerances", f)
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


@dataclass(frozen=True, eq=False)
class _Flight:
    """What a verification flies: the plan read back, its vehicle, tolerances and mode."""

    path: Path
    rec: object          # export.PlanRecording
    desc: object         # VehicleDescription
    vm: object           # VehicleModel
    cache_dir: Path | None
    tol: dict
    ff: str


def run_verify(mcap_path: Path, out_json: Path | None, *, mission=None, feedforward: str | None = None,
               plant: Path | None = None, mass_scale: float = 1.0, inertia_scale: float = 1.0,
               progress: Callable[[float], None] | None = None, gains: Gains = Gains()) -> VerifyOutcome:
    """Co-simulate the plan in `mcap_path` and write verify.json (atomically) to `out_json`.

    Flies what PX4 is sent (setpoints.py; SetpointError, exit 1, when the file's setpoints are
    not finite or not the plan), the whole file: lead-in, mission, tail."""
    from .setpoints import flown_setpoints

    identity = plan_identity(mcap_path)   # before reading: never names a file read later
    flight = _load(Path(mcap_path), mission, feedforward)
    sp = flown_setpoints(flight.rec)
    fmu_path, sim = _build_plant(flight, plant, mass_scale, inertia_scale)
    ctl = _Controller(flight, sp, controller_gains(flight.vm, flight.rec, gains))
    wall0 = time.perf_counter()
    with sim:
        loop = _Loop(sim, ctl, flight.rec)
        _settle(loop, int(round(gains.settle_s / loop.dt)))
        _fly(loop, progress)
    wall = time.perf_counter() - wall0
    measured = _measure(flight.rec, loop)
    report = _report(flight, measured, (fmu_path, sim.sha256), sp, loop, wall, mass_scale,
                     inertia_scale)
    report.update(identity)
    if out_json is not None:
        from ..atomic import write_text

        write_text(out_json, json.dumps(report, indent=2) + "\n")
    failed = report["failures"]
    tracking = Tracking(flight.rec.t, loop.base_err, loop.tool_err, flight.rec.segment, loop.sat,
                        flight.rec.in_mission)
    return VerifyOutcome(not failed, report, tracking,
                         "; ".join(failed) if failed else "within tolerance")


def _load(mcap_path: Path, mission, feedforward: str | None) -> _Flight:
    """The plan read back from the file; the vehicle the user named (through the mission) when
    there is one, else the MCAP's. Only a user-named vehicle file decides where a cached FMU is
    loaded from: for a vehicle taken from the MCAP the cache is ./plants/build (amplan's own),
    never a folder the file points to."""
    from ..export import read_mcap
    from ..vehicle.model import VehicleModel

    rec = read_mcap(mcap_path)
    if mission is not None and mission.vehicle.sha256 == rec.metadata.get("vehicle_sha256"):
        desc, cache_dir = mission.vehicle, None
    else:
        desc, cache_dir = _load_vehicle(rec), Path("plants") / "build"
    tol = _tolerances(rec, mission)
    ff = feedforward or tol["feedforward"]
    tol.pop("feedforward", None)
    if ff not in FEEDFORWARD:
        raise InputError(f"--feedforward: expected one of {list(FEEDFORWARD)}, found {ff!r}")
    if ff == "full" and not rec.has_feedforward:
        log.info("%s carries no feedforward (kinematic plan): flying it with velocity feedforward",
                 mcap_path)
        ff = "velocity"
    return _Flight(mcap_path, rec, desc, VehicleModel(desc), cache_dir, tol, ff)


def _build_plant(flight: _Flight, plant: Path | None, mass_scale: float, inertia_scale: float):
    """(FMU path, PlantSim) of the vehicle, started at the file's first sample: hover at the
    start pose, rotors at the plan's (else the hover) thrusts."""
    from ..plant.cache import ensure_fmu
    from .cosim import InitialState, PlantSim

    rec, vm = flight.rec, flight.vm
    # a user-named plant is loaded as named (its digest is reported); a cached one only when its
    # bytes are the ones amplan recorded building (PlantSim checks the bytes it loads)
    built = None if plant is not None else ensure_fmu(flight.desc, flight.cache_dir)
    fmu_path, fmu_sha256 = (Path(plant), None) if built is None else (built.path, built.sha256)
    if rec.rotor_thrust is not None:
        f0 = rec.rotor_thrust[0]
    else:
        from ..dynamics.flatness import hover_inputs

        f0 = hover_inputs(vm, rec.joint_position[0]).rotor_thrust[0]
    init = InitialState(p=rec.base_position[0], quat=rec.base_quat[0], v=rec.base_velocity[0],
                        omega=rec.body_rates[0], eta=rec.joint_position[0],
                        deta=rec.joint_velocity[0], rotor_thrust=np.clip(f0, 0, vm.f_max))
    params = _scaled_parameters(flight.desc, mass_scale, inertia_scale)
    return fmu_path, PlantSim(fmu_path, initial_state=init, parameters=params, sha256=fmu_sha256)


class _Controller:
    """The emulated flight stack at CONTROL_HZ: geometric SE(3) control of the base, rotor
    allocation with saturation, joint servos (module docstring), on the setpoints of sample i.

    It works on Python floats, not on small numpy arrays: a numpy call on a 3-vector costs
    ~1 µs, a float operation ~20 ns. It evaluates the expressions of the vector form (kept in
    the comments) element by element, in the same order; only the 3-term sums of products may
    round differently from numpy's BLAS kernels (which use FMA, and differ between CPUs), which
    changes tracking errors by ~1e-14 relative (tests/test_verify_speed.py keeps the vector form
    as the oracle)."""

    def __init__(self, flight: _Flight, sp, g: ControllerGains):
        from ..vehicle.types import G

        vm, ff, N, k = flight.vm, flight.ff, sp.t.shape[0], flight.vm.k
        full, none = ff == "full", ff == "none"
        e3 = np.array([0.0, 0.0, 1.0])
        m_t = float(vm.m_t)
        # setpoints per file sample for this feedforward mode, as lists (the loop indexes them)
        self.P_d = sp.position.tolist()
        self.V_d = (np.zeros_like(sp.velocity) if none else sp.velocity).tolist()
        self.F_ff = (sp.thrust[:, None] * sp.attitude[:, :, 2] if full
                     else np.tile(m_t * G * e3, (N, 1))).tolist()
        self.W_d = sp.body_rates.tolist() if full else None      # None: w_d = 0
        self.Tau_ff = sp.torque.tolist() if full else None       # None: τ_ff = ω × Jω
        self.Eta_d = sp.joint_position.tolist()
        self.Deta_d = (np.zeros_like(sp.joint_velocity) if none else sp.joint_velocity).tolist()
        self.Eff_ff = (sp.joint_effort if full else np.zeros((N, k))).tolist()
        self.cos_yaw = np.cos(sp.yaw).tolist()
        self.sin_yaw = np.sin(sp.yaw).tolist()
        # gains as floats: 3×3 matrices row by row, per-rotor and per-joint constants zipped
        self.KR = (-g.KR).tolist()
        self.Kw, self.KRi, self.J = g.Kw.tolist(), g.KRi.tolist(), g.J.tolist()
        self.iR_max = g.iR_max.tolist()
        self.Kp, self.Kv, self.Ki = float(g.Kp), float(g.Kv), float(g.Ki)
        self.ip_max, self.m_t, self.F_min = float(g.ip_max), m_t, 0.1 * m_t * G
        self.rotors = [(tuple(row), f_max) for row, f_max in
                       zip(vm.allocation_pinv.tolist(), vm.f_max.tolist())]
        self.alloc = vm.alloc
        self.joints = list(zip(g.Kjp.tolist(), g.Kjd.tolist(), g.Kji.tolist(),
                               np.asarray(g.ij_max).tolist(), np.asarray(vm.eta_effort_lo).tolist(),
                               np.asarray(vm.eta_effort_hi).tolist()))
        self.k = k
        self.ip = [0.0, 0.0, 0.0]   # integral states
        self.iR = [0.0, 0.0, 0.0]
        self.ij = [0.0] * k
        self.ep = (0.0, 0.0, 0.0)   # the last position error (divergence check)

    def command(self, i: int, o: list, dt: float) -> tuple[list, bool]:
        """FMU inputs (rotor thrusts, joint efforts) for sample i's setpoints and outputs o;
        whether a rotor saturated."""
        F0, F1, F2 = self.position(i, o, dt)
        f_t, t0, t1, t2 = self.attitude(i, o, dt, F0, F1, F2)
        inputs, saturated = self.allocate(f_t, t0, t1, t2)
        if self.k:
            self.servo(i, o, dt, inputs)
        return inputs, saturated

    def position(self, i: int, o: list, dt: float) -> tuple[float, float, float]:
        """ip = clip(ip + ep dt, ±ip_max), F = m_t (−Kp ep − Kv ev − Ki ip) + F_ff."""
        px, py, pz = o[0], o[1], o[2]
        vx, vy, vz = o[7], o[8], o[9]
        pd, vd, ff_ = self.P_d[i], self.V_d[i], self.F_ff[i]
        ep0, ep1, ep2 = px - pd[0], py - pd[1], pz - pd[2]
        ev0, ev1, ev2 = vx - vd[0], vy - vd[1], vz - vd[2]
        ip_max, Kp, Kv, Ki, m_t = self.ip_max, self.Kp, self.Kv, self.Ki, self.m_t
        ip0, ip1, ip2 = self.ip
        ip0, ip1, ip2 = ip0 + ep0 * dt, ip1 + ep1 * dt, ip2 + ep2 * dt
        ip0 = -ip_max if ip0 < -ip_max else (ip_max if ip0 > ip_max else ip0)
        ip1 = -ip_max if ip1 < -ip_max else (ip_max if ip1 > ip_max else ip1)
        ip2 = -ip_max if ip2 < -ip_max else (ip_max if ip2 > ip_max else ip2)
        self.ip = [ip0, ip1, ip2]
        self.ep = (ep0, ep1, ep2)
        F0 = m_t * (-Kp * ep0 - Kv * ev0 - Ki * ip0) + ff_[0]
        F1 = m_t * (-Kp * ep1 - Kv * ev1 - Ki * ip1) + ff_[1]
        F2 = m_t * (-Kp * ep2 - Kv * ev2 - Ki * ip2) + ff_[2]
        return F0, F1, (self.F_min if F2 <= self.F_min else F2)

    def attitude(self, i: int, o: list, dt: float, F0: float, F1: float, F2: float):
        """R_des from F and the yaw; f_t = F·R e3; τ = −K_R e_R − K_ω e_ω − K_Ri i_R + τ_ff."""
        qx, qy, qz, qw, wx, wy, wz = o[3], o[4], o[5], o[6], o[10], o[11], o[12]
        # R = R(q) (x, y, z, w), columns c0, c1, c2
        r00, r01, r02 = 1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)
        r10, r11, r12 = 2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)
        r20, r21, r22 = 2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)
        # R_des = [x y z] with z = F/|F| and ZYX yaw ψ: x ∝ y_c × z, y_c = (−sin ψ, cos ψ, 0)
        # (as in the flatness map), y = z × x
        nF = math.sqrt(F0 * F0 + F1 * F1 + F2 * F2)
        z0, z1, z2 = F0 / nF, F1 / nF, F2 / nF
        c, s_ = self.cos_yaw[i], self.sin_yaw[i]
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
        if self.W_d is not None:
            wd0, wd1, wd2 = self.W_d[i]
            u0 = x0 * wd0 + y0 * wd1 + z0 * wd2
            u1 = x1 * wd0 + y1 * wd1 + z1 * wd2
            u2 = x2 * wd0 + y2 * wd1 + z2 * wd2
            ew = (wx - (r00 * u0 + r10 * u1 + r20 * u2), wy - (r01 * u0 + r11 * u1 + r21 * u2),
                  wz - (r02 * u0 + r12 * u1 + r22 * u2))
        else:
            ew = (wx, wy, wz)
        t0, t1, t2 = self.torque(i, dt, (eR0, eR1, eR2), ew, (wx, wy, wz))
        return f_t, t0, t1, t2

    def torque(self, i: int, dt: float, eR, ew, w) -> tuple[float, float, float]:
        """i_R = clip(i_R + e_R dt, ±i_R,max); τ = −K_R e_R − K_ω e_ω − K_Ri i_R + (τ_ff or
        ω × Jω)."""
        iR = self.iR
        out = []
        for r in range(3):
            v = iR[r] + eR[r] * dt
            m = self.iR_max[r]
            iR[r] = -m if v < -m else (m if v > m else v)
        for r in range(3):
            kr, kw, ki = self.KR[r], self.Kw[r], self.KRi[r]
            out.append((kr[0] * eR[0] + kr[1] * eR[1] + kr[2] * eR[2])
                       - (kw[0] * ew[0] + kw[1] * ew[1] + kw[2] * ew[2])
                       - (ki[0] * iR[0] + ki[1] * iR[1] + ki[2] * iR[2]))
        t0, t1, t2 = out
        if self.Tau_ff is not None:
            tf = self.Tau_ff[i]
            return t0 + tf[0], t1 + tf[1], t2 + tf[2]
        wx, wy, wz = w
        J = self.J
        b0 = J[0][0] * wx + J[0][1] * wy + J[0][2] * wz
        b1 = J[1][0] * wx + J[1][1] * wy + J[1][2] * wz
        b2 = J[2][0] * wx + J[2][1] * wy + J[2][2] * wz
        return t0 + (wy * b2 - wz * b1), t1 + (wz * b0 - wx * b2), t2 + (wx * b1 - wy * b0)

    def allocate(self, f_t: float, t0: float, t1: float, t2: float) -> tuple[list, bool]:
        """Rotor thrusts f = D⁺ [f_t, τ] when that is within [0, f_max]; else the allocation
        the planner's exact test finds (vehicle.allocation: with more than four rotors another
        one may be within the limits), or, for a wrench no allocation gives, that of the wrench
        with its yaw torque reduced until one does (Allocation.allocate_saturated); whether
        it saturated."""
        inputs = []
        out = False
        for (d0, d1, d2, d3), f_max in self.rotors:
            f = d0 * f_t + d1 * t0 + d2 * t1 + d3 * t2
            out = out or f < -1e-9 or f > f_max + 1e-9
            inputs.append(f)
        if not out:
            return inputs, False
        f, saturated = self.alloc.allocate_saturated([f_t, t0, t1, t2])
        return f.tolist(), saturated

    def servo(self, i: int, o: list, dt: float, inputs: list) -> None:
        """Joint servos: i = clip(i + e dt, ±i_max), τ_η = clip(Kp e + Kd ė + Ki i + τ_ff,
        [τ_min, τ_max]) (the joint's effort range), appended to inputs."""
        ed, edd, eff_ff = self.Eta_d[i], self.Deta_d[i], self.Eff_ff[i]
        o_eta, o_deta, ij = 13, 13 + self.k, self.ij
        for j, (kjp, kjd, kji, ijm, elo, ehi) in enumerate(self.joints):
            ejp = ed[j] - o[o_eta + j]
            ejv = edd[j] - o[o_deta + j]
            ij_j = ij[j] + ejp * dt
            ij_j = -ijm if ij_j < -ijm else (ijm if ij_j > ijm else ij_j)
            ij[j] = ij_j
            e = kjp * ejp + kjd * ejv + kji * ij_j + eff_ff[j]
            inputs.append(elo if e < elo else (ehi if e > ehi else e))


class _Loop:
    """The co-simulation: the controller and the FMU stepped together at CONTROL_HZ from the
    file's first sample (time t0, mission time), and the tracking errors sampled at the file's
    sample times (the actual state interpolated linearly between the two steps around each)."""

    def __init__(self, sim, ctl: _Controller, rec):
        self.ctl, self.rec = ctl, rec
        self.dt = dt = 1.0 / CONTROL_HZ
        # one FMI call each to set the inputs, step and read the outputs the loop needs
        self.io = io = sim.fast_io(("p", "quat", "v", "omega", "eta", "deta", "tool_position"))
        assert io.slices["omega"] == slice(10, 13) and io.slices["eta"].start == 13
        assert io.slices["deta"].start == 13 + ctl.k   # the unpacking in _Controller
        self.o_tool = io.slices["tool_position"].start
        self.o = io.read()
        self.t_s = rec.t.tolist()
        self.t0 = t0 = float(rec.t[0])
        self.n_steps = int(math.ceil((float(rec.t[-1]) - t0) / dt - 1e-9))
        N = rec.n_samples
        self.base_err, self.tool_err = np.zeros((N, 3)), np.zeros((N, 3))
        self.sat = np.zeros(N, dtype=bool)
        self.sat_time = 0.0
        self.settle_s = 0.0
        self.next_i = 0
        self.prev = (t0, self.o[0:3], self.o[self.o_tool:self.o_tool + 3])
        self.P_s, self.Tool_s = rec.base_position.tolist(), rec.tool_position.tolist()

    def step(self, n: int, i: int) -> None:
        """Control step n (time t0 + n·dt → t0 + (n + 1)·dt) on sample i's setpoints."""
        o = self.o
        inputs, saturated = self.ctl.command(i, o, self.dt)
        self.o = o = self.io.step(self.dt, inputs)
        tnow = self.t0 + (n + 1) * self.dt
        if saturated and n >= 0:
            self.sat_time += self.dt
        p_now, tool_now = o[0:3], o[self.o_tool:self.o_tool + 3]
        t_s, N = self.t_s, len(self.t_s)
        while self.next_i < N and t_s[self.next_i] <= tnow + 1e-12:
            j = self.next_i
            t0p, p0, tool0 = self.prev
            a = (t_s[j] - t0p) / (tnow - t0p)
            ps, ts = self.P_s[j], self.Tool_s[j]
            self.base_err[j] = [p0[d] + a * (p_now[d] - p0[d]) - ps[d] for d in range(3)]
            self.tool_err[j] = [tool0[d] + a * (tool_now[d] - tool0[d]) - ts[d] for d in range(3)]
            self.sat[j] = saturated
            self.next_i += 1
        self.prev = (tnow, p_now, tool_now)
        ep0, ep1, ep2 = self.ctl.ep
        if not (abs(ep0) + abs(ep1) + abs(ep2) < 50.0):   # also catches NaN
            raise VerifyError(f"{self.rec.path}: the co-simulation diverged at t = {tnow:.2f} s "
                              f"(base error {math.sqrt(ep0 * ep0 + ep1 * ep1 + ep2 * ep2):.1f} m)")


def _settle(loop: _Loop, n_settle: int) -> None:
    """Hover on the first setpoint for n_settle steps before the file starts (a settled hover,
    integrators converged: this matters for a mismatched plant); errors are recorded from the
    file's first sample on."""
    loop.settle_s = n_settle * loop.dt
    loop.prev = (loop.t0 - loop.settle_s,) + loop.prev[1:]
    for n in range(-n_settle, 0):        # steps n < 0 end at t0 + (n + 1)·dt ≤ t0
        loop.step(n, 0)


def _fly(loop: _Loop, progress: Callable[[float], None] | None) -> None:
    """Every control step of the file, lead-in to tail, on the setpoints in force (zero-order
    hold: the last sample at or before the step's time, as PX4 holds offboard setpoints)."""
    t = loop.rec.t
    steps = loop.t0 + np.arange(loop.n_steps) * loop.dt
    held = np.clip(np.searchsorted(t, steps + 1e-9, side="right") - 1, 0, t.shape[0] - 1).tolist()
    span = max(float(t[-1]) - loop.t0, 1e-9)
    for n in range(loop.n_steps):
        loop.step(n, held[n])
        if progress is not None and n % 250 == 0:
            progress((n + 1) * loop.dt / span)


def _measure(rec, loop: _Loop) -> dict:
    """RMS errors over the mission's own samples, maxima over the whole file, the final tool
    error at the mission's last sample, per-segment errors."""
    mission = rec.in_mission
    tool_rms, _ = _stats(loop.tool_err[mission])
    base_rms, _ = _stats(loop.base_err[mission])
    _, tool_max = _stats(loop.tool_err)
    _, base_max = _stats(loop.base_err)
    last = int(np.flatnonzero(mission)[-1]) if mission.any() else rec.n_samples - 1
    segs = []
    for row in rec.segments:
        sel = (rec.segment == row.index) & mission
        tr, tm = _stats(loop.tool_err[sel])
        br, bm = _stats(loop.base_err[sel])
        segs.append({"index": int(row.index), "name": row.name, "tool_rms_m": round(tr, 6),
                     "tool_max_m": round(tm, 6), "base_rms_m": round(br, 6), "base_max_m": round(bm, 6)})
    frames = {}
    for phase in ("lead_in", "tail"):
        sel = rec.phase == phase
        frames[phase] = {"tool_max_m": round(_stats(loop.tool_err[sel])[1], 6),
                         "base_max_m": round(_stats(loop.base_err[sel])[1], 6)}
    return {"tool_rms_m": tool_rms, "tool_max_m": tool_max, "base_rms_m": base_rms,
            "base_max_m": base_max, "final_tool_error_m": float(np.linalg.norm(loop.tool_err[last])),
            "segments": segs, "frames": frames}


def _report(flight: _Flight, m: dict, plant: tuple, sp, loop: _Loop, wall: float,
            mass_scale: float, inertia_scale: float) -> dict:
    """verify.json (schema amplan.verify/1). plant: the FMU's path and sha256."""
    rec, tol = flight.rec, flight.tol
    fmu_path, fmu_sha256 = plant
    checks = {k_: m[k_] for k_ in ("tool_rms_m", "tool_max_m", "base_rms_m", "base_max_m",
                                   "final_tool_error_m")}
    failed = [f"{k_} {v:.4f} m > {tol[k_]:.4f} m" for k_, v in checks.items() if v > tol[k_]]
    mission = rec.t[rec.in_mission]
    t_end = float(mission[-1]) if mission.size else float(rec.t[-1])
    flown_s = float(rec.t[-1] - rec.t[0]) + loop.settle_s
    return {
        "schema": SCHEMA, "passed": not failed, "feedforward": flight.ff, "plant": str(fmu_path),
        "plant_sha256": fmu_sha256,
        "mission": rec.mission_name, "planner": rec.metadata.get("planner", ""),
        **{k_: round(v, 6) for k_, v in checks.items()},
        "rotor_saturation_s": round(loop.sat_time, 4),
        "realtime_factor": round(flown_s / wall, 1) if wall > 0 else None,
        "duration_s": round(t_end, 4), "mass_scale": mass_scale, "inertia_scale": inertia_scale,
        "control_rate_hz": CONTROL_HZ, "setpoint_rate_hz": rec.rate_hz,
        "tolerances": {k_: float(v) for k_, v in tol.items()},
        "failures": failed, "segments": m["segments"],
        "flown_topics": list(sp.flown),
        "file": {"samples": rec.n_samples, "lead_in_s": round(rec.lead_in_s, 4),
                 "tail_s": round(rec.tail_s, 4),
                 "duration_s": round(float(rec.t[-1] - rec.t[0]), 4), **m["frames"]},
    }


def plan_identity(mcap_path: Path) -> dict:
    """verify.json's name for the plan it belongs to: {"plan_sha256": sha256 of plan.mcap}."""
    from ..atomic import file_sha256

    try:
        return {"plan_sha256": file_sha256(mcap_path)}
    except OSError:   # unreadable: reading the plan reports it
        return {"plan_sha256": None}
