"""The flatness map: σ-jets → full state → inputs (paper §III), vectorized over N samples.

σ = [p_ec (3), ψ, η (k)]. Attitude from the thrust direction z_b = (p̈_ec + g e3)/‖·‖ with ZYX
yaw ψ: x_b ∝ y_c × z_b, y_c = [−sin ψ, cos ψ, 0] (ARCHITECTURE.md). Body rates and angular
accelerations follow from differentiating z_b (jerk, snap) and the constraint x_b·y_c = 0 (yaw).
Inputs come from Pinocchio RNEA on the floating-base model; the base force must come out along
z_b and its lateral part is returned as a diagnostic.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..vehicle import vdyn as vd
from ..errors import SingularityError
from ..rotations import rotation_to_quat
from ..vehicle.types import G
from ..vehicle.model import ArmJets, VehicleModel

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
    rpy: np.ndarray
    omega: np.ndarray      # ω_b (rad/s)
    alpha: np.ndarray      # α_b = ω̇_b (rad/s²)
    eta: np.ndarray
    deta: np.ndarray
    ddeta: np.ndarray
    arm: ArmJets
    f_t: np.ndarray

    @cached_property
    def quat(self) -> np.ndarray:
        """R as unit quaternions (N, 4), (x, y, z, w), w ≥ 0 (computed when first asked for:
        the constraint checks do not need it)."""
        return rotation_to_quat(self.R)

    @property
    def tilt(self) -> np.ndarray:
        """Angle between z_b and z_e (rad), shape (N,)."""
        return np.arccos(np.clip(self.R[:, 2, 2], -1.0, 1.0))


@dataclass(frozen=True, eq=False)
class FlatInputs:
    """Inputs: total thrust f_t (N,) N, body torque τ_b (N, 3) N·m, joint efforts τ_η (N, k),
    rotor thrusts f (N, 2n) N (the minimum-norm allocation within [0, f_max] where one exists,
    `Allocation.allocate`), and the RNEA base-force residual across z_b relative to f_t (N,)."""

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


def _cross(a, b):
    """Row-wise cross product of (N, 3) arrays (np.cross is slow on small arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def non_finite_error(t: float) -> SingularityError:
    return SingularityError("non-finite flat outputs", float(t), "NaN or inf in σ-jets")


def free_fall_error(t: float, az: float) -> SingularityError:
    """az: p̈_z + g at t (≤ FREE_FALL_TOL·g)."""
    return SingularityError("free fall / tilt ≥ π/2", float(t),
                            f"p̈_z + g = {az:.4g} m/s² ≤ 0: the thrust cannot point up")


def _check_finite(jets: FlatJets) -> None:
    arrs = (jets.s0, jets.s1, jets.s2, jets.s3, jets.s4)
    if all(np.isfinite(x).all() for x in arrs):
        return
    i = int(np.argmax(~np.all(np.isfinite(np.hstack(arrs)), axis=1)))
    raise non_finite_error(jets.t[i])


@dataclass(eq=False)
class PartialKinematics:
    """Stage 1 of the flatness map: what the kinematic constraints need (attitude, ω_b, base
    position and velocity, joints) and the intermediates of stage 2 (`complete`). The (N, 3)
    fields are the same arrays FlatKinematics gets. Shapes as in FlatKinematics."""

    vm: VehicleModel
    jets: FlatJets
    arm_given: ArmJets | None
    n: np.ndarray
    z: np.ndarray
    dz: np.ndarray
    dn: np.ndarray
    Rc: np.ndarray          # (3, 3, N) R_eb column-wise
    omega_c: np.ndarray     # (3, N)
    c_c: np.ndarray         # (3, N) c(η)
    dc_c: np.ndarray        # (3, N) ċ
    wxc: np.ndarray         # (3, N) ω × c
    chain: object           # velocity-level vdyn.ChainState, or None (arm given)
    trig: tuple             # (cos ψ, sin ψ)
    p: np.ndarray
    v: np.ndarray
    R: np.ndarray
    rpy: np.ndarray
    omega: np.ndarray
    eta: np.ndarray
    deta: np.ndarray
    ddeta: np.ndarray

    @property
    def t(self) -> np.ndarray:
        return self.jets.t


def partial_kinematics(vm: VehicleModel, jets: FlatJets,
                       arm: ArmJets | None = None) -> PartialKinematics:
    """Stage 1 of `kinematics` (see PartialKinematics). Raises SingularityError like it."""
    _check_finite(jets)
    s0, s1, s2, s3 = jets.s0, jets.s1, jets.s2, jets.s3
    a = s2[:, :3].T.copy()
    a[2] += G
    bad = ~(a[2] > FREE_FALL_TOL * G)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise free_fall_error(jets.t[i], a[2, i])
    da = s3[:, :3].T
    psi, dpsi = s0[:, 3], s1[:, 3]

    n = np.sqrt(vd.dot(a, a))
    inv_n = 1.0 / n
    z = a * inv_n
    dn = vd.dot(z, da)
    dz = (da - z * dn) * inv_n

    cps, sps = np.cos(psi), np.sin(psi)
    # x_b ∝ y_c × z_b with y_c = [−sin ψ, cos ψ, 0]
    xb = np.array([cps * z[2], sps * z[2], -sps * z[1] - cps * z[0]])
    xb *= 1.0 / np.sqrt(vd.dot(xb, xb))
    yb = vd.cross(z, xb)
    R = np.array([xb, yb, z]).transpose(1, 0, 2)  # (3, 3, N), columns x_b, y_b, z_b
    ybyc = cps * yb[1] - sps * yb[0]  # y_b·y_c = cos φ > 0 away from the singularity
    zyc = cps * z[1] - sps * z[0]
    wx = -vd.dot(yb, dz)
    wy = vd.dot(xb, dz)
    xbxc = cps * xb[0] + sps * xb[1]  # x_b·x_c; ẏ_c = −ψ̇ x_c
    wz = (wy * zyc + dpsi * xbxc) / ybyc
    omega = np.array([wx, wy, wz])

    k = vm.k
    eta, deta, ddeta = s0[:, 4:4 + k], s1[:, 4:4 + k], s2[:, 4:4 + k]
    chain = None
    if arm is None:
        chain = vm.vdyn.chain(eta.T, deta.T)
        c, dc = chain.c, chain.dc
    else:
        c, dc = arm.c.T, arm.dc.T
    wxc = vd.cross(omega, c)
    p = s0[:, :3].T - vd.rot(R, c)
    v = s1[:, :3].T - vd.rot(R, wxc + dc)
    roll = np.arctan2(R[2, 1], R[2, 2])
    pitch = -np.arcsin(np.clip(R[2, 0], -1.0, 1.0))
    yaw = np.arctan2(R[1, 0], R[0, 0])
    return PartialKinematics(
        vm, jets, arm, n, z, dz, dn, R, omega, c, dc, wxc, chain, (cps, sps), p.T, v.T,
        R.transpose(2, 0, 1), np.array([roll, pitch, yaw]).T, omega.T, eta, deta, ddeta)


def complete(pk: PartialKinematics) -> FlatKinematics:
    """Stage 2 of `kinematics`: α_b, the base acceleration, c̈ (the quaternion on demand)."""
    vm, jets = pk.vm, pk.jets
    s2, s3, s4 = jets.s2, jets.s3, jets.s4
    da, dda = s3[:, :3].T, s4[:, :3].T
    dpsi, ddpsi = jets.s1[:, 3], s2[:, 3]
    n, z, dz, dn = pk.n, pk.z, pk.dz, pk.dn
    R, omega = pk.Rc, pk.omega_c
    xb, yb = R[:, 0], R[:, 1]
    wx, wy, wz = omega
    cps, sps = pk.trig
    ddn = vd.dot(dz, da) + vd.dot(z, dda)
    ddz = (dda - 2 * dz * dn - z * ddn) * (1.0 / n)
    ybyc = cps * yb[1] - sps * yb[0]
    zyc = cps * z[1] - sps * z[0]
    xbxc = cps * xb[0] + sps * xb[1]
    # z̈ = R(ω × v + [α_y, −α_x, 0]) with v = ω × e3 = [ω_y, −ω_x, 0]
    u0 = vd.dot(xb, ddz) - wz * wx
    u1 = vd.dot(yb, ddz) - wz * wy
    ay, ax = u0, -u1
    # (x_b·y_c)'' = 0 with ẍ_b = R(α × e1 + ω × (ω × e1)), ẋ_b = ω_z y_b − ω_y z_b,
    # ÿ_c = −ψ̈ x_c − ψ̇² y_c; R(ω × (ω × e1)) = ω_x ω_y y_b + ω_x ω_z z_b − (ω_y² + ω_z²) x_b
    ybxc = cps * yb[0] + sps * yb[1]
    zxc = cps * z[0] + sps * z[1]
    term = wx * wy * ybyc + wx * wz * zyc  # (x_b·y_c = 0)
    dxb_dyc = -dpsi * (wz * ybxc - wy * zxc)
    xb_ddyc = -ddpsi * xbxc
    az = (ay * zyc - term - 2 * dxb_dyc - xb_ddyc) / ybyc
    alpha = np.array([ax, ay, az])

    if pk.arm_given is None:
        st = vm.vdyn.accelerate(pk.chain, pk.ddeta.T)
        arm = ArmJets(st.c.T, st.dc.T, st.ddc.T, st)
    else:
        arm = pk.arm_given
    ddc = arm.ddc.T
    c, dc, wxc = pk.c_c, pk.dc_c, pk.wxc
    acc = s2[:, :3].T - vd.rot(R, vd.cross(alpha, c) + vd.cross(omega, wxc + 2 * dc) + ddc)
    return FlatKinematics(
        t=jets.t, p_ec=jets.s0[:, :3], v_ec=jets.s1[:, :3], a_ec=s2[:, :3], p=pk.p, v=pk.v,
        a=acc.T, R=pk.R, rpy=pk.rpy, omega=pk.omega,
        alpha=alpha.T, eta=pk.eta, deta=pk.deta, ddeta=pk.ddeta, arm=arm, f_t=vm.m_t * n)


def kinematics(vm: VehicleModel, jets: FlatJets, arm: ArmJets | None = None) -> FlatKinematics:
    """State from σ-jets (no dynamics). `arm` may carry precomputed c(η), ċ, c̈.

    Raises SingularityError (naming the sample time) in free fall or at tilt ≥ π/2.
    Computed column-wise ((3, N) arrays, see vdyn) in two stages (partial_kinematics, then
    complete); the (N, 3) fields are transposed views.
    """
    return complete(partial_kinematics(vm, jets, arm))


def pin_states(kin: FlatKinematics):
    """Pinocchio (q, v, a) of every sample, shapes (N, 7 + k), (N, 6 + k), (N, 6 + k)."""
    RT = np.transpose(kin.R, (0, 2, 1))
    v_loc = np.einsum("nij,nj->ni", RT, kin.v)
    q = np.hstack([kin.p, kin.quat, kin.eta])
    v = np.hstack([v_loc, kin.omega, kin.deta])
    a_lin = np.einsum("nij,nj->ni", RT, kin.a) - _cross(kin.omega, v_loc)
    a = np.hstack([a_lin, kin.alpha, kin.ddeta])
    return q, v, a


BACKENDS = ("vdyn", "pinocchio")


def inputs(vm: VehicleModel, kin: FlatKinematics, backend: str = "vdyn") -> FlatInputs:
    """Inverse dynamics → f_t, τ_b, τ_η, rotor thrusts.

    backend "vdyn": the vectorized recursive Newton–Euler of amplan.vehicle.vdyn over all samples at
    once (reusing the arm's chain state from `kin.arm` when it has one); "pinocchio": Pinocchio's
    RNEA, one call per sample (the reference implementation, used by tests as the oracle).
    """
    if backend == "pinocchio":
        import pinocchio as pin

        q, v, a = pin_states(kin)
        N = q.shape[0]
        tau = np.empty((N, 6 + vm.k))
        rnea, model, data = pin.rnea, vm.model, vm.data
        for i in range(N):
            tau[i] = rnea(model, data, q[i], v[i], a[i])
    elif backend == "vdyn":
        st = kin.arm.state
        if st is None or st.ddr is None:
            st = vm.vdyn.chain(kin.eta.T, kin.deta.T, kin.ddeta.T)
        Rc = kin.R.transpose(1, 2, 0)  # (3, 3, N)
        acc = kin.a.T.copy()
        acc[2] += G
        tau = vm.vdyn.rnea(kin.omega.T, kin.alpha.T, vd.rot_t(Rc, acc), st).T
    else:
        raise ValueError(f"unknown inverse-dynamics backend {backend!r}: one of {BACKENDS}")
    f_t = kin.f_t
    lateral = np.hypot(tau[:, 0], tau[:, 1]) / f_t
    thrust_res = np.abs(tau[:, 2] - f_t) / f_t
    tau_b = tau[:, 3:6]
    rotor = vm.alloc.allocate(np.column_stack([f_t, tau_b]))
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
    """Inputs that hold the vehicle in hover with joints at η (shapes as FlatInputs, N = 1).

    The flatness map of a hover sample (all derivatives zero) is level attitude Rz(ψ), zero
    velocities and accelerations and f_t = m_t g; its inverse dynamics is one Pinocchio RNEA
    at rest (the same values as flat_map(vm, hover_jets(…)).inp, without its per-call cost)."""
    import pinocchio as pin

    eta = np.asarray(eta, dtype=float)
    q = np.zeros(7 + vm.k)
    q[5], q[6] = np.sin(psi / 2.0), np.cos(psi / 2.0)
    q[7:] = eta
    zero = np.zeros(6 + vm.k)
    tau = np.array(pin.rnea(vm.model, vm.data, q, zero, zero))[None, :]
    f_t = np.array([vm.m_t * G])
    tau_b = tau[:, 3:6]
    rotor = vm.alloc.allocate(np.column_stack([f_t, tau_b]))
    return FlatInputs(f_t=f_t, tau_b=tau_b, tau_eta=tau[:, 6:], rotor_thrust=rotor,
                      lateral_residual=np.hypot(tau[:, 0], tau[:, 1]) / f_t,
                      thrust_residual=np.abs(tau[:, 2] - f_t) / f_t)


def hover_summary(vm: VehicleModel) -> dict:
    """Mass properties and hover inputs at η = clip(0, limits) (for `amplan vehicle`)."""
    eta0 = np.clip(np.zeros(vm.k), vm.eta_lower, vm.eta_upper)
    h = hover_inputs(vm, eta0)
    return {"name": vm.desc.name, "mass_kg": vm.m_t, "hover_thrust_N": vm.hover_thrust,
            "rotor_thrust_N": h.rotor_thrust[0].tolist(), "body_torque_Nm": h.tau_b[0].tolist(),
            "joint_torque_Nm": dict(zip(vm.desc.joint_names, h.tau_eta[0].tolist())),
            "eta": eta0.tolist(), "com_offset_m": vm.com_offset(eta0).tolist()}
