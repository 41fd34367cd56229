"""The fast co-simulation loop of amplan verify (plain-float controller, PlantSim.fast_io).

Oracle: the vector form of the controller (small numpy arrays, PlantSim.step + read_outputs), as
run_verify flew it before the loop was rewritten on floats, kept here verbatim. Both must give the
same tracking errors up to the last bits of a dot product (≤ 1e-9 relative), in every feedforward
mode, with a mismatched plant and for a vehicle without joints. No timing is asserted.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from amplan.errors import PlantError
from amplan.export import read_mcap
from amplan.plant import ensure_fmu
from amplan.verify.cosim import InitialState, PlantSim
from amplan.vehicle.model import VehicleModel
from amplan.verify.run import (CONTROL_HZ, Gains, _scaled_parameters, controller_gains,
                               run_verify)

from conftest import ROOT, plan_to_mcap, short_move_mission

ARM = short_move_mission("arm_move", 0.5)

BOOM = f"""\
name: boom_move
plant: {ROOT / 'plants/quad_boom.yaml'}
rate_hz: 20
start:
  base_position: [0.0, 0.0, 1.5]
  yaw: 0.0
waypoints:
  - name: ahead
    position: [1.5, -0.4, 1.6]
    rpy: [0.0, 0.3, 0.8]
    hold_s: 0.5
"""


def _quat_to_R(q):
    """Rotation matrix of a unit quaternion (x, y, z, w), written out here for the old loop."""
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@pytest.fixture(scope="module")
def plans(tmp_path_factory):
    d = tmp_path_factory.mktemp("verify_speed")
    return {key: plan_to_mcap(d, key, text) for key, text in (("arm", ARM), ("boom", BOOM))}


# ------------------------------------------------------------------ the vector form (reference)

def _vee(S):
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


def _cross3(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _R_from_z_yaw(z, psi):
    c, s_ = math.cos(psi), math.sin(psi)
    z0, z1, z2 = float(z[0]), float(z[1]), float(z[2])
    x0, x1, x2 = c * z2, s_ * z2, -s_ * z1 - c * z0
    n = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    x0, x1, x2 = x0 / n, x1 / n, x2 / n
    y0, y1, y2 = z1 * x2 - z2 * x1, z2 * x0 - z0 * x2, z0 * x1 - z1 * x0
    return np.array([[x0, y0, z0], [x1, y1, z1], [x2, y2, z2]])


def reference_errors(mission, mcap: Path, ff: str, mass_scale=1.0, inertia_scale=1.0,
                     gains: Gains = Gains()):
    """(base_err, tool_err, saturated, saturation_s) of run_verify's former numpy loop."""
    from amplan.vehicle.types import G

    rec = read_mcap(mcap)
    desc = mission.vehicle
    vm = VehicleModel(desc)
    fmu_path = ensure_fmu(desc).path
    k = vm.k
    N, rate, dt = rec.n_samples, rec.rate_hz, 1.0 / CONTROL_HZ
    t0 = float(rec.t[0])   # the file's first sample: the lead-in's, mission time < 0
    n_steps = int(math.ceil((float(rec.t[-1]) - t0) / dt - 1e-9))
    m_t = vm.m_t
    J, Kp, Kv, Ki, KR, Kw, KRi, Kjp, Kjd, Kji, ip_max, iR_max, ij_max = \
        controller_gains(vm, rec, gains)   # shared: the setup, not the loop under test
    Dp, fmax = vm.allocation_pinv, vm.f_max
    init = InitialState(p=rec.base_position[0], quat=rec.base_quat[0], v=rec.base_velocity[0],
                        omega=rec.body_rates[0], eta=rec.joint_position[0],
                        deta=rec.joint_velocity[0], rotor_thrust=np.clip(rec.rotor_thrust[0], 0, fmax))
    params = _scaled_parameters(desc, mass_scale, inertia_scale)
    Rd_all = np.array([_quat_to_R(q) for q in rec.base_quat])
    # flown: what PX4 is sent (NED float32 → ENU), joints and feedforward from /amplan/*
    yaw_all = np.pi / 2 - rec.px4_yaw.astype(float)
    base_err, tool_err = np.zeros((N, 3)), np.zeros((N, 3))
    sat = np.zeros(N, dtype=bool)
    sat_time = 0.0
    ip, iR, ij = np.zeros(3), np.zeros(3), np.zeros(k)
    e3 = np.array([0.0, 0.0, 1.0])
    n_settle = int(round(gains.settle_s / dt))
    full, none = ff == "full", ff == "none"
    p_d = rec.px4_position.astype(float)[:, [1, 0, 2]] * [1, 1, -1]
    v_px4 = rec.px4_velocity.astype(float)[:, [1, 0, 2]] * [1, 1, -1]
    v_d = np.zeros_like(v_px4) if none else v_px4
    F_ff = rec.thrust[:, None] * Rd_all[:, :, 2] if full else np.tile(m_t * G * e3, (N, 1))
    w_d = rec.body_rates if full else np.zeros((N, 3))
    tau_ff = rec.torque if full else None
    eta_d = rec.joint_position
    deta_d = np.zeros_like(rec.joint_velocity) if none else rec.joint_velocity
    eff_ff = rec.joint_effort if full else np.zeros((N, k))
    eff_max = vm.eta_effort
    with PlantSim(fmu_path, initial_state=init, parameters=params) as sim:
        sl = sim.output_slices

        class _S:
            def __init__(self, o):
                self.p, self.v, self.omega = o[sl["p"]].copy(), o[sl["v"]].copy(), o[sl["omega"]].copy()
                self.eta, self.deta = o[sl["eta"]].copy(), o[sl["deta"]].copy()
                self.tool_position = o[sl["tool_position"]].copy()
                self.R = _quat_to_R(o[sl["quat"]])

        s = _S(sim.read_outputs())
        next_i = 0
        tnow = t0 - n_settle * dt
        prev = (tnow, s.p, s.tool_position)
        for n in range(-n_settle, n_steps):
            i = max(0, min(int(math.floor((tnow - t0) * rate + 1e-9)), N - 1))
            R, w = s.R, s.omega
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
            wrench = np.concatenate([[f_t], tau])
            cmd = Dp @ wrench
            # within the limits D⁺w; else the allocation of the exact test, the yaw giving way
            # first (vehicle.allocation, tested in tests/test_allocation.py)
            if np.all((cmd >= -1e-9) & (cmd <= fmax + 1e-9)):
                clipped, saturated = cmd, False
            else:
                clipped, saturated = vm.alloc.allocate_saturated(wrench)
            if k:
                ejp = eta_d[i] - s.eta
                ejv = deta_d[i] - s.deta
                ij = np.minimum(np.maximum(ij + ejp * dt, -ij_max), ij_max)
                eff = Kjp * ejp + Kjd * ejv + Kji * ij + eff_ff[i]
                eff = np.minimum(np.maximum(eff, -eff_max), eff_max)
            else:
                eff = np.zeros(0)
            sim.step(dt, clipped, eff)
            tnow = t0 + (n + 1) * dt
            s = _S(sim.read_outputs())
            if saturated and tnow > t0 + 1e-12:
                sat_time += dt
            while next_i < N and rec.t[next_i] <= tnow + 1e-12:
                t0p, p0, tool0 = prev
                a = (rec.t[next_i] - t0p) / (tnow - t0p)
                base_err[next_i] = p0 + a * (s.p - p0) - rec.base_position[next_i]
                tool_err[next_i] = tool0 + a * (s.tool_position - tool0) - rec.tool_position[next_i]
                sat[next_i] = saturated
                next_i += 1
            prev = (tnow, s.p, s.tool_position)
    return base_err, tool_err, sat, sat_time


def _close(a, b, rel=1e-9):
    scale = max(float(np.max(np.abs(a))), 1e-12)
    return float(np.max(np.abs(a - b))) <= rel * scale


# ------------------------------------------------------------------ float loop == vector form

@pytest.mark.parametrize("key, ff, mass_scale, inertia_scale", [
    ("arm", "full", 1.0, 1.0), ("arm", "velocity", 1.0, 1.0), ("arm", "none", 1.0, 1.0),
    ("arm", "full", 1.2, 0.8), ("boom", "full", 1.0, 1.0), ("boom", "none", 1.1, 1.3),
])
def test_float_loop_matches_the_vector_form(plans, key, ff, mass_scale, inertia_scale):
    m, mcap = plans[key]
    vo = run_verify(mcap, None, mission=m, feedforward=ff, mass_scale=mass_scale,
                    inertia_scale=inertia_scale)
    base, tool, sat, sat_s = reference_errors(m, mcap, ff, mass_scale, inertia_scale)
    tr = vo.tracking
    assert _close(tool, tr.tool_error) and _close(base, tr.base_error)
    assert np.array_equal(sat, tr.rotor_saturated)
    assert vo.report["rotor_saturation_s"] == round(sat_s, 4)
    rms = float(np.sqrt(np.mean(np.sum(tool[tr.in_mission] ** 2, axis=1))))
    assert vo.report["tool_rms_m"] == pytest.approx(round(rms, 6), abs=1.5e-6)


def test_saturating_rotors_are_flagged_like_the_vector_form(plans):
    """A plant 1.8× as heavy drives the rotors into their limits for a while: same flags, same
    saturated time, same errors. (At 2× the vehicle loses control authority for seconds and the
    run becomes chaotic: the vector form itself then changes by ~1e-4 m when a gain changes by
    one part in 1e15, so no two implementations can agree there.)"""
    m, mcap = plans["arm"]
    vo = run_verify(mcap, None, mission=m, feedforward="velocity", mass_scale=1.8)
    base, tool, sat, sat_s = reference_errors(m, mcap, "velocity", 1.8)
    assert sat.sum() >= 3 and sat_s > 0.05
    assert _close(tool, vo.tracking.tool_error) and _close(base, vo.tracking.base_error)
    assert np.array_equal(sat, vo.tracking.rotor_saturated)
    assert vo.report["rotor_saturation_s"] == round(sat_s, 4)


def test_divergence_is_still_reported(plans):
    from amplan.verify.run import VerifyError

    m, mcap = plans["arm"]
    with pytest.raises(VerifyError, match=r"diverged at t = -?\d+\.\d\d s \(base error \d+\.\d m\)"):
        run_verify(mcap, None, mission=m, feedforward="velocity", mass_scale=2.6)


# ------------------------------------------------------------------ PlantSim.fast_io

@pytest.fixture(scope="module")
def arm_fmu():
    return ensure_fmu(ROOT / "plants" / "am4dof_camera.yaml").path


def test_fast_io_steps_like_step_and_state(arm_fmu):
    """The same FMI calls, so the same bits as PlantSim.step + state()."""
    rng = np.random.default_rng(3)
    init = InitialState(p=[0.0, 0.0, 1.5], eta=[0.0, 0.6, -0.3, 0.0])
    fields = ("p", "quat", "v", "omega", "eta", "deta", "tool_position", "a", "rotor_thrust")
    with PlantSim(arm_fmu, init) as ref, PlantSim(arm_fmu, init) as sim:
        io = sim.fast_io(fields)
        assert list(io.slices) == list(fields) and io.slices["eta"] == slice(13, 17)
        o = io.read()
        st = ref.state()
        for f in fields:
            assert o[io.slices[f]] == getattr(st, f).tolist()
        for _ in range(20):
            cmd, eff = rng.uniform(3, 8, 4), rng.uniform(-0.5, 0.5, 4)
            ref.step(0.004, cmd, eff)
            o = io.step(0.004, cmd.tolist() + eff.tolist())
            st = ref.state()
            for f in fields:
                assert o[io.slices[f]] == getattr(st, f).tolist(), f
        assert sim.t == pytest.approx(ref.t, abs=0) and isinstance(o, list)


def test_fast_io_errors(arm_fmu):
    with PlantSim(arm_fmu) as sim:
        with pytest.raises(PlantError, match="unknown output field 'kinetic_energy'"):
            sim.fast_io(("p", "kinetic_energy"))
        io = sim.fast_io(("p",))
        with pytest.raises(PlantError, match=r"inputs need 4 rotor thrusts and 4 joint efforts"):
            io.step(0.004, [1.0, 2.0, 3.0])
        with pytest.raises(PlantError, match="fmi2DoStep.*an input is not finite"):
            io.step(0.004, [math.nan, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
        with pytest.raises(PlantError, match="step size must be > 0"):
            io.step(0.0, [0.0] * 8)
    with pytest.raises(PlantError, match="closed"):
        io.step(0.004, [0.0] * 8)
    with pytest.raises(PlantError, match="closed"):
        io.read()
