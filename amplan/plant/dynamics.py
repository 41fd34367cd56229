"""Forward dynamics of the aerial manipulator, derived symbolically with CasADi.

This is the plant's half of the project's "two independent paths for the physics": it never
calls Pinocchio. The equations of motion of paper eq. (1) are obtained from the
Lagrange–d'Alembert principle written in quasi-velocities (Kane's form of it, which avoids the
Euler-angle singularity of the paper's q = [p, ξ, η]):

    Σ_a  J_vaᵀ (m_a a_a − F_a) + J_ωaᵀ (I_a ω̇_a + ω_a × I_a ω_a − τ_a) = 0,

summed over the rigid bodies a = 0 (rotor body) … k (arm links), where v_a = J_va(q) ν is the
world velocity of body a's CoM, ω_a = J_ωa(q) ν its angular velocity in its own frame, and
ν = [v (base-origin velocity in E, 3), ω_b (body rates in B, 3), η̇ (k)]. With
a_a = J_va ν̇ + b_va and ω̇_a = J_ωa ν̇ + b_ωa this is

    M(q) ν̇ = Q(q, f, τ_η) − h(q, ν),
    M = Σ m_a J_vaᵀ J_va + J_ωaᵀ I_a J_ωa,
    h = Σ m_a J_vaᵀ b_va + J_ωaᵀ (I_a b_ωa + ω_a × I_a ω_a),

and ν̇ = M⁻¹ (Q − h) is solved symbolically (`casadi.solve`). M is the Hessian of the kinetic
energy T = ½ Σ m_a ‖v_a‖² + ω_aᵀ I_a ω_a with respect to ν (checked in the tests). The
generalized forces Q collect gravity −m_a g e3 at every CoM, each rotor thrust f_i R e3 applied
at its position r_i (so offsets produce torques), each rotor's reaction torque
−spin_i·moment_ratio·f_i about z_b, and the joint efforts τ_η (they act on η̇ directly).

State (contract of the FMU): x = [p (3, m, E), quat (4, x y z w, R_eb), v (3, m/s, E),
ω_b (3, rad/s, B), η (k, rad | m), η̇ (k)]. Rotor thrusts f (2n, N) are the actual thrusts after
the first-order lag, which the C wrapper integrates analytically.

Frames follow amplan.vehicle: the base frame B is the rotor body's geometric centre (FLU), each
joint frame is placed by (origin_R, origin_p) in its parent's frame and then moved by the joint
(rotation about / translation along `axis`), and a link's CoM and inertia are in its joint frame.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from ..vehicle.types import G, VehicleDescription

log = logging.getLogger(__name__)

#: Parameters per rigid body, in this order: mass, com x y z, inertia xx yy zz xy xz yz.
BODY_FIELDS = ("mass", "com[1]", "com[2]", "com[3]", "inertia[1,1]", "inertia[2,2]",
               "inertia[3,3]", "inertia[1,2]", "inertia[1,3]", "inertia[2,3]")
_INERTIA_IDX = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


@dataclass(frozen=True)
class ModelParameter:
    """One physical parameter of the symbolic model: structured FMI name, SI unit, default."""

    name: str
    unit: str
    default: float
    description: str


@dataclass(frozen=True, eq=False)
class PlantFunctions:
    """The CasADi functions of one vehicle's plant.

    dyn(x (13+2k), f (2n), tau (k), P (n_p)) -> xdot (13+2k): state derivative; its slices
        [7:10], [10:13], [13+k:] are the base acceleration p̈ (E, m/s²), ω̇_b (B, rad/s²), η̈.
    out(x, P) -> (p_tool (3, m, E), R_tool (3×3 flattened column-major, R_et), T (J), V (J)).
    gravity(x, P) -> Q_g (6+k): generalized gravity force (used for the hover start values).
    mass_matrix(x, P) -> M (6+k × 6+k), kinetic(x, P) -> T: for tests.
    rotor_map (6+k × 2n): generalized force per newton of each rotor at B = E (level base).
    """

    k: int
    n_rotors: int
    dyn: object
    out: object
    gravity: object
    mass_matrix: object
    kinetic: object
    parameters: tuple[ModelParameter, ...]
    rotor_positions: np.ndarray
    rotor_spins: np.ndarray
    rotor_map: np.ndarray = field(repr=False)

    @property
    def nx(self) -> int:
        return 13 + 2 * self.k

    @property
    def param_defaults(self) -> np.ndarray:
        return np.array([p.default for p in self.parameters])


def _skew(ca, w):
    return ca.vertcat(ca.horzcat(0, -w[2], w[1]),
                      ca.horzcat(w[2], 0, -w[0]),
                      ca.horzcat(-w[1], w[0], 0))


def _axis_rotation(ca, axis: np.ndarray, angle):
    """Rodrigues: rotation by `angle` (SX) about the constant unit `axis` (3,)."""
    a = np.asarray(axis, float)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return ca.DM(np.eye(3)) + ca.sin(angle) * ca.DM(K) + (1 - ca.cos(angle)) * ca.DM(K @ K)


def quat_to_rot(ca, q):
    """R_eb of a unit quaternion q = (x, y, z, w) (SX, 4) as a 3×3 SX."""
    x, y, z, w = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
        ca.horzcat(2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
        ca.horzcat(2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)))


def _body_params(prefix: str, body, label: str) -> list[ModelParameter]:
    I = np.asarray(body.inertia, float)
    vals = [body.mass, *np.asarray(body.com, float)] + [I[i, j] for i, j in _INERTIA_IDX]
    units = ["kg", "m", "m", "m"] + ["kg.m2"] * 6
    descr = ["mass", "CoM x", "CoM y", "CoM z", "inertia Ixx about the CoM",
             "inertia Iyy about the CoM", "inertia Izz about the CoM", "inertia Ixy about the CoM",
             "inertia Ixz about the CoM", "inertia Iyz about the CoM"]
    return [ModelParameter(f"{prefix}.{f}", u, float(v), f"{label}: {d}")
            for f, u, v, d in zip(BODY_FIELDS, units, vals, descr)]


def model_parameters(desc: VehicleDescription) -> tuple[ModelParameter, ...]:
    """The symbolic model's parameter vector P, in order (FMI names, SI units, defaults)."""
    params = _body_params("base", desc.base, f"rotor body '{desc.base.name}' (in B)")
    for i, j in enumerate(desc.joints):
        params += _body_params(f"link[{i + 1}]", j.link,
                               f"link '{j.link.name}' of joint '{j.name}' (in the joint frame)")
    params.append(ModelParameter("moment_ratio", "m", float(desc.moment_ratio),
                                 "rotor yaw reaction torque per newton of thrust (c_m / c_f)"))
    return tuple(params)


def _body_of(ca, P, i: int):
    """(mass, CoM (3), inertia (3×3)) of rigid body i from the parameter vector P (SX)."""
    b = P[10 * i:10 * i + 10]
    I = ca.vertcat(ca.horzcat(b[4], b[7], b[8]), ca.horzcat(b[7], b[5], b[9]),
                   ca.horzcat(b[8], b[9], b[6]))
    return b[0], b[1:4], I


def _arm_frames(ca, desc: VehicleDescription, eta) -> list:
    """Arm forward kinematics in B: (R_bi, p_bi) of B, then of each joint frame after its
    motion (SX)."""
    frames = [(ca.SX.eye(3), ca.SX.zeros(3))]
    for i, j in enumerate(desc.joints):
        Rp, pp = frames[i]  # parent: B for the first joint, else the previous joint frame
        Ro, po = ca.DM(j.origin_R), ca.DM(j.origin_p)
        if j.kind == "revolute":
            Ri = Rp @ Ro @ _axis_rotation(ca, j.axis, eta[i])
            pi = pp + Rp @ po
        else:
            Ri = Rp @ Ro
            pi = pp + Rp @ (po + Ro @ ca.DM(j.axis) * eta[i])
        frames.append((Ri, pi))
    return frames


def _body_sums(ca, k: int, P, x, Rs, frames):
    """Σ over the bodies of the mass matrix M, the bias h, the gravity force Q_g and the
    energies T, V (module docstring), with R_eb the free matrix Rs (SX)."""
    v, w = x[7:10], x[10:13]
    eta, deta = x[13:13 + k], x[13 + k:13 + 2 * k]
    nu = ca.vertcat(v, w, deta)
    gvec = ca.DM([0.0, 0.0, -G])
    n_nu = 6 + k
    M, h, Qg = ca.SX.zeros(n_nu, n_nu), ca.SX.zeros(n_nu), ca.SX.zeros(n_nu)
    T = V = 0
    wdot_R = Rs @ _skew(ca, w)
    for a in range(k + 1):
        m, com, I = _body_of(ca, P, a)
        Ra, pa = frames[a]
        c = pa + Ra @ com                       # CoM of body a in B
        dc = ca.jtimes(c, eta, deta) if k else ca.SX.zeros(3)
        va = v + Rs @ (ca.cross(w, c) + dc)     # CoM velocity in E
        if a == 0 or k == 0:
            wa = Ra.T @ w
        else:
            dRa = ca.reshape(ca.jtimes(ca.vec(Ra), eta, deta), 3, 3)
            S = Ra.T @ dRa
            wa = Ra.T @ w + ca.vertcat(S[2, 1], S[0, 2], S[1, 0])
        Jv = ca.jacobian(va, nu)
        Jw = ca.jacobian(wa, nu)
        qdot_dir = ca.vertcat(ca.vec(wdot_R), deta)
        bv = ca.jtimes(va, ca.vertcat(ca.vec(Rs), eta), qdot_dir)
        bw = ca.jtimes(wa, eta, deta) if k else ca.SX.zeros(3)
        Iw = I @ wa
        M += m * (Jv.T @ Jv) + Jw.T @ I @ Jw
        h += m * (Jv.T @ bv) + Jw.T @ (I @ bw + ca.cross(wa, Iw))
        Qg += Jv.T @ (m * gvec)
        T += 0.5 * (m * ca.dot(va, va) + ca.dot(wa, Iw))
        V += m * G * (x[2] + (Rs @ c)[2])
    return M, h, Qg, T, V


def _rotor_columns(ca, desc: VehicleDescription, k: int, x, Rs, kappa):
    """Generalized force per newton of each rotor: thrust f_i R e3 at r_i (partial velocity of
    the point v + R(ω × r_i)) and the reaction torque −spin_i κ f_i e3 on the rotor body.
    Returns (columns (list of SX), positions (2n, 3), spins (2n,))."""
    v, w = x[7:10], x[10:13]
    nu = ca.vertcat(v, w, x[13 + k:13 + 2 * k])
    e3 = ca.DM([0.0, 0.0, 1.0])
    pos = np.array([r.position for r in desc.rotors], float)
    spin = np.array([r.spin for r in desc.rotors], float)
    cols = []
    for i in range(desc.n_rotors):
        Jr = ca.jacobian(v + Rs @ ca.cross(w, ca.DM(pos[i])), nu)
        cols.append(Jr.T @ (Rs @ e3)
                    + ca.vertcat(ca.DM.zeros(3), -spin[i] * kappa * e3, ca.DM.zeros(k)))
    return cols, pos, spin


def build_functions(desc: VehicleDescription) -> PlantFunctions:
    """Derive the forward dynamics of `desc` symbolically (see the module docstring)."""
    import casadi as ca

    k, nr = desc.k, desc.n_rotors
    params = model_parameters(desc)
    P = ca.SX.sym("P", len(params))
    x = ca.SX.sym("x", 13 + 2 * k)
    f = ca.SX.sym("f", nr)
    tau = ca.SX.sym("tau", k)
    quat, v, w, deta = x[3:7], x[7:10], x[10:13], x[13 + k:13 + 2 * k]
    Rs = ca.SX.sym("R", 3, 3)  # R_eb as a free matrix; Ṙ = R ω̂ gives the bias terms
    frames = _arm_frames(ca, desc, x[13:13 + k])
    M, h, Qg, T, V = _body_sums(ca, k, P, x, Rs, frames)
    rotor_cols, pos, spin = _rotor_columns(ca, desc, k, x, Rs, P[len(params) - 1])
    Qf = ca.SX.zeros(6 + k)
    for i in range(nr):
        Qf += rotor_cols[i] * f[i]
    Q = Qg + Qf + ca.vertcat(ca.DM.zeros(6), tau)
    nudot = ca.solve(M, Q - h)
    qdot = 0.5 * ca.vertcat(quat[3] * w + ca.cross(quat[0:3], w), -ca.dot(quat[0:3], w))
    xdot_R = ca.vertcat(v, qdot, nudot[0:6], deta, nudot[6:])
    t = desc.tool  # tool pose
    Rp, pp = frames[0] if t.parent < 0 else frames[t.parent + 1]
    R_bt = Rp @ ca.DM(t.origin_R)
    p_bt = pp + Rp @ ca.DM(t.origin_p)
    R_of_q = quat_to_rot(ca, quat)

    def on_state(*exprs):
        return [ca.substitute(e, ca.vec(Rs), ca.vec(R_of_q)) for e in exprs]

    xdot, Mq, Qgq, Tq, Vq = on_state(xdot_R, M, Qg, T, V)
    p_t, R_t = on_state(x[0:3] + Rs @ p_bt, Rs @ R_bt)
    opts = {"cse": True}
    dyn = ca.Function("amplan_dyn", [x, f, tau, P], [xdot], ["x", "f", "tau", "P"], ["xdot"], opts)
    out = ca.Function("amplan_out", [x, P], [p_t, ca.vec(R_t), Tq, Vq],
                      ["x", "P"], ["p_tool", "R_tool", "T", "V"], opts)
    rotor_fn = ca.Function("rotor_map", [Rs, P], [ca.horzcat(*rotor_cols)])
    rotor_map = np.array(rotor_fn(np.eye(3), [p.default for p in params]))
    log.debug("plant dynamics for %s: %d states, %d rotors, %d parameters, %d SX ops",
              desc.name, 13 + 2 * k, nr, len(params), dyn.n_instructions())
    return PlantFunctions(k=k, n_rotors=nr, dyn=dyn, out=out,
                          gravity=ca.Function("gravity", [x, P], [Qgq]),
                          mass_matrix=ca.Function("mass_matrix", [x, P], [Mq]),
                          kinetic=ca.Function("kinetic", [x, P], [Tq]), parameters=params,
                          rotor_positions=pos, rotor_spins=spin, rotor_map=rotor_map)


def default_joint_positions(desc: VehicleDescription) -> np.ndarray:
    """η0 = 0 clipped to the joint limits, shape (k,)."""
    lo = np.array([j.lower for j in desc.joints], float)
    hi = np.array([j.upper for j in desc.joints], float)
    return np.clip(np.zeros(desc.k), lo, hi)


def hover_start(fns: PlantFunctions, eta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Level rest state at the origin with joints at η, and the inputs that hold it.

    Returns (x0 (13+2k), rotor thrusts (2n, N), joint efforts (k, N·m | N)): the rotor thrusts are
    the minimum-norm solution of the rotor part of Q_g + B f = 0 (the allocation pseudo-inverse),
    from this module's own model, so the FMU's defaults hover without any planner code.
    """
    k = fns.k
    x0 = np.zeros(fns.nx)
    x0[6] = 1.0
    x0[13:13 + k] = eta
    qg = np.array(fns.gravity(x0, fns.param_defaults)).ravel()
    B = fns.rotor_map[2:6]  # rows f_z, τx, τy, τz of the base (level): the allocation matrix
    f = np.linalg.pinv(B) @ (-qg[2:6])
    return x0, f, -qg[6:]
