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

from ..rotations import quat_to_matrix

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


def cumsum_links(x: np.ndarray, reverse: bool = False) -> np.ndarray:
    """Cumulative sum over the link axis of (3, k, N) (from the base, or from the tip with
    `reverse`). A loop of k additions: numpy's cumsum is slow along a middle axis."""
    out = np.empty_like(x)
    k = x.shape[1]
    order = range(k - 1, -1, -1) if reverse else range(k)
    prev = None
    for j in order:
        if prev is None:
            out[:, j] = x[:, j]
        else:
            np.add(out[:, prev], x[:, j], out=out[:, j])
        prev = j
    return out


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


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
    """Arm state relative to B at N samples, in B coordinates, stacked over the k joints.

    R (3, 3, k, N), p (3, k, N): each joint frame after its motion; u (3, k, N): each joint axis;
    w, dw (3, k, N): angular velocity and acceleration of each link relative to B (derivatives
    taken in B); r, dr, ddr (3, k, N): position, velocity and acceleration of each link's CoM
    relative to B. c, dc, ddc (3, N): the whole vehicle's CoM offset and its derivatives.
    The velocity and acceleration fields are None when only positions were asked for.
    """

    R: np.ndarray
    p: np.ndarray
    u: np.ndarray
    w: np.ndarray | None
    dw: np.ndarray | None
    r: np.ndarray
    dr: np.ndarray | None
    ddr: np.ndarray | None
    c: np.ndarray
    dc: np.ndarray | None
    ddc: np.ndarray | None
    aux: dict | None = None  # intermediates a velocity-level state keeps for `accelerate`


class VDyn:
    """Vectorized kinematics and dynamics of one vehicle description (built from the
    description alone, independently of the Pinocchio model; tests/test_vdyn.py compares them).

    The column-wise methods (``chain``, ``rnea``) take and return (3, N) / (k, N) arrays; the
    row-wise wrappers (``com_jets``, ``tool``, ``rnea_pinocchio`` …) take (N, k) and return (N, 3).
    Only the rotation chain is a loop over the joints; everything else is stacked over them.
    """

    def __init__(self, desc):
        b = desc.base
        self.k = k = desc.k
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
        self.masses = np.array([jd.mass for jd in self.joints])
        self.m_t = self.base_mass + float(self.masses.sum())
        self.revolute = np.array([jd.revolute for jd in self.joints], dtype=bool)
        self.rev = self.revolute.astype(float)[:, None]      # (k, 1) masks
        self.pri = 1.0 - self.rev
        self.inertias = np.array([jd.inertia for jd in self.joints]).reshape(k, 3, 3)
        # vectors each frame rotates in the chain: link j's CoM, then joint j + 1's axis and
        # origin (in frame j), shape (3, 3) columns
        self._vecs = []
        for j, jd in enumerate(self.joints):
            nxt = self.joints[j + 1] if j + 1 < k else None
            cols = [jd.com] + ([nxt.R0a, nxt.p0] if nxt is not None else [])
            self._vecs.append(np.array(cols).T)
        t = desc.tool
        self.tool_parent = int(t.parent)
        self.tool_R = np.asarray(t.origin_R, dtype=float)
        self.tool_p = np.asarray(t.origin_p, dtype=float)

    # ------------------------------------------------------------------ kinematics (column-wise)
    def chain(self, eta: np.ndarray, deta: np.ndarray | None = None,
              ddeta: np.ndarray | None = None) -> ChainState:
        """Forward kinematics of the arm in B from eta (k, N); with deta (k, N) also the
        velocities relative to B, with ddeta (k, N) too the accelerations."""
        eta = np.asarray(eta, dtype=float)
        k, N = self.k, eta.shape[1]
        R = np.empty((3, 3, k, N))
        u = np.empty((3, k, N))
        d = np.empty((3, k, N))   # frame j's origin relative to frame j − 1's, in B
        e = np.empty((3, k, N))   # link j's CoM relative to frame j's origin, in B
        Rp = None
        if k:
            j0 = self.joints[0]
            u[:, 0] = j0.R0a[:, None]
            d[:, 0] = j0.p0[:, None]
        sn, cs = np.sin(eta), np.cos(eta)
        for j, jd in enumerate(self.joints):
            if jd.revolute:
                QE = (jd.R0[:, :, None] + jd.R0K[:, :, None] * sn[j]
                      + jd.R0K2[:, :, None] * (1.0 - cs[j]))
                Rj = QE if Rp is None else np.einsum("ikn,kjn->ijn", Rp, QE)
            else:
                Rj = (np.broadcast_to(jd.R0[:, :, None], (3, 3, N)) if Rp is None
                      else np.einsum("ikn,kj->ijn", Rp, jd.R0))
                d[:, j] += u[:, j] * eta[j]
            R[:, :, j] = Rj
            V = np.einsum("km,ikn->min", self._vecs[j], Rj)  # (m, 3, N): Rj @ each column
            e[:, j] = V[0]
            if j + 1 < k:
                u[:, j + 1] = V[1]
                d[:, j + 1] = V[2]
            Rp = Rj
        p = cumsum_links(d)
        r = p + e
        m = self.masses
        c = (self.base_mass * self.base_com[:, None] + np.einsum("j,ijn->in", m, r)) / self.m_t
        if deta is None:
            return ChainState(R, p, u, None, None, r, None, None, c, None, None)
        qd = np.asarray(deta, dtype=float)
        rev = self.rev
        uqd = u * qd
        w = cumsum_links(uqd * rev)
        wp = np.zeros((3, k, N))  # the parent link's ω (relative to B): zero for joint 0
        wp[:, 1:] = w[:, :-1]
        wpxd = cross(wp, d)
        dp = cumsum_links(wpxd + uqd * self.pri)
        wxe = cross(w, e)
        dr = dp + wxe
        dc = np.einsum("j,ijn->in", m, dr) / self.m_t
        st = ChainState(R, p, u, w, None, r, dr, None, c, dc, None,
                        aux=dict(d=d, e=e, uqd=uqd, wp=wp, wpxd=wpxd, wxe=wxe))
        return st if ddeta is None else self.accelerate(st, ddeta)

    def accelerate(self, st: ChainState, ddeta: np.ndarray) -> ChainState:
        """Complete a velocity-level ChainState (chain(eta, deta)) with the accelerations for
        ddeta (k, N): dw, ddr, ddc."""
        x = st.aux
        k, N = self.k, st.c.shape[1]
        rev, pri = self.rev, self.pri
        uqdd = st.u * np.asarray(ddeta, dtype=float)
        wp, d, e, uqd = x["wp"], x["d"], x["e"], x["uqd"]
        wpxu = cross(wp, uqd)
        dw = cumsum_links((uqdd + wpxu) * rev)
        dwp = np.zeros((3, k, N))
        dwp[:, 1:] = dw[:, :-1]
        ddp = cumsum_links(cross(dwp, d) + cross(wp, x["wpxd"]) + (2.0 * wpxu + uqdd) * pri)
        ddr = ddp + cross(dw, e) + cross(st.w, x["wxe"])
        ddc = np.einsum("j,ijn->in", self.masses, ddr) / self.m_t
        return ChainState(st.R, st.p, st.u, st.w, dw, st.r, st.dr, ddr, st.c, st.dc, ddc)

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
        Fb = mb * (acc0 + cross(alpha, cb) + cross(omega, cross(omega, cb)))
        Nb = cross(cb, Fb) + Ib @ alpha + cross(omega, Ib @ omega)
        if not self.k:
            out[:3], out[3:6] = Fb, Nb
            return out
        st = state
        w3, a3, acc3 = omega[:, None], alpha[:, None], acc0[:, None]
        r = st.r
        F = self.masses[:, None] * (acc3 + cross(a3, r) + cross(w3, cross(w3, r) + 2.0 * st.dr)
                                    + st.ddr)
        W = w3 + st.w
        dW = a3 + st.dw + cross(w3, st.w)
        Wl = np.einsum("jikn,jkn->ikn", st.R, W)
        dWl = np.einsum("jikn,jkn->ikn", st.R, dW)
        I = self.inertias
        Nl = np.einsum("kij,jkn->ikn", I, dWl) + cross(Wl, np.einsum("kij,jkn->ikn", I, Wl))
        Nj = cross(r, F) + np.einsum("ijkn,jkn->ikn", st.R, Nl)
        SF = cumsum_links(F, reverse=True)   # Σ over the links beyond each joint
        SN = cumsum_links(Nj, reverse=True)
        mom = SN - cross(st.p, SF)                     # moment about each joint's origin
        out[6:] = np.where(self.revolute[:, None], dot(st.u, mom), dot(st.u, SF))
        out[:3] = Fb + SF[:, 0]
        out[3:6] = Nb + SN[:, 0]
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
        m = self.masses[None, :, None]
        sub_mr = cumsum_links(m * st.r, reverse=True)         # Σ_{i ≥ j} m_i r_i
        sub_m = np.cumsum(self.masses[::-1])[::-1][None, :, None]        # Σ_{i ≥ j} m_i
        J = np.where(self.revolute[None, :, None], cross(st.u, sub_mr - sub_m * st.p),
                     st.u * sub_m)                                       # (3, k, N)
        return st.c.T, np.transpose(J, (2, 0, 1)) / self.m_t

    def frames(self, eta: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Each joint frame in B for eta (N, k): list of k (R (N, 3, 3), p (N, 3))."""
        st = self.chain(np.asarray(eta, dtype=float).T)
        return [(np.transpose(st.R[:, :, j], (2, 0, 1)), st.p[:, j].T) for j in range(self.k)]

    def tool(self, eta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool pose in B for eta (N, k): R_bt (N, 3, 3), p_bt (N, 3)."""
        eta = np.asarray(eta, dtype=float)
        N = eta.shape[0]
        if self.tool_parent < 0:
            return (np.repeat(self.tool_R[None], N, axis=0),
                    np.repeat(self.tool_p[None], N, axis=0))
        st = self.chain(eta.T)
        R, p = st.R[:, :, self.tool_parent], st.p[:, self.tool_parent]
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
