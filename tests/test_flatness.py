"""Oracles for the flatness map (amplan.dynamics.flatness): σ-jets → state → inputs.

Every expected value is computed here independently of amplan's own formulas: hover statics by
hand, the ZYX Euler angles of paper eqs. (4), (5) differentiated with a small Taylor arithmetic,
finite differences, and Pinocchio's forward dynamics (ABA) on the computed inputs.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from amplan.errors import SingularityError
from amplan.dynamics.flatness import (FlatJets, flat_map, hover_inputs, hover_jets,
                                      hover_summary, inputs, kinematics, pin_states)
from amplan.vehicle import VehicleModel
from amplan.vehicle.model import ArmJets
from amplan.vehicle.loader import parse_vehicle
from amplan.rotations import rotation_to_quat, rotation_to_rpy, rpy_matrix
from amplan.yamlio import parse_yaml

from conftest import G, PLANTS, ROOT, com_offset, fk, model, poly_jets, random_poly

E3 = np.array([0.0, 0.0, 1.0])
PLANTS_DIR = ROOT / "plants"


def Rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def Ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def Rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def vee(S):
    return 0.5 * np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]])


def quad_yaml(count=4, layout="x", com=(0.0, 0.0, 0.0)) -> str:
    return f"""
name: sym{count}
base: {{mass: 1.9, com: {list(com)}, inertia: [0.02, 0.02, 0.035]}}
rotors: {{layout: {layout}, count: {count}, arm_length: 0.22, max_thrust: 12.0, moment_ratio: 0.015}}
tool: {{parent: base, origin: {{xyz: [0.1, 0, 0]}}}}
d_am: [0.4, 0.4, 0.2]
"""


def vm_from_text(text: str) -> VehicleModel:
    return VehicleModel(parse_vehicle(parse_yaml(text, "test.yaml")))


def random_jets(rng, vm, N, tilt_scale=6.0):
    """N independent samples: random σ, σ̇, σ̈ (thrust well above free fall), σ⁽³⁾, σ⁽⁴⁾."""
    n = 4 + vm.k
    s0 = rng.normal(size=(N, n))
    s0[:, 3] = rng.uniform(-3 * np.pi, 3 * np.pi, N)
    s0[:, 4:] = rng.uniform(vm.eta_lower, vm.eta_upper, size=(N, vm.k))
    s1, s3, s4 = (rng.normal(size=(N, n)) for _ in range(3))
    s2 = rng.normal(size=(N, n))
    s2[:, :2] *= tilt_scale
    s2[:, 2] = rng.uniform(-0.8 * G, 2 * G, N)
    return FlatJets(np.linspace(0.0, 1.0, N), s0, s1, s2, s3, s4)


# ------------------------------------------------------------------ Taylor arithmetic (order 2)
class T2:
    """x(t0 + h) = c0 + c1 h + c2 h² (truncated). Used to differentiate eqs. (4), (5) exactly."""

    def __init__(self, c0, c1=0.0, c2=0.0):
        self.c = [np.asarray(c0, float), np.asarray(c1, float), np.asarray(c2, float)]

    @staticmethod
    def lift(x):
        return x if isinstance(x, T2) else T2(x)

    def __add__(self, o):
        o = T2.lift(o)
        return T2(*(a + b for a, b in zip(self.c, o.c)))

    __radd__ = __add__

    def __neg__(self):
        return T2(*(-a for a in self.c))

    def __sub__(self, o):
        return self + (-T2.lift(o))

    def __rsub__(self, o):
        return T2.lift(o) - self

    def __mul__(self, o):
        o = T2.lift(o)
        a, b = self.c, o.c
        return T2(a[0] * b[0], a[0] * b[1] + a[1] * b[0], a[0] * b[2] + a[1] * b[1] + a[2] * b[0])

    __rmul__ = __mul__

    def __truediv__(self, o):
        return self * T2.lift(o).unary(lambda x: 1 / x, lambda x: -1 / x ** 2, lambda x: 2 / x ** 3)

    def unary(self, f, f1, f2):
        x0, x1, x2 = self.c
        return T2(f(x0), f1(x0) * x1, f1(x0) * x2 + 0.5 * f2(x0) * x1 ** 2)

    def deriv(self):
        """d/dt, valid to first order (enough for one more derivative)."""
        return T2(self.c[1], 2 * self.c[2])

    def sin(self):
        return self.unary(np.sin, np.cos, lambda x: -np.sin(x))

    def cos(self):
        return self.unary(np.cos, lambda x: -np.sin(x), lambda x: -np.cos(x))

    def sqrt(self):
        return self.unary(np.sqrt, lambda x: 0.5 / np.sqrt(x), lambda x: -0.25 * x ** -1.5)

    def arcsin(self):
        return self.unary(np.arcsin, lambda x: 1 / np.sqrt(1 - x ** 2),
                          lambda x: x * (1 - x ** 2) ** -1.5)

    def arctan(self):
        return self.unary(np.arctan, lambda x: 1 / (1 + x ** 2),
                          lambda x: -2 * x / (1 + x ** 2) ** 2)


def euler_oracle(acc, jerk, snap, psi, dpsi, ddpsi):
    """Paper eqs. (4), (5) and the ZYX Euler-rate map, differentiated with T2.

    acc = p̈_ec (3,), jerk, snap: its derivatives. Returns (φ, θ, ω_b, α_b).
    """
    a = [T2(acc[i] + (G if i == 2 else 0.0), jerk[i], 0.5 * snap[i]) for i in range(3)]
    ps = T2(psi, dpsi, 0.5 * ddpsi)
    norm = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
    phi = ((a[0] * ps.sin() - a[1] * ps.cos()) / norm).arcsin()             # (4)
    theta = ((a[0] * ps.cos() + a[1] * ps.sin()) / a[2]).arctan()           # (5)
    dphi, dth, dps = phi.deriv(), theta.deriv(), ps.deriv()
    # ω_b = Q(ξ) ξ̇ for R = Rz(ψ) Ry(θ) Rx(φ)
    w = [dphi - dps * theta.sin(),
         dth * phi.cos() + dps * theta.cos() * phi.sin(),
         -dth * phi.sin() + dps * theta.cos() * phi.cos()]
    omega = np.array([float(x.c[0]) for x in w])
    alpha = np.array([float(x.c[1]) for x in w])
    return float(phi.c[0]), float(theta.c[0]), omega, alpha


# ------------------------------------------------------------------ hover
@pytest.mark.parametrize("name", PLANTS)
def test_hover_statics(name):
    vm = model(name)
    d = vm.desc
    rng = np.random.default_rng(7)
    m_t = d.base.mass + sum(j.link.mass for j in d.joints)
    for _ in range(6):
        eta = rng.uniform(vm.eta_lower, vm.eta_upper)
        psi = rng.uniform(-4, 4)
        p_ec = rng.normal(size=3)
        st = flat_map(vm, hover_jets(vm, p_ec, psi, eta))
        kin, inp = st.kin, st.inp
        assert inp.f_t[0] == pytest.approx(m_t * G, rel=1e-13)
        assert np.abs(kin.rpy[0, :2]).max() < 1e-15
        assert abs(wrap(kin.rpy[0, 2] - psi)) < 1e-12
        np.testing.assert_allclose(kin.R[0], Rz(psi), atol=1e-15)
        for x in (kin.omega, kin.alpha, kin.v, kin.a):
            assert np.abs(x).max() < 1e-14
        c = com_offset(d, eta)
        np.testing.assert_allclose(kin.p[0], p_ec - Rz(psi) @ c, atol=1e-14)

        # joint efforts = gravity torques, by hand: τ_j = Σ_{i≥j} ∂p_i/∂η_j · m_i g e3
        frames, coms = fk(d, eta)
        tau = np.zeros(vm.k)
        for j, (R, o) in enumerate(frames):
            ax = R @ d.joints[j].axis
            for i in range(j, vm.k):
                dp = np.cross(ax, coms[i] - o) if d.joints[j].kind == "revolute" else ax
                tau[j] += d.joints[i].link.mass * G * (dp @ E3)
        np.testing.assert_allclose(inp.tau_eta[0], tau, atol=1e-12)
        # base torque balances the weight acting at the CoM offset: τ_b = m_t g c × e3
        np.testing.assert_allclose(inp.tau_b[0], m_t * G * np.cross(c, E3), atol=1e-12)
        # the rotors realise exactly [m g, τ_b]
        np.testing.assert_allclose(vm.allocation @ inp.rotor_thrust[0],
                                   np.r_[m_t * G, inp.tau_b[0]], atol=1e-12)
        assert inp.lateral_residual[0] < 1e-15


def fixed_base_arm(desc) -> pin.Model:
    """The arm alone on a fixed base, built here from the description."""
    m = pin.Model()
    m.gravity = pin.Motion(np.array([0.0, 0.0, -G]), np.zeros(3))
    parent = 0
    for j in desc.joints:
        jm = (pin.JointModelRevoluteUnaligned(*j.axis) if j.kind == "revolute"
              else pin.JointModelPrismaticUnaligned(*j.axis))
        parent = m.addJoint(parent, jm, pin.SE3(j.origin_R, j.origin_p), j.name)
        m.appendBodyToJoint(parent, pin.Inertia(j.link.mass, j.link.com, j.link.inertia),
                            pin.SE3.Identity())
    return m


@pytest.mark.parametrize("name", [p for p in PLANTS if model(p).k > 0])
def test_hover_joint_torques_match_fixed_base_gravity(name):
    vm = model(name)
    arm = fixed_base_arm(vm.desc)
    data = arm.createData()
    rng = np.random.default_rng(3)
    for _ in range(10):
        eta = rng.uniform(vm.eta_lower, vm.eta_upper)
        tau = hover_inputs(vm, eta, psi=rng.uniform(-3, 3)).tau_eta[0]
        np.testing.assert_allclose(tau, pin.computeGeneralizedGravity(arm, data, eta), atol=1e-12)


@pytest.mark.parametrize("count,layout", [(4, "x"), (4, "plus"), (6, "x"), (6, "plus"), (8, "x")])
def test_symmetric_multirotor_hover_thrusts_equal(count, layout):
    vm = vm_from_text(quad_yaml(count, layout))
    inp = hover_inputs(vm, np.zeros(0), psi=0.7)
    np.testing.assert_allclose(inp.rotor_thrust[0], np.full(count, 1.9 * G / count), rtol=1e-13)
    assert np.abs(inp.tau_b).max() < 1e-14


def test_offset_com_quad_hover_thrusts_shift_towards_the_com():
    vm = vm_from_text(quad_yaml(4, "x", com=(0.03, 0.0, 0.0)))
    f = hover_inputs(vm, np.zeros(0)).rotor_thrust[0]
    x = np.array([r.position[0] for r in vm.desc.rotors])
    assert f.sum() == pytest.approx(1.9 * G, rel=1e-13)
    # moment balance about y: Σ f_i x_i = m g c_x
    assert f @ x == pytest.approx(1.9 * G * 0.03, rel=1e-12)
    assert f[x > 0].min() > f[x < 0].max()


# ------------------------------------------------------------------ attitude, rates (no arm)
@pytest.mark.parametrize("text", ["boom", "sym"])
def test_no_arm_attitude_rates_accelerations_match_euler_oracle(text):
    vm = model("quad_boom") if text == "boom" else vm_from_text(quad_yaml())
    rng = np.random.default_rng(11)
    jets = random_jets(rng, vm, 60)
    kin = kinematics(vm, jets)
    err = np.zeros(4)
    for n in range(60):
        acc, jerk, snap = jets.s2[n, :3], jets.s3[n, :3], jets.s4[n, :3]
        psi, dpsi, ddpsi = jets.s0[n, 3], jets.s1[n, 3], jets.s2[n, 3]
        phi, theta, omega, alpha = euler_oracle(acc, jerk, snap, psi, dpsi, ddpsi)
        R = Rz(psi) @ Ry(theta) @ Rx(phi)
        err = np.maximum(err, [np.abs(kin.R[n] - R).max(),
                               np.abs(kin.omega[n] - omega).max() / (1 + np.abs(omega).max()),
                               np.abs(kin.alpha[n] - alpha).max() / (1 + np.abs(alpha).max()),
                               abs(wrap(kin.rpy[n, 2] - psi))])
        # Mellinger–Kumar: h_ω = (j − (z_b·j) z_b)/‖a‖, ω_x = −h_ω·y_b, ω_y = h_ω·x_b
        a = acc + G * E3
        zb = a / np.linalg.norm(a)
        h = (jerk - (zb @ jerk) * zb) / np.linalg.norm(a)
        assert -h @ R[:, 1] == pytest.approx(kin.omega[n, 0], abs=1e-10)
        assert h @ R[:, 0] == pytest.approx(kin.omega[n, 1], abs=1e-10)
    assert err.max() < 1e-12, err


@pytest.mark.parametrize("name", PLANTS)
def test_paper_eqs_4_5_agree_with_rotation_construction(name):
    vm = model(name)
    rng = np.random.default_rng(5)
    jets = random_jets(rng, vm, 400, tilt_scale=10.0)
    kin = kinematics(vm, jets)
    a = jets.s2[:, :3]
    psi = jets.s0[:, 3]
    norm = np.linalg.norm(a + G * E3, axis=1)
    phi = np.arcsin((a[:, 0] * np.sin(psi) - a[:, 1] * np.cos(psi)) / norm)
    theta = np.arctan((a[:, 0] * np.cos(psi) + a[:, 1] * np.sin(psi)) / (a[:, 2] + G))
    np.testing.assert_allclose(kin.rpy[:, 0], phi, atol=1e-12)
    np.testing.assert_allclose(kin.rpy[:, 1], theta, atol=1e-12)
    np.testing.assert_allclose(wrap(kin.rpy[:, 2] - psi), 0.0, atol=1e-12)
    for n in range(len(psi)):
        np.testing.assert_allclose(kin.R[n], Rz(psi[n]) @ Ry(theta[n]) @ Rx(phi[n]), atol=1e-12)
    # eq. (3): the thrust magnitude and direction
    np.testing.assert_allclose(kin.f_t, vm.m_t * norm, rtol=1e-14)
    np.testing.assert_allclose(kin.R[:, :, 2] * norm[:, None], a + G * E3, atol=1e-12)


# ------------------------------------------------------------------ finite differences
def d5(f, h):
    """Five-point central difference from f(t−2h), f(t−h), f(t+h), f(t+2h)."""
    fm2, fm1, fp1, fp2 = f
    return (fm2 - 8 * fm1 + 8 * fp1 - fp2) / (12 * h)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("name", PLANTS)
def test_state_derivatives_match_finite_differences(name, seed):
    vm = model(name)
    rng = np.random.default_rng(100 + seed)
    coef = random_poly(rng, vm)
    t = np.linspace(0.02, 0.98, 9)
    h = 2.5e-4
    K = kinematics(vm, poly_jets(coef, t))
    Ks = [kinematics(vm, poly_jets(coef, t + s * h)) for s in (-2, -1, 1, 2)]

    dR = d5([k.R for k in Ks], h)
    omega_fd = np.array([vee(K.R[n].T @ dR[n]) for n in range(len(t))])

    def check(fd, exact, what, tol=1e-9):
        err = np.abs(fd - exact).max() / (1.0 + np.abs(exact).max())
        assert err < tol, f"{what}: finite-difference mismatch {err:.3g}"

    check(omega_fd, K.omega, "ω_b from R(t)")
    check(d5([k.omega for k in Ks], h), K.alpha, "α_b from ω_b(t)")
    check(d5([k.p for k in Ks], h), K.v, "ṗ_eb from p_eb(t)")
    check(d5([k.v for k in Ks], h), K.a, "p̈_eb from ṗ_eb(t)")
    check(d5([k.p_ec for k in Ks], h), K.v_ec, "ṗ_ec")
    check(d5([k.arm.c for k in Ks], h), K.arm.dc, "ċ from c(t)")
    check(d5([k.arm.dc for k in Ks], h), K.arm.ddc, "c̈ from ċ(t)")
    check(d5([wrap(k.rpy[:, 2] - K.rpy[:, 2]) for k in Ks], h), poly_jets(coef, t).s1[:, 3],
          "ψ̇ from the ZYX yaw of R(t)")
    # c(η) itself against the independent forward kinematics
    for n in range(len(t)):
        np.testing.assert_allclose(K.arm.c[n], com_offset(vm.desc, K.eta[n]), atol=1e-15)


# ------------------------------------------------------------------ inverse vs forward dynamics
def my_pin_state(kin, n):
    """(q, v, a) in Pinocchio's free-flyer convention, written here from the state."""
    R = kin.R[n]
    quat = Rotation.from_matrix(R).as_quat()  # x, y, z, w
    q = np.r_[kin.p[n], quat, kin.eta[n]]
    v_loc = R.T @ kin.v[n]
    w = kin.omega[n]
    # a_lin = d/dt (Rᵀ ṗ) = Rᵀ p̈ − ω × (Rᵀ ṗ)
    a = np.r_[R.T @ kin.a[n] - np.cross(w, v_loc), kin.alpha[n], kin.ddeta[n]]
    return q, np.r_[v_loc, w, kin.deta[n]], a


def trajectory_samples(vm, seed, N=12):
    rng = np.random.default_rng(seed)
    return poly_jets(random_poly(rng, vm), np.linspace(0.0, 1.0, N))


@pytest.mark.parametrize("name", PLANTS)
def test_forward_dynamics_reproduces_planned_accelerations(name):
    vm = model(name)
    data = vm.model.createData()
    worst = {"a": 0.0, "acom": 0.0, "com": 0.0, "vcom": 0.0}
    for seed in (1, 2, 3):
        st = flat_map(vm, trajectory_samples(vm, seed))
        kin, inp = st.kin, st.inp
        qs, vs, as_ = pin_states(kin)
        for n in range(kin.t.shape[0]):
            q, v, a = my_pin_state(kin, n)
            q2, v2, a2 = qs[n], vs[n], as_[n]
            assert min(np.abs(q[3:7] - q2[3:7]).max(), np.abs(q[3:7] + q2[3:7]).max()) < 1e-12
            np.testing.assert_allclose(v2, v, atol=1e-12)
            np.testing.assert_allclose(a2, a, atol=1e-11)
            tau = np.r_[0.0, 0.0, inp.f_t[n], inp.tau_b[n], inp.tau_eta[n]]
            a_fwd = pin.aba(vm.model, data, q, v, tau)
            worst["a"] = max(worst["a"], np.abs(a_fwd - a).max())
            # the whole system's CoM then moves exactly as the flat output says
            pin.centerOfMass(vm.model, data, q, v, a_fwd)
            worst["com"] = max(worst["com"], np.abs(data.com[0] - kin.p_ec[n]).max())
            worst["vcom"] = max(worst["vcom"], np.abs(data.vcom[0] - kin.v_ec[n]).max())
            worst["acom"] = max(worst["acom"], np.abs(data.acom[0] - kin.a_ec[n]).max())
    assert max(worst.values()) < 1e-8, worst


@pytest.mark.parametrize("name", PLANTS)
def test_rnea_base_force_is_along_z_b(name):
    vm = model(name)
    data = vm.model.createData()
    for seed in (4, 5):
        jets = trajectory_samples(vm, seed, N=25)
        kin = kinematics(vm, jets)
        inp = inputs(vm, kin)
        assert inp.lateral_residual.max() <= 1e-9
        assert inp.thrust_residual.max() <= 1e-9
        for n in range(kin.t.shape[0]):
            tau = pin.rnea(vm.model, data, *my_pin_state(kin, n))
            f = inp.f_t[n]
            assert np.linalg.norm(tau[:2]) <= 1e-9 * f
            assert abs(tau[2] - f) <= 1e-9 * f
            np.testing.assert_allclose(tau[3:6], inp.tau_b[n], atol=1e-9)
            np.testing.assert_allclose(tau[6:], inp.tau_eta[n], atol=1e-9)
        np.testing.assert_allclose(np.einsum("ij,nj->ni", vm.allocation, inp.rotor_thrust),
                                   np.column_stack([inp.f_t, inp.tau_b]), atol=1e-10)


# ------------------------------------------------------------------ singularities
@pytest.mark.parametrize("az", [-G, -G - 3.0, -20.0])
def test_free_fall_raises_singularity_naming_the_time(az):
    vm = model("am4dof_camera")
    jets = trajectory_samples(vm, 9, N=8)
    s2 = jets.s2.copy()
    s2[:, 2] = 0.0
    s2[5, 2] = az
    s2[6, 2] = az - 1.0  # a later bad sample: the first one is named
    bad = FlatJets(np.arange(8) * 0.125, jets.s0, jets.s1, s2, jets.s3, jets.s4)
    with pytest.raises(SingularityError, match=r"t = 0\.6250 s") as ei:
        flat_map(vm, bad)
    assert ei.value.t == pytest.approx(0.625)
    assert "free fall" in str(ei.value)
    assert isinstance(ei.value, ArithmeticError)


def test_hover_in_free_fall_is_an_error_not_nan():
    vm = model("quad_boom")
    j = hover_jets(vm, np.zeros(3), 0.0, np.zeros(0))
    s2 = j.s2.copy()
    s2[0, 2] = -G
    with pytest.raises(SingularityError, match="t = 0.0000 s"):
        kinematics(vm, FlatJets(j.t, j.s0, j.s1, s2, j.s3, j.s4))


def test_near_horizontal_thrust_stays_finite():
    vm = model("am3dof_gripper")
    jets = trajectory_samples(vm, 2, N=5)
    s2 = jets.s2.copy()
    s2[:, 2] = -G + 1e-3  # thrust 89.998° from vertical: steep but not singular
    s2[:, 0] = 30.0
    st = flat_map(vm, FlatJets(jets.t, jets.s0, jets.s1, s2, jets.s3, jets.s4))
    for x in (st.kin.R, st.kin.omega, st.kin.alpha, st.kin.p, st.kin.v, st.kin.a, st.inp.tau_b,
              st.inp.tau_eta, st.inp.rotor_thrust):
        assert np.isfinite(x).all()
    assert (st.kin.tilt < np.pi / 2).all() and (st.kin.tilt > np.pi / 2 - 1e-3).all()


# ------------------------------------------------------------------ rotation conversions
def test_quaternion_and_rpy_consistent_with_R():
    vm = model("am4dof_camera")
    kin = kinematics(vm, random_jets(np.random.default_rng(8), vm, 300, tilt_scale=12.0))
    q = kin.quat
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    assert (q[:, 3] >= 0).all()
    x, y, z, w = q.T
    Rq = np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], 1)
    np.testing.assert_allclose(Rq, kin.R, atol=1e-14)
    for n in range(0, 300, 7):
        np.testing.assert_allclose(rpy_matrix(kin.rpy[n]), kin.R[n], atol=1e-14)
        np.testing.assert_allclose(pin.Quaternion(kin.R[n]).coeffs().ravel() * np.sign(
            pin.Quaternion(kin.R[n]).w), q[n], atol=1e-14)


def test_rotation_conversions_on_all_quaternion_branches():
    rng = np.random.default_rng(4)
    Rs = [np.eye(3), Rx(np.pi), Ry(np.pi), Rz(np.pi), Rx(np.pi - 1e-9),
          Rotation.from_rotvec(np.pi * np.array([1, 1, 0]) / np.sqrt(2)).as_matrix(),
          Rotation.from_rotvec(np.pi * np.array([0, 1, 1]) / np.sqrt(2)).as_matrix(),
          Rotation.from_rotvec(3.0 * np.array([1, -2, 2]) / 3).as_matrix()]
    Rs += list(Rotation.random(200, random_state=5).as_matrix())
    Rs = np.array(Rs)
    q = rotation_to_quat(Rs)
    ref = Rotation.from_matrix(Rs).as_quat()
    ref *= np.where(ref[:, 3:4] < 0, -1.0, 1.0)
    sign = np.where(np.sum(q * ref, axis=1) < 0, -1.0, 1.0)  # w = 0: either sign is right
    np.testing.assert_allclose(q, ref * sign[:, None], atol=1e-12)
    np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), Rs, atol=1e-12)
    # rpy round trip away from gimbal lock
    rpy = np.column_stack([rng.uniform(-np.pi, np.pi, 300), rng.uniform(-1.5, 1.5, 300),
                           rng.uniform(-np.pi, np.pi, 300)])
    R = np.array([rpy_matrix(e) for e in rpy])
    np.testing.assert_allclose(R, np.array([Rz(c) @ Ry(b) @ Rx(a) for a, b, c in rpy]), atol=1e-15)
    np.testing.assert_allclose(rotation_to_rpy(R), rpy, atol=1e-12)
    np.testing.assert_allclose(Rotation.from_euler("ZYX", rpy[:, ::-1]).as_matrix(), R, atol=1e-14)


# ------------------------------------------------------------------ contracts the mutants found
@pytest.mark.parametrize("name", ["am4dof_camera", "hex_2dof_camera"])
def test_hover_inputs_are_the_static_balance_at_any_yaw(name):
    """hover_inputs (one Pinocchio RNEA at rest) against the statics by hand: f_t = m_t g along
    z_b, no lateral force, τ_b = m_t g c × e3, joints carry the fixed-base gravity torques; and a
    yaw about the gravity axis changes none of these body-frame values."""
    vm = model(name)
    d = vm.desc
    m_t = d.base.mass + sum(j.link.mass for j in d.joints)
    arm = fixed_base_arm(d)
    data = arm.createData()
    eta = 0.5 * (vm.eta_lower + vm.eta_upper) + 0.3 * (vm.eta_upper - vm.eta_lower)
    for psi in (0.0, 0.7, -2.5):
        inp = hover_inputs(vm, eta, psi)
        assert inp.f_t.shape == (1,) and inp.f_t[0] == pytest.approx(m_t * G, rel=1e-13)
        assert inp.lateral_residual[0] < 1e-14 and inp.thrust_residual[0] < 1e-14
        np.testing.assert_allclose(inp.tau_b[0], m_t * G * np.cross(com_offset(d, eta), E3),
                                   atol=1e-12)
        np.testing.assert_allclose(inp.tau_eta[0], pin.computeGeneralizedGravity(arm, data, eta),
                                   atol=1e-12)
    assert hover_jets(vm, np.zeros(3), 0.3, eta).t.shape == (1,)


def test_hover_summary_clips_the_joints_into_their_limits():
    """`amplan vehicle`'s numbers: with limits that exclude 0, η0 = the nearest limit, and the
    hover values are the statics at η0 (weight m_t g; τ_b = m_t g c(η0) × e3 by hand)."""
    text = (PLANTS_DIR / "am3dof_gripper.yaml").read_text()
    text = text.replace("lower: -0.5, upper: 2.0", "lower: 0.3, upper: 2.0", 1)
    text = text.replace("lower: -2.2, upper: 2.2", "lower: -2.2, upper: -0.4", 1)
    vm = vm_from_text(text)
    d = vm.desc
    eta0 = np.array([0.3, -0.4] + [0.0] * (vm.k - 2))
    m_t = d.base.mass + sum(j.link.mass for j in d.joints)
    s = hover_summary(vm)
    assert s["name"] == d.name and s["eta"] == pytest.approx(eta0.tolist(), abs=0)
    assert s["mass_kg"] == pytest.approx(m_t, rel=1e-14)
    assert s["hover_thrust_N"] == pytest.approx(m_t * G, rel=1e-13)
    c = com_offset(d, eta0)
    np.testing.assert_allclose(s["com_offset_m"], c, atol=1e-15)
    np.testing.assert_allclose(s["body_torque_Nm"], m_t * G * np.cross(c, E3), atol=1e-12)
    assert len(s["rotor_thrust_N"]) == len(d.rotors)
    np.testing.assert_allclose(vm.allocation @ np.array(s["rotor_thrust_N"]),
                               np.r_[m_t * G, s["body_torque_Nm"]], atol=1e-12)
    arm = fixed_base_arm(d)
    grav = pin.computeGeneralizedGravity(arm, arm.createData(), eta0)
    assert list(s["joint_torque_Nm"]) == list(d.joint_names)
    np.testing.assert_allclose(list(s["joint_torque_Nm"].values()), grav, atol=1e-12)


@pytest.mark.parametrize("name", ["am3dof_gripper", "hex_2dof_camera"])
def test_pinocchio_backend_is_rnea_of_the_state(name):
    """backend="pinocchio" (the oracle the planner's vdyn RNEA is built against): per-sample
    Pinocchio RNEA of (q, v, a) written here from the state; and the residuals are those of the
    base force it returns."""
    vm = model(name)
    data = vm.model.createData()
    kin = kinematics(vm, trajectory_samples(vm, 11, N=7))
    inp = inputs(vm, kin, backend="pinocchio")
    ref = inputs(vm, kin)
    for n in range(7):
        tau = pin.rnea(vm.model, data, *my_pin_state(kin, n))
        np.testing.assert_allclose(inp.tau_b[n], tau[3:6], atol=1e-10)
        np.testing.assert_allclose(inp.tau_eta[n], tau[6:], atol=1e-10)
        f = kin.f_t[n]
        assert inp.lateral_residual[n] == pytest.approx(np.hypot(tau[0], tau[1]) / f, abs=1e-15)
        assert inp.thrust_residual[n] == pytest.approx(abs(tau[2] - f) / f, abs=1e-15)
    np.testing.assert_allclose(inp.rotor_thrust, ref.rotor_thrust, atol=1e-9)
    with pytest.raises(ValueError, match="'pinochio'.*vdyn"):
        inputs(vm, kin, backend="pinochio")


@pytest.mark.parametrize("backend", ["vdyn", "pinocchio"])
def test_residuals_measure_an_acceleration_the_thrust_cannot_give(backend):
    """Shift the whole vehicle's acceleration by δ (arm motion unchanged): the base must then
    push m_t δ more. Across z_b the thrust cannot, so the lateral residual is m_t |δ⊥| / f_t;
    along z_b the mismatch with the flat f_t is m_t |δ·z_b| / f_t (Newton for the whole body)."""
    vm = model("am4dof_camera")
    kin = kinematics(vm, trajectory_samples(vm, 12, N=6))
    zb = kin.R[:, :, 2]
    xb = kin.R[:, :, 0]
    delta = 0.3 * xb + 0.2 * zb   # m/s², in E
    inp = inputs(vm, dataclasses.replace(kin, a=kin.a + delta), backend=backend)
    np.testing.assert_allclose(inp.lateral_residual, vm.m_t * 0.3 / kin.f_t, rtol=1e-9)
    np.testing.assert_allclose(inp.thrust_residual, vm.m_t * 0.2 / kin.f_t, rtol=1e-9)


def test_a_given_arm_is_the_one_used():
    """kinematics/flat_map with `arm` (precomputed c(η), ċ, c̈, without a chain state): the base
    sits at p_ec − R c of the given arm (here c of another joint vector, from the independent
    forward kinematics), and the inverse dynamics without a cached chain equal the cached ones."""
    vm = model("am3dof_gripper")
    jets = trajectory_samples(vm, 13, N=5)
    own = flat_map(vm, jets)
    arm = ArmJets(own.kin.arm.c, own.kin.arm.dc, own.kin.arm.ddc, None)
    given = flat_map(vm, jets, arm)
    for x, y in ((given.kin.p, own.kin.p), (given.kin.a, own.kin.a),
                 (given.inp.tau_b, own.inp.tau_b), (given.inp.tau_eta, own.inp.tau_eta)):
        np.testing.assert_allclose(x, y, atol=1e-12)
    other = 0.5 * (vm.eta_lower + vm.eta_upper) + 0.2
    c = np.tile(com_offset(vm.desc, other), (5, 1))
    zero = np.zeros_like(c)
    kin = kinematics(vm, jets, ArmJets(c, zero, zero, None))
    np.testing.assert_allclose(kin.p, jets.s0[:, :3] - np.einsum("nij,nj->ni", kin.R, c),
                               atol=1e-14)
    st = flat_map(vm, jets, ArmJets(c, zero, zero, None))
    np.testing.assert_allclose(st.kin.p, kin.p, atol=0)


def test_non_finite_jets_name_the_first_bad_sample():
    vm = model("am4dof_camera")
    jets = trajectory_samples(vm, 9, N=6)
    s4 = jets.s4.copy()
    s4[3, 5] = np.nan        # the joint snap of sample 3 only
    s4[4, 0] = np.inf
    bad = FlatJets(np.arange(6) * 0.25, jets.s0, jets.s1, jets.s2, jets.s3, s4)
    with pytest.raises(SingularityError) as ei:
        kinematics(vm, bad)
    assert ei.value.t == 0.75
    assert str(ei.value) == ("flatness map singular at t = 0.7500 s: non-finite flat outputs "
                             "(NaN or inf in σ-jets)")


def test_free_fall_message_and_tolerance():
    """Free fall is p̈_z + g ≤ FREE_FALL_TOL·g (1e-6 g, ~1e-5 m/s²): half of it is refused with
    the value in the message, twice of it is still planned (steep, not singular)."""
    vm = model("quad_boom")
    j = hover_jets(vm, np.zeros(3), 0.0, np.zeros(0))
    s2 = j.s2.copy()
    s2[0, 0] = 1.0
    s2[0, 2] = -G + 0.5e-6 * G
    with pytest.raises(SingularityError) as ei:
        kinematics(vm, FlatJets(j.t, j.s0, j.s1, s2, j.s3, j.s4))
    az = s2[0, 2] + G
    assert str(ei.value) == ("flatness map singular at t = 0.0000 s: free fall / tilt ≥ π/2 "
                             f"(p̈_z + g = {az:.4g} m/s² ≤ 0: the thrust cannot point up)")
    s2[0, 2] = -G + 2e-6 * G
    kin = kinematics(vm, FlatJets(j.t, j.s0, j.s1, s2, j.s3, j.s4))
    assert np.isfinite(kin.R).all() and kin.tilt[0] == pytest.approx(np.pi / 2, abs=1e-4)
