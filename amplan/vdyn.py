"""Vectorized kinematics and inverse dynamics of amplan's vehicles, over N samples at once (numpy).

The vehicles amplan builds (vehicle/model.py) are a free-flying base with a serial arm: joint j's
parent is joint j − 1 (joint 0's is the base), each joint revolute or prismatic about an
arbitrary unit axis, with an arbitrary fixed origin (R0_j, p0_j) in its parent's frame, and one
rigid link per joint. This module computes, for N samples of (η, η̇, η̈) at once:

- forward kinematics in the base frame B: every joint frame (R (N, 3, 3), p (N, 3)), the tool,
- the vehicle's CoM offset c(η) in B and its B-frame time derivatives ċ, c̈ (what Pinocchio's
  ``centerOfMass(q, v, a)`` gives with the base held at the origin, level),
- the floating-base inverse dynamics (what Pinocchio's ``rnea`` gives with a free-flyer root):
  the base wrench in B about the base origin [f (3), τ (3)] followed by the joint efforts.

The recursion is the classical Newton–Euler one, written in the coordinates of B (a frame that
moves, but every vector of one instant is expressed in it): each link's angular velocity and
acceleration relative to B, and the position, velocity and acceleration of its CoM relative to
B, are propagated out along the chain; the absolute quantities follow from the base's ω_b, α_b
and the classical acceleration of the base origin; Newton and Euler give each link's wrench
about the base origin, and suffix sums along the chain give the joint efforts (projection on the
joint axis of the moment about the joint origin, or of the force for a prismatic joint) and the
base wrench. Gravity enters as an upward acceleration of the base, as in Pinocchio.

Pinocchio's free-flyer conventions (vehicle/model.py): v = [v_b (base-origin velocity in B), ω_b,
η̇]; a = [a_b, α_b, η̈] with a_b = d/dt v_b (derivative of the local twist), so the classical
acceleration of the base origin in B is a_b + ω_b × v_b. ``rnea_pinocchio`` takes (q, v, a) in
that convention; ``rnea`` takes the classical acceleration directly (what the flatness map has).
Shapes: vectors (N, 3), rotations (N, 3, 3), joint arrays (N, k). Units SI.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

G = 9.80665  # m/s², the same as vehicle.description.G (ARCHITECTURE.md)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of 3-vectors stored column-wise: a, b of shape (3, N) (either may be a
    constant (3,)) → (3, N)."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def rot(R: np.ndarray, x: np.ndarray) -> np.ndarray:
    """R x per sample: R (3, 3, N), x (3, N) or a constant (3,) → (3, N)."""
    return np.einsum("ijn,jn->in" if x.ndim == 2 else "ijn,j->in", R, x)


def rot_t(R: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Rᵀ x per sample: R (3, 3, N), x (3, N) → (3, N)."""
    return np.einsum("jin,jn->in", R, x)


def matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A B per sample: (3, 3, N) × (3, 3, N) → (3, 3, N)."""
    return np.einsum("ikn,kjn->ijn", A, B)


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a · b per sample: (3, N) × (3, N) → (N,)."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    """Unit quaternions (N, 4) as (x, y, z, w) → rotation matrices (N, 3, 3)."""
    x, y, z, w = quat[:, 0], quat[:, 1], quat[:, 2], quat[:, 3]
    R = np.empty((quat.shape[0], 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - z * w)
    R[:, 0, 2] = 2 * (x * z + y * w)
    R[:, 1, 0] = 2 * (x * y + z * w)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - x * w)
    R[:, 2, 0] = 2 * (x * z - y * w)
    R[:, 2, 1] = 2 * (y * z + x * w)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R


@dataclass(frozen=True, eq=False)
class _JointData:
    revolute: bool
    axis: np.ndarray        # (3,) unit axis in the joint frame
    R0: np.ndarray          # (3, 3) joint origin rotation in the parent frame
    p0: np.ndarray          # (3,) joint origin translation in the parent frame
    R0a: np.ndarray         # R0 @ axis
    R0K: np.ndarray         # R0 @ [axis]×: R0 E(q) = R0 + sin q R0K + (1 − cos q) R0K2 (Rodrigues)
    R0K2: np.ndarray        # R0 @ [axis]×²
    mass: float
    com: np.ndarray         # (3,) link CoM in the joint frame
    inertia: np.ndarray     # (3, 3) about the CoM, joint frame


@dataclass(frozen=True, eq=False)
class ChainState:
    """Arm state relative to B at N samples, in B coordinates, stored column-wise (3, N).

    For joint j: R[j] (3, 3, N), p[j] (3, N) its frame after its motion; u[j] (3, N) its axis;
    w[j], dw[j] (3, N) the angular velocity and acceleration of link j relative to B (the
    derivative taken in B); r[j], dr[j], ddr[j] (3, N) the position, velocity and acceleration
    of link j's CoM relative to B. c, dc, ddc (3, N): the whole vehicle's CoM offset and its
    derivatives. The velocity and acceleration lists are None when only positions were asked for.
    """

    R: list
    p: list
    u: list
    w: list | None
    dw: list | None
    r: list
    dr: list | None
    ddr: list | None
    c: np.ndarray
    dc: np.ndarray | None
    ddc: np.ndarray | None


class VDyn:
    """Vectorized kinematics and dynamics of one vehicle description (built from the
    description alone, independently of the Pinocchio model; tests/test_vdyn.py compares them).

    The column-wise methods (``chain``, ``rnea``) take and return (3, N) / (k, N) arrays; the
    row-wise wrappers (``com_jets``, ``tool``, ``rnea_pinocchio`` …) take (N, k) and return (N, 3).
    """

    def __init__(self, desc):
        b = desc.base
        self.k = desc.k
        self.base_mass = float(b.mass)
        self.base_com = np.asarray(b.com, dtype=float)
        self.base_inertia = np.asarray(b.inertia, dtype=float)
        self.joints: list[_JointData] = []
        for j in desc.joints:
            a = np.asarray(j.axis, dtype=float)
            a = a / np.linalg.norm(a)  # as Pinocchio's unaligned joints do
            K = _skew(a)
            R0 = np.asarray(j.origin_R, dtype=float)
            self.joints.append(_JointData(
                j.kind == "revolute", a, R0, np.asarray(j.origin_p, dtype=float), R0 @ a,
                R0 @ K, R0 @ K @ K, float(j.link.mass), np.asarray(j.link.com, dtype=float),
                np.asarray(j.link.inertia, dtype=float)))
        self.m_t = self.base_mass + sum(jd.mass for jd in self.joints)
        t = desc.tool
        self.tool_parent = int(t.parent)
        self.tool_R = np.asarray(t.origin_R, dtype=float)
        self.tool_p = np.asarray(t.origin_p, dtype=float)

    # ------------------------------------------------------------------ kinematics (column-wise)
    def chain(self, eta: np.ndarray, deta: np.ndarray | None = None,
              ddeta: np.ndarray | None = None) -> ChainState:
        """Forward kinematics of the arm in B from eta (k, N); with deta, ddeta (k, N) also the
        velocities and accelerations relative to B."""
        eta = np.asarray(eta, dtype=float)
        N = eta.shape[1]
        moving = deta is not None
        Rs, ps, us, ws, dws, rs, drs, ddrs = [], [], [], [], [], [], [], []
        csum = np.repeat((self.base_mass * self.base_com)[:, None], N, axis=1)
        dcsum = np.zeros((3, N)) if moving else None
        ddcsum = np.zeros((3, N)) if moving else None
        Rp = pp = wp = dwp = dpp = ddpp = None  # parent: None is the base (R = I, p = 0, at rest)
        for j, jd in enumerate(self.joints):
            q = eta[j]
            if jd.revolute:
                QE = (jd.R0[:, :, None] + jd.R0K[:, :, None] * np.sin(q)
                      + jd.R0K2[:, :, None] * (1.0 - np.cos(q)))
            if Rp is None:
                u = np.repeat(jd.R0a[:, None], N, axis=1)
                R = QE if jd.revolute else np.repeat(jd.R0[:, :, None], N, axis=2)
                d = np.repeat(jd.p0[:, None], N, axis=1)
            else:
                u = rot(Rp, jd.R0a)
                R = matmul(Rp, QE) if jd.revolute else np.einsum("ikn,kj->ijn", Rp, jd.R0)
                d = rot(Rp, jd.p0)
            if not jd.revolute:
                d = d + u * q
            p = d if pp is None else pp + d
            e = rot(R, jd.com)
            r = p + e
            Rs.append(R)
            ps.append(p)
            us.append(u)
            rs.append(r)
            csum += jd.mass * r
            if moving:
                qd, qdd = deta[j], ddeta[j]
                if wp is None:  # the parent is the base: at rest relative to B
                    if jd.revolute:
                        w, dw = u * qd, u * qdd
                        dp = ddp = np.zeros((3, N))
                    else:
                        w = dw = np.zeros((3, N))
                        dp, ddp = u * qd, u * qdd
                else:
                    wxd = cross(wp, d)
                    dp = dpp + wxd
                    ddp = ddpp + cross(dwp, d) + cross(wp, wxd)
                    if jd.revolute:
                        w = wp + u * qd
                        dw = dwp + u * qdd + cross(wp, u) * qd
                    else:
                        w, dw = wp, dwp
                        dp = dp + u * qd
                        ddp = ddp + (2.0 * qd) * cross(wp, u) + u * qdd
                wxe = cross(w, e)
                dr = dp + wxe
                ddr = ddp + cross(dw, e) + cross(w, wxe)
                ws.append(w)
                dws.append(dw)
                drs.append(dr)
                ddrs.append(ddr)
                dcsum += jd.mass * dr
                ddcsum += jd.mass * ddr
                wp, dwp, dpp, ddpp = w, dw, dp, ddp
            Rp, pp = R, p
        inv = 1.0 / self.m_t
        if not moving:
            return ChainState(Rs, ps, us, None, None, rs, None, None, csum * inv, None, None)
        return ChainState(Rs, ps, us, ws, dws, rs, drs, ddrs, csum * inv, dcsum * inv,
                          ddcsum * inv)

    # ------------------------------------------------------------------ inverse dynamics
    def rnea(self, omega: np.ndarray, alpha: np.ndarray, acc0: np.ndarray,
             state: ChainState) -> np.ndarray:
        """Floating-base inverse dynamics, column-wise: (6 + k, N) = [f_b, τ_b, τ_η].

        omega, alpha (3, N): ω_b, α_b of the base in B. acc0 (3, N): the classical acceleration
        of the base origin in B plus gravity, Rᵀ(p̈_eb + g e3). state: the ChainState of
        (η, η̇, η̈) with velocities. f_b, τ_b: the wrench on the base in B about the base origin
        (Pinocchio's free-flyer τ[:6]); τ_η: the joint efforts.
        """
        N = omega.shape[1]
        out = np.empty((6 + self.k, N))
        cb, mb, Ib = self.base_com, self.base_mass, self.base_inertia
        wxcb = cross(omega, cb)
        Fb = mb * (acc0 + cross(alpha, cb) + cross(omega, wxcb))
        Nb = cross(cb, Fb) + Ib @ alpha + cross(omega, Ib @ omega)
        SF = SN = None
        for j in range(self.k - 1, -1, -1):
            jd = self.joints[j]
            r, R = state.r[j], state.R[j]
            wxr = cross(omega, r)
            F = jd.mass * (acc0 + cross(alpha, r) + cross(omega, wxr + 2.0 * state.dr[j])
                           + state.ddr[j])
            wj = state.w[j]
            W = omega + wj
            dW = alpha + state.dw[j] + cross(omega, wj)
            Wl, dWl = rot_t(R, W), rot_t(R, dW)
            Nl = jd.inertia @ dWl + cross(Wl, jd.inertia @ Wl)
            Nj = cross(r, F) + rot(R, Nl)
            SF = F if SF is None else SF + F
            SN = Nj if SN is None else SN + Nj
            if jd.revolute:
                out[6 + j] = dot(state.u[j], SN - cross(state.p[j], SF))
            else:
                out[6 + j] = dot(state.u[j], SF)
        out[:3] = Fb if SF is None else Fb + SF
        out[3:6] = Nb if SN is None else Nb + SN
        return out

    # ------------------------------------------------------------------ row-wise wrappers
    def com(self, eta: np.ndarray) -> np.ndarray:
        """c(η) in B: eta (N, k) → (N, 3)."""
        return self.chain(np.asarray(eta, dtype=float).T).c.T

    def com_jets(self, eta, deta, ddeta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """c(η), ċ, c̈ in B (derivatives taken in B): (N, k) inputs → three (N, 3)."""
        st = self.chain(np.asarray(eta, dtype=float).T, np.asarray(deta, dtype=float).T,
                        np.asarray(ddeta, dtype=float).T)
        return st.c.T, st.dc.T, st.ddc.T

    def com_jacobian(self, eta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """c(η) (N, 3) and ∂c/∂η (N, 3, k) for eta (N, k)."""
        st = self.chain(np.asarray(eta, dtype=float).T)
        N = st.c.shape[1]
        J = np.empty((3, self.k, N))
        sub_m, sub_mr = 0.0, np.zeros((3, N))
        for j in range(self.k - 1, -1, -1):
            jd = self.joints[j]
            sub_m += jd.mass
            sub_mr = sub_mr + jd.mass * st.r[j]
            J[:, j] = cross(st.u[j], sub_mr - sub_m * st.p[j]) if jd.revolute else st.u[j] * sub_m
        return st.c.T, np.transpose(J, (2, 0, 1)) / self.m_t

    def frames(self, eta: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Each joint frame in B for eta (N, k): list of k (R (N, 3, 3), p (N, 3))."""
        st = self.chain(np.asarray(eta, dtype=float).T)
        return [(np.transpose(R, (2, 0, 1)), p.T) for R, p in zip(st.R, st.p)]

    def tool(self, eta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool pose in B for eta (N, k): R_bt (N, 3, 3), p_bt (N, 3)."""
        eta = np.asarray(eta, dtype=float)
        N = eta.shape[0]
        if self.tool_parent < 0:
            return (np.repeat(self.tool_R[None], N, axis=0), np.repeat(self.tool_p[None], N, axis=0))
        st = self.chain(eta.T)
        R, p = st.R[self.tool_parent], st.p[self.tool_parent]
        Rt = np.einsum("ikn,kj->nij", R, self.tool_R)
        return Rt, (p + rot(R, self.tool_p)).T

    def rnea_pinocchio(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Inverse dynamics with (q, v, a) in Pinocchio's free-flyer convention: shapes
        (N, 7 + k), (N, 6 + k), (N, 6 + k) → (N, 6 + k), equal to
        ``pin.rnea(model, data, q[i], v[i], a[i])`` for every i (unit quaternions)."""
        R = quat_to_matrix(q[:, 3:7])
        vb, w = v[:, :3].T, v[:, 3:6].T
        k = self.k
        # classical acceleration of the base origin in B = a_b + ω × v_b; gravity: Rᵀ g e3
        acc0 = a[:, :3].T + cross(w, vb) + G * R[:, 2, :].T
        st = self.chain(q[:, 7:7 + k].T, v[:, 6:6 + k].T, a[:, 6:6 + k].T)
        return self.rnea(w, a[:, 3:6].T, acc0, st).T
