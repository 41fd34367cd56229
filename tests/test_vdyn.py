"""Oracles for amplan.vehicle.vdyn (the vectorized kinematics and inverse dynamics of the hot path).

Pinocchio is the oracle: centerOfMass (c, ċ, c̈), rnea (free-flyer base wrench and joint efforts)
and frame placements, per sample, on random states of every shipped vehicle (the prismatic
gripper joint and the k = 0 vehicle included) and of random synthetic serial arms with unaligned
axes and rotated joint origins. The flatness map's two backends (vdyn and Pinocchio) must agree.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from amplan.dynamics.flatness import inputs, kinematics
from amplan.vehicle.vdyn import VDyn
from amplan.vehicle import VehicleModel
from amplan.vehicle.loader import parse_vehicle
from amplan.yamlio import parse_yaml

from conftest import PLANTS, model, poly_jets, random_poly

REL = 1e-12


def close(a, b, what):
    """Equal to REL relative to the oracle's magnitude (per array)."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape, (what, a.shape, b.shape)
    if b.size == 0:
        return
    err = np.abs(a - b).max() / max(1.0, np.abs(b).max())
    assert err <= REL, f"{what}: relative error {err:.3g}"


def synthetic_vehicle(rng: np.random.Generator, k: int) -> VehicleModel:
    """A quadrotor with a random k-joint serial arm: unaligned axes, rotated and offset joint
    origins, random link inertias (principal axes rotated), some joints prismatic."""
    joints = []
    for j in range(k):
        kind = "prismatic" if rng.uniform() < 0.25 else "revolute"
        axis = rng.normal(size=3)
        lo, hi = (-0.05, 0.08) if kind == "prismatic" else (-2.5, 2.5)
        Q = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
        Ip = Q @ np.diag(rng.uniform(5e-4, 1e-3, 3)) @ Q.T  # triangle inequality holds
        I6 = [float(Ip[i, j]) for i, j in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))]
        joints.append(f"""
    - name: j{j}
      type: {kind}
      axis: {axis.tolist()}
      origin: {{xyz: {rng.uniform(-0.1, 0.15, 3).tolist()}, rpy: {rng.uniform(-1.5, 1.5, 3).tolist()}}}
      limits: {{lower: {lo}, upper: {hi}, velocity: 3.0, effort: 5.0}}
      link: {{mass: {float(rng.uniform(0.05, 0.3))}, com: {rng.uniform(-0.05, 0.1, 3).tolist()}, inertia: {I6}}}""")
    text = f"""
name: synth{k}
base: {{mass: 2.0, com: {rng.uniform(-0.02, 0.02, 3).tolist()}, inertia: [0.02, 0.021, 0.035]}}
rotors: {{layout: x, count: 4, arm_length: 0.22, max_thrust: 15.0, moment_ratio: 0.015}}
{"arm:" + chr(10) + "  joints:" + "".join(joints) if k else ""}
tool: {{parent: {'base' if k == 0 else f'j{k - 1}'}, origin: {{xyz: [0.05, 0.0, 0.01], rpy: [0.1, 0.2, 0.3]}}}}
d_am: [0.4, 0.4, 0.2]
"""
    return VehicleModel(parse_vehicle(parse_yaml(text, "synthetic.yaml")))


def vehicles():
    rng = np.random.default_rng(2024)
    out = [(name, model(name)) for name in PLANTS]
    out += [(f"synthetic_k{k}", synthetic_vehicle(rng, k)) for k in (0, 1, 2, 3, 5, 7)]
    return out


VEHICLES = vehicles()
IDS = [n for n, _ in VEHICLES]


def random_state(rng, vm, N):
    k = vm.k
    eta = rng.uniform(vm.eta_lower, vm.eta_upper, (N, k))
    q = np.zeros((N, 7 + k))
    q[:, :3] = rng.normal(size=(N, 3))
    quat = rng.normal(size=(N, 4))
    q[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    q[:, 7:] = eta
    v = rng.normal(size=(N, 6 + k)) * 2.0
    a = rng.normal(size=(N, 6 + k)) * 3.0
    return q, v, a


@pytest.mark.parametrize("name,vm", VEHICLES, ids=IDS)
def test_com_and_its_derivatives_match_pinocchio(name, vm):
    rng = np.random.default_rng(1)
    N = 40
    eta = rng.uniform(vm.eta_lower, vm.eta_upper, (N, vm.k))
    deta, ddeta = rng.normal(size=(N, vm.k)) * 2, rng.normal(size=(N, vm.k)) * 3
    c, dc, ddc = VDyn(vm.desc).com_jets(eta, deta, ddeta)
    data = vm.model.createData()
    for i in range(N):
        q = vm.q_body(eta[i])
        v = np.r_[np.zeros(6), deta[i]]
        a = np.r_[np.zeros(6), ddeta[i]]
        pin.centerOfMass(vm.model, data, q, v, a)
        close(c[i], data.com[0], "c(η)")
        close(dc[i], data.vcom[0], "ċ")
        close(ddc[i], data.acom[0], "c̈")
    # the VehicleModel's two backends agree, and c(η) alone matches the position-only chain
    ref = vm.arm_jets(eta, deta, ddeta, backend="pinocchio")
    fast = vm.arm_jets(eta, deta, ddeta)
    for x, y, what in ((fast.c, ref.c, "c"), (fast.dc, ref.dc, "ċ"), (fast.ddc, ref.ddc, "c̈")):
        close(x, y, what)
    close(vm.vdyn.com(eta), c, "c(η) without velocities")


@pytest.mark.parametrize("name,vm", VEHICLES, ids=IDS)
def test_rnea_matches_pinocchio_free_flyer(name, vm):
    rng = np.random.default_rng(2)
    q, v, a = random_state(rng, vm, 40)
    tau = VDyn(vm.desc).rnea_pinocchio(q, v, a)
    assert tau.shape == (40, 6 + vm.k)
    data = vm.model.createData()
    for i in range(40):
        close(tau[i], pin.rnea(vm.model, data, q[i], v[i], a[i]), f"rnea sample {i}")


@pytest.mark.parametrize("name,vm", VEHICLES, ids=IDS)
def test_frames_tool_and_com_jacobian_match_pinocchio(name, vm):
    rng = np.random.default_rng(3)
    N = 20
    eta = rng.uniform(vm.eta_lower, vm.eta_upper, (N, vm.k))
    vd = VDyn(vm.desc)
    frames = vd.frames(eta)
    R_t, p_t = vd.tool(eta)
    c, J = vd.com_jacobian(eta)
    data = vm.model.createData()
    for i in range(N):
        q = vm.q_body(eta[i])
        pin.framesForwardKinematics(vm.model, data, q)
        for j, fid in enumerate(vm.link_frames):
            close(frames[j][0][i], data.oMf[fid].rotation, f"R of frame {j}")
            close(frames[j][1][i], data.oMf[fid].translation, f"p of frame {j}")
        close(R_t[i], data.oMf[vm.tool_frame].rotation, "tool rotation")
        close(p_t[i], data.oMf[vm.tool_frame].translation, "tool position")
        if vm.k:
            Jc = pin.jacobianCenterOfMass(vm.model, data, q)
            close(J[i], Jc[:, 6:], "∂c/∂η")
        close(c[i], vm.com_offset(eta[i]), "c(η)")


@pytest.mark.parametrize("name", PLANTS)
def test_flatness_inputs_backends_agree(name):
    """flatness.inputs: the vectorized backend equals the Pinocchio reference on trajectories."""
    vm = model(name)
    rng = np.random.default_rng(5)
    jets = poly_jets(random_poly(rng, vm), np.linspace(0.0, 1.0, 60))
    kin = kinematics(vm, jets)
    kin_ref = kinematics(vm, jets, vm.arm_jets(jets.s0[:, 4:], jets.s1[:, 4:], jets.s2[:, 4:],
                                               backend="pinocchio"))
    fast, ref = inputs(vm, kin), inputs(vm, kin_ref, backend="pinocchio")
    for f in ("f_t", "tau_b", "tau_eta", "rotor_thrust"):
        close(getattr(fast, f), getattr(ref, f), f)
    assert fast.lateral_residual.max() < 1e-12 and ref.lateral_residual.max() < 1e-12
    with pytest.raises(ValueError, match="unknown inverse-dynamics backend"):
        inputs(vm, kin, backend="casadi")
