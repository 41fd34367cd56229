"""The flatness map: σ-jets → full state → inputs (paper §III), vectorized over N samples.

σ = [p_ec (3), ψ, η (k)]. Attitude from the thrust direction z_b = (p̈_ec + g e3)/‖·‖ with ZYX
yaw ψ: x_b ∝ y_c × z_b, y_c = [−sin ψ, cos ψ, 0] (ARCHITECTURE.md). Body rates and angular
accelerations follow from differentiating z_b (jerk, snap) and the constraint x_b·y_c = 0 (yaw).
Inputs come from Pinocchio RNEA on the floating-base model; the base force must come out along
z_b and its lateral part is returned as a diagnostic.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import SingularityError
from .vehicle.description import G
from .vehicle.model import ArmJets, VehicleModel

E3 = np.array([0.0, 0.0, 1.0])
FREE_FALL_TOL = 1e-6  # (p̈_z + g) below this fraction of g is treated as free fall


@dataclass(frozen=True, eq=False)
class FlatJets:
    """σ and its time derivatives at N samples. Each array shape (N, 4 + k); t shape (N,) s."""

    t: np.ndarray
    s0: np.ndarray
    s1: np.ndarray
    s2: np.ndarray
    s3: np.ndarray
    s4: np.ndarray


@dataclass(frozen=True, eq=False)
class FlatKinematics:
    """Full state from σ-jets. World vectors in E (ENU), body vectors in B (FLU).

    Shapes: (N, 3) unless noted; R (N, 3, 3) = R_eb; quat (N, 4) as (x, y, z, w);
    rpy (N, 3) ZYX roll, pitch, yaw; eta/deta/ddeta (N, k); f_t (N,) N.
    """

    t: np.ndarray
    p_ec: np.ndarray
    v_ec: np.ndarray
    a_ec: np.ndarray
    p: np.ndarray          # base position p_eb
    v: np.ndarray          # base velocity ṗ_eb
    a: np.ndarray          # base acceleration p̈_eb
    R: np.ndarray
    quat: np.ndarray
    rpy: np.ndarray
    omega: np.ndarray      # ω_b (rad/s)
    alpha: np.ndarray      # α_b = ω̇_b (rad/s²)
    eta: np.ndarray
    deta: np.ndarray
    ddeta: np.ndarray
    arm: ArmJets
    f_t: np.ndarray

    @property
    def tilt(self) -> np.ndarray:
        """Angle between z_b and z_e (rad), shape (N,)."""
        return np.arccos(np.clip(self.R[:, 2, 2], -1.0, 1.0))


@dataclass(frozen=True, eq=False)
class FlatInputs:
    """Inputs: total thrust f_t (N,) N, body torque τ_b (N, 3) N·m, joint efforts τ_η (N, k),
    rotor thrusts f (N, 2n) N, and the RNEA base-force residual across z_b relative to f_t (N,)."""

    f_t: np.ndarray
    tau_b: np.ndarray
    tau_eta: np.ndarray
    rotor_thrust: np.ndarray
    lateral_residual: np.ndarray
    thrust_residual: np.ndarray


@dataclass(frozen=True, eq=False)
class FlatState:
    kin: FlatKinematics
    inp: FlatInputs


def _dot(a, b):
    return np.einsum("ni,ni->n", a, b)


def _cross(a, b):
    """Row-wise cross product of (N, 3) arrays (np.cross is slow on small arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _unit(a):
    return a / np.linalg.norm(a, axis=1, keepdims=True)


def rotation_to_quat(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) → unit quaternions (N, 4) as (x, y, z, w), w ≥ 0."""
    N = R.shape[0]
    q = np.empty((N, 4))
    tr = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]
    diag = np.stack([R[:, 0, 0], R[:, 1, 1], R[:, 2, 2], tr], axis=1)
    case = np.argmax(diag, axis=1)
    for n in range(N):
        r = R[n]
        c = case[n]
        if c == 3:
            s = 2.0 * np.sqrt(1.0 + tr[n])
            q[n] = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, s / 4]
        elif c == 0:
            s = 2.0 * np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
            q[n] = [s / 4, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s]
        elif c == 1:
            s = 2.0 * np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
            q[n] = [(r[0, 1] + r[1, 0]) / s, s / 4, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s]
        else:
            s = 2.0 * np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
            q[n] = [(r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, s / 4, (r[1, 0] - r[0, 1]) / s]
    q *= np.where(q[:, 3:4] < 0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def rotation_to_rpy(R: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (roll φ, pitch θ, yaw ψ) of R_eb = Rz(ψ)Ry(θ)Rx(φ). Shape (N, 3)."""
    roll = np.arctan2(R[:, 2, 1], R[:, 2, 2])
    pitch = -np.arcsin(np.clip(R[:, 2, 0], -1.0, 1.0))
    yaw = np.arctan2(R[:, 1, 0], R[:, 0, 0])
    return np.stack([roll, pitch, yaw], axis=1)


def kinematics(vm: VehicleModel, jets: FlatJets, arm: ArmJets | None = None) -> FlatKinematics:
    """State from σ-jets (no dynamics). `arm` may carry precomputed c(η), ċ, c̈.

    Raises SingularityError (naming the sample time) in free fall or at tilt ≥ π/2.
    """
    s0, s1, s2, s3, s4 = jets.s0, jets.s1, jets.s2, jets.s3, jets.s4
    a = s2[:, :3] + G * E3
    if not np.all(np.isfinite(s0)) or not np.all(np.isfinite(s4)) or not np.all(np.isfinite(s2)) \
            or not np.all(np.isfinite(s1)) or not np.all(np.isfinite(s3)):
        i = int(np.argmax(~np.all(np.isfinite(np.hstack([s0, s1, s2, s3, s4])), axis=1)))
        raise SingularityError("non-finite flat outputs", float(jets.t[i]), "NaN or inf in σ-jets")
    bad = ~(a[:, 2] > FREE_FALL_TOL * G)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise SingularityError("free fall / tilt ≥ π/2", float(jets.t[i]),
                               f"p̈_z + g = {a[i, 2]:.4g} m/s² ≤ 0: the thrust cannot point up")
    da, dda = s3[:, :3], s4[:, :3]
    psi, dpsi, ddpsi = s0[:, 3], s1[:, 3], s2[:, 3]

    n = np.linalg.norm(a, axis=1)
    z = a / n[:, None]
    dn = _dot(z, da)
    dz = (da - z * dn[:, None]) / n[:, None]
    ddn = _dot(dz, da) + _dot(z, dda)
    ddz = (dda - 2 * dz * dn[:, None] - z * ddn[:, None]) / n[:, None]

    cps, sps = np.cos(psi), np.sin(psi)
    zeros = np.zeros_like(psi)
    xc = np.stack([cps, sps, zeros], axis=1)
    yc = np.stack([-sps, cps, zeros], axis=1)
    dyc = -dpsi[:, None] * xc
    ddyc = -ddpsi[:, None] * xc - (dpsi ** 2)[:, None] * yc

    xb = _unit(_cross(yc, z))
    yb = _cross(z, xb)
    R = np.stack([xb, yb, z], axis=2)  # columns
    ybyc = _dot(yb, yc)  # = cos φ > 0 away from singularity
    zyc = _dot(z, yc)

    wx = -_dot(yb, dz)
    wy = _dot(xb, dz)
    wz = (wy * zyc - _dot(xb, dyc)) / ybyc
    omega = np.stack([wx, wy, wz], axis=1)

    # z̈ = R(ω × v + [α_y, −α_x, 0]) with v = ω × e3 = [ω_y, −ω_x, 0]
    v_ = np.stack([wy, -wx, zeros], axis=1)
    u = np.einsum("nji,nj->ni", R, ddz) - _cross(omega, v_)
    ay, ax = u[:, 0], -u[:, 1]
    # (x_b·y_c)'' = 0 with ẍ_b = R(α × e1 + ω × (ω × e1)), ẋ_b = ω_z y_b − ω_y z_b
    dxb = wz[:, None] * yb - wy[:, None] * z
    w_w_e1 = _cross(omega, _cross(omega, np.broadcast_to([1.0, 0.0, 0.0], omega.shape)))
    term = _dot(np.einsum("nij,nj->ni", R, w_w_e1), yc)
    az = (ay * zyc - term - 2 * _dot(dxb, dyc) - _dot(xb, ddyc)) / ybyc
    alpha = np.stack([ax, ay, az], axis=1)

    k = vm.k
    eta, deta, ddeta = s0[:, 4:4 + k], s1[:, 4:4 + k], s2[:, 4:4 + k]
    if arm is None:
        arm = vm.arm_jets(eta, deta, ddeta)
    c, dc, ddc = arm.c, arm.dc, arm.ddc

    def rot(x):
        return np.einsum("nij,nj->ni", R, x)

    p = s0[:, :3] - rot(c)
    v = s1[:, :3] - rot(_cross(omega, c) + dc)
    acc = s2[:, :3] - rot(_cross(alpha, c) + _cross(omega, _cross(omega, c))
                          + 2 * _cross(omega, dc) + ddc)
    return FlatKinematics(
        t=jets.t, p_ec=s0[:, :3], v_ec=s1[:, :3], a_ec=s2[:, :3], p=p, v=v, a=acc, R=R,
        quat=rotation_to_quat(R), rpy=rotation_to_rpy(R), omega=omega, alpha=alpha,
        eta=eta, deta=deta, ddeta=ddeta, arm=arm, f_t=vm.m_t * n)


def pin_state(vm: VehicleModel, kin: FlatKinematics, i: int):  # one sample (tests, tools)
    """Pinocchio (q, v, a) of sample i (see vehicle.model for the conventions)."""
    R = kin.R[i]
    q = np.concatenate([kin.p[i], kin.quat[i], kin.eta[i]])
    v_loc = R.T @ kin.v[i]
    w = kin.omega[i]
    v = np.concatenate([v_loc, w, kin.deta[i]])
    wxv = np.array([w[1] * v_loc[2] - w[2] * v_loc[1], w[2] * v_loc[0] - w[0] * v_loc[2],
                    w[0] * v_loc[1] - w[1] * v_loc[0]])
    a = np.concatenate([R.T @ kin.a[i] - wxv, kin.alpha[i], kin.ddeta[i]])
    return q, v, a


def pin_states(vm: VehicleModel, kin: FlatKinematics):
    """Pinocchio (q, v, a) of every sample, shapes (N, 7 + k), (N, 6 + k), (N, 6 + k)."""
    RT = np.transpose(kin.R, (0, 2, 1))
    v_loc = np.einsum("nij,nj->ni", RT, kin.v)
    q = np.hstack([kin.p, kin.quat, kin.eta])
    v = np.hstack([v_loc, kin.omega, kin.deta])
    a_lin = np.einsum("nij,nj->ni", RT, kin.a) - _cross(kin.omega, v_loc)
    a = np.hstack([a_lin, kin.alpha, kin.ddeta])
    return q, v, a


def inputs(vm: VehicleModel, kin: FlatKinematics) -> FlatInputs:
    """Inverse dynamics (Pinocchio RNEA, one call per sample) → f_t, τ_b, τ_η, rotor thrusts."""
    import pinocchio as pin

    q, v, a = pin_states(vm, kin)
    N = q.shape[0]
    tau = np.empty((N, 6 + vm.k))
    rnea, model, data = pin.rnea, vm.model, vm.data
    for i in range(N):
        tau[i] = rnea(model, data, q[i], v[i], a[i])
    f_t = kin.f_t
    lateral = np.linalg.norm(tau[:, :2], axis=1) / f_t
    thrust_res = np.abs(tau[:, 2] - f_t) / f_t
    tau_b = tau[:, 3:6]
    rotor = np.column_stack([f_t, tau_b]) @ vm.allocation_pinv.T
    return FlatInputs(f_t=f_t, tau_b=tau_b, tau_eta=tau[:, 6:], rotor_thrust=rotor,
                      lateral_residual=lateral, thrust_residual=thrust_res)


def flat_map(vm: VehicleModel, jets: FlatJets, arm: ArmJets | None = None) -> FlatState:
    """σ-jets → state and inputs."""
    kin = kinematics(vm, jets, arm)
    return FlatState(kin, inputs(vm, kin))


def hover_jets(vm: VehicleModel, p_ec: np.ndarray, psi: float, eta: np.ndarray) -> FlatJets:
    """Jets of a single hover sample (all derivatives zero)."""
    s0 = np.concatenate([p_ec, [psi], eta])[None, :]
    z = np.zeros_like(s0)
    return FlatJets(np.zeros(1), s0, z, z, z, z)


def hover_inputs(vm: VehicleModel, eta: np.ndarray, psi: float = 0.0) -> FlatInputs:
    """Inputs that hold the vehicle in hover with joints at η."""
    return flat_map(vm, hover_jets(vm, np.zeros(3), psi, eta)).inp
