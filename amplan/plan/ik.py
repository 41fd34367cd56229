"""Equilibrium (hover) inverse kinematics for a tool pose (paper §IV.A, Cases 1–3).

At hover φ = θ = 0, so R_et = Rz(ψ)·R_bt(η). We solve for (ψ, η) matching the waypoint
orientation within joint limits, choosing among redundant solutions the one closest to the
previous configuration (weighted); the base position follows from the tool position, and p_ec
from the base: p_eb = p_et − Rz(ψ) p_bt(η), p_ec = p_eb + Rz(ψ) c(η).
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from ..errors import InfeasibleError
from ..vehicle.model import VehicleModel

log = logging.getLogger(__name__)
ORIENTATION_TOL = 1e-6  # rad: the solvers' tolerance on the orientation residual
# rad: the largest remaining orientation error accepted as the waypoint reached. Vehicle and
# mission files give angles to a few decimals (a URDF's rpy="1.5708 …" is π/2 + 3.7e-6 rad;
# four decimals are ±5e-5 rad): where the arm cannot turn the tool about some axis (Cases 1
# and 2) that rounding is left over whatever the joints do. 1e-4 rad moves a point 0.5 m along
# the tool by 0.05 mm; the error reached is reported (summary.json tool_error.orientation_rad).
ORIENTATION_ACCEPT = 1e-4


def rz(psi: float) -> np.ndarray:
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, eq=False)
class HoverConfig:
    """A hover configuration: σ = [p_ec, ψ, η] and the base/tool poses it implies (E frame)."""

    p_ec: np.ndarray
    psi: float
    eta: np.ndarray
    p_eb: np.ndarray
    tool_position: np.ndarray
    tool_R: np.ndarray
    position_error_m: float = 0.0
    orientation_error_rad: float = 0.0

    @property
    def sigma(self) -> np.ndarray:
        return np.concatenate([self.p_ec, [self.psi], self.eta])


def classify(vm: VehicleModel) -> tuple[int, list[np.ndarray]]:
    """Paper Case (1, 2 or 3) and the distinct revolute axis directions (in B at η = 0) that are
    not along z_b among the joints that move the tool."""
    joints = vm.desc.joints
    last = vm.desc.tool.parent
    frames = vm.frames_in_body(np.clip(np.zeros(vm.k), vm.eta_lower, vm.eta_upper))
    dirs: list[np.ndarray] = []
    for i in range(last + 1):
        j = joints[i]
        if j.kind != "revolute":
            continue
        axis = frames[i][0] @ j.axis
        if abs(abs(axis[2]) - 1.0) < 1e-9:
            continue
        if not any(abs(abs(np.dot(axis, d)) - 1.0) < 1e-9 for d in dirs):
            dirs.append(axis)
    return (1 if not dirs else 2 if len(dirs) == 1 else 3), dirs


def orientation_error(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Geodesic angle between two rotations (rad): the norm of the rotation vector of Raᵀ Rb
    (2·atan2, accurate near 0 where arccos of the trace is only good to ~2e-8 rad)."""
    return float(np.linalg.norm(rotvec(Ra.T @ Rb)))


def config_from(vm: VehicleModel, psi: float, eta: np.ndarray, tool_position: np.ndarray) -> HoverConfig:
    """Hover configuration placing the tool at tool_position with yaw psi and joints eta."""
    R_bt, p_bt = vm.tool_in_body(eta)
    Rz = rz(psi)
    p_eb = tool_position - Rz @ p_bt
    p_ec = p_eb + Rz @ vm.com_offset(eta)
    return HoverConfig(p_ec, psi, np.array(eta, dtype=float), p_eb, p_eb + Rz @ p_bt, Rz @ R_bt)


def config_from_base(vm: VehicleModel, p_eb: np.ndarray, psi: float, eta: np.ndarray) -> HoverConfig:
    R_bt, p_bt = vm.tool_in_body(eta)
    Rz = rz(psi)
    return HoverConfig(p_eb + Rz @ vm.com_offset(eta), psi, np.array(eta, dtype=float),
                       np.array(p_eb, dtype=float), p_eb + Rz @ p_bt, Rz @ R_bt)


def rotvec(E: np.ndarray) -> np.ndarray:
    """Rotation vector (axis·angle, rad) of one rotation matrix, shape (3,): the same value as
    scipy's Rotation.from_matrix(E).as_rotvec() for an orthonormal E (Shepperd's quaternion,
    then 2·atan2(|v|, w): accurate near 0 and π), without its per-call validation overhead."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = E.tolist()
    tr = r00 + r11 + r22
    big = max(r00, r11, r22, tr)
    if big == tr:
        s = 2.0 * math.sqrt(1.0 + tr)
        x, y, z, w = (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s, s / 4
    elif big == r00:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        x, y, z, w = s / 4, (r01 + r10) / s, (r02 + r20) / s, (r21 - r12) / s
    elif big == r11:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        x, y, z, w = (r01 + r10) / s, s / 4, (r12 + r21) / s, (r02 - r20) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
        x, y, z, w = (r02 + r20) / s, (r12 + r21) / s, s / 4, (r10 - r01) / s
    if w < 0:
        x, y, z, w = -x, -y, -z, -w
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    vn = math.sqrt(x * x + y * y + z * z)
    angle = 2.0 * math.atan2(vn, w)
    # angle / sin(angle / 2), with its series near 0
    scale = angle / math.sin(angle / 2) if angle > 1e-3 else 2.0 + angle * angle / 12.0 + 7.0 * angle ** 4 / 2880.0
    return np.array([x * scale, y * scale, z * scale])


def _jr_inv(r: np.ndarray) -> np.ndarray:
    """Inverse right Jacobian of SO(3) at the rotation vector r: log(exp(r) exp(δ)) ≈ r + Jr⁻¹ δ.

    Jr⁻¹ = I + ½[r]× + c·[r]×², written out with [r]×² = r rᵀ − θ² I (scalar arithmetic: this
    runs once per residual evaluation)."""
    x, y, z = (float(v) for v in r)
    th2 = x * x + y * y + z * z
    th = math.sqrt(th2)
    if th < 1e-4:
        c = 1.0 / 12.0 + th2 / 720.0
    elif th > np.pi - 1e-6:
        c = 1.0 / th2  # the log is not differentiable at π; any bounded value will do
    else:
        c = 1.0 / th2 - (1.0 + math.cos(th)) / (2.0 * th * math.sin(th))
    a = 1.0 - c * th2
    cxy, cxz, cyz = c * x * y, c * x * z, c * y * z
    return np.array([[a + c * x * x, cxy - z / 2, cxz + y / 2],
                     [cxy + z / 2, a + c * y * y, cyz - x / 2],
                     [cxz - y / 2, cyz + x / 2, a + c * z * z]])


def _quat_matrix(quat) -> np.ndarray:
    """Rotation matrix of a quaternion (x, y, z, w), normalized: scipy's
    Rotation.from_quat(quat).as_matrix() (to rounding) without its per-call overhead."""
    q = np.asarray(quat, dtype=float)
    n = float(np.sqrt(q @ q)) if q.shape == (4,) else 0.0
    if not n > 0.0 or not math.isfinite(n):
        return Rotation.from_quat(quat).as_matrix()  # scipy's own error for a bad quaternion
    x, y, z, w = (q / n).tolist()
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    return np.array([[x2 - y2 - z2 + w2, 2 * (xy - zw), 2 * (xz + yw)],
                     [2 * (xy + zw), -x2 + y2 - z2 + w2, 2 * (yz - xw)],
                     [2 * (xz - yw), 2 * (yz + xw), -x2 - y2 + z2 + w2]])


class _Orientation:
    """The orientation residual of x = [ψ, η_free] and its derivatives, for one target.

    c(x) = log(R_targetᵀ·Rz(ψ)·R_bt(η)) (rotation vector, rad); J_b(x) = R_btᵀ [e3, J_ω(free
    joints)], the tool's angular velocity in its own frame per unit rate; ∂c/∂x = Jr⁻¹(c)·J_b.
    One Pinocchio call (computeFrameJacobian, which also places the tool frame) per x, and the
    last x is cached: least_squares and SLSQP ask for the residual and its Jacobian at the same x.
    Callers must not modify the returned arrays.
    """

    def __init__(self, vm: VehicleModel, R_target: np.ndarray, base_eta: np.ndarray,
                 free: list[int]):
        import pinocchio as pin

        self._model, self._data, self._frame = vm.model, vm.data, vm.tool_frame
        self._jacobian = pin.computeFrameJacobian
        self._ref = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        self._q = vm.q_body(base_eta)
        self._qi = 7 + np.asarray(free, dtype=int)
        self._cols = 6 + np.asarray(free, dtype=int)
        self._RtT = np.ascontiguousarray(R_target.T)
        self._key = None
        self._out = None

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(c (3,), J_b (3, n), ∂c/∂x (3, n)) at x (n,)."""
        key = x.tobytes()
        if key == self._key:
            return self._out
        q = self._q
        q[self._qi] = x[1:]
        J = self._jacobian(self._model, self._data, q, self._frame, self._ref)
        R_bt = np.array(self._data.oMf[self._frame].rotation)
        c = rotvec(self._RtT @ rz(x[0]) @ R_bt)
        Jw = np.empty((3, len(x)))
        Jw[:, 0] = (0.0, 0.0, 1.0)
        Jw[:, 1:] = J[3:, self._cols]
        Jb = R_bt.T @ Jw
        self._key, self._out = key, (c, Jb, _jr_inv(c) @ Jb)
        return self._out


# The fast path (_root_fast, _closest_newton): SciPy's bounded solvers run instead whenever it
# gives up, so these only trade speed, never the answer's guarantees.
_MAX_STEPS = 50  # iterations of each fast-path stage before it gives up
_MAX_EXITS = 4  # steps out of the joint limits the first stage retries (shorter) before giving up
_DELTA0 = 1.0  # initial trust radius of the first stage (rad, 2-norm in x): keeps the first
#                steps from jumping to a farther solution branch, as TRF's trust region does


def _inside(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    return bool((x >= lo).all() and (x <= hi).all())


def _fraction_inside(x: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """The largest t ≤ 1 with lo ≤ x + t·d ≤ hi, for x within the limits."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(d > 0, (hi - x) / d, np.where(d < 0, (lo - x) / d, np.inf))
    return float(min(1.0, max(0.0, t.min())))


def _tr_step(A: np.ndarray, g: np.ndarray, delta: float) -> np.ndarray | None:
    """argmin gᵀd + ½ dᵀA d s.t. ‖d‖ ≤ Δ for a positive definite A: the Newton step when it is
    short enough, else d(μ) = −(A + μI)⁻¹ g with ‖d(μ)‖ ≈ Δ (Newton's method on the secular
    equation 1/‖d(μ)‖ = 1/Δ over A's eigendecomposition, to 10 %, as SciPy's TRF does)."""
    from scipy.linalg.lapack import dposv

    _, d, info = dposv(A, g)
    if info != 0:
        return None
    d = -d
    if float(np.sqrt(d @ d)) <= delta:
        return d
    lam, V = np.linalg.eigh(A)
    b = V.T @ g
    mu = 0.0
    for _ in range(30):
        q = b / (lam + mu)
        nq = float(np.sqrt(q @ q))
        if nq <= 1.1 * delta:
            break
        mu += (nq / delta - 1.0) * nq * nq / float(q @ (q / (lam + mu)))
    return -(V @ q)


def _root_fast(ori: _Orientation, x0: np.ndarray, x_prev: np.ndarray, d2: np.ndarray,
               lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
    """The fast path of one start: the same two stages as the SciPy path, without bounds.

    1. a trust-region Gauss–Newton (Levenberg–Marquardt) on the regularized residual
       [c(x); reg·w·(x − x_prev)] (d2 = (reg·w)², the normal equations are positive definite),
       from x0 to its minimum near the previous configuration (this picks the solution branch,
       as the regularized TRF solve does: the trust region keeps the first steps from jumping
       across branches);
    2. Gauss–Newton with minimum-norm steps on c(x) alone (the polish), converging
       quadratically onto a zero of the orientation residual.

    Returns the polished x, or None when the iterates keep leaving the joint limits (a bound
    would become active), a stage does not converge, or the orientation residual stays above
    ORIENTATION_TOL (then the caller runs the bounded SciPy path, which handles all of these)."""
    x = _regularized_descent(ori, x0, x_prev, d2, lo, hi)
    return None if x is None else _polish(ori, x, lo, hi)


def _regularized_descent(ori: _Orientation, x0: np.ndarray, x_prev: np.ndarray,
                         d2: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
    """Stage 1 of _root_fast: trust-region Gauss–Newton on [c(x); √d2·(x − x_prev)] from x0,
    strictly within the limits; None when it keeps leaving them or does not converge."""
    x = x0.copy()
    c, _, Jc = ori(x)
    dx = x - x_prev
    F = float(c @ c + d2 @ (dx * dx))
    delta = _DELTA0
    exits = 0
    for _ in range(_MAX_STEPS):
        g = Jc.T @ c + d2 * dx  # ½ ∇F
        A = Jc.T @ Jc
        A.flat[::len(x) + 1] += d2
        d = _tr_step(A, g, delta)
        if d is None:
            return None
        xn = x + d
        if not _inside(xn, lo, hi):
            # a step out of the limits: retry shorter, to half the way to the nearest limit on
            # its way; a minimum beyond a limit keeps doing this (then TRF's bounded path runs)
            exits += 1
            t = _fraction_inside(x, d, lo, hi)
            if exits > _MAX_EXITS or t <= 0.0:
                return None
            delta = 0.5 * t * float(np.sqrt(d @ d))
            continue
        cn, _, Jcn = ori(xn)
        dxn = xn - x_prev
        Fn = float(cn @ cn + d2 @ (dxn * dxn))
        pred = -float(2.0 * (g @ d) + d @ (A @ d))  # decrease of the linear model of F
        step = float(np.sqrt(d @ d))
        ratio = (F - Fn) / pred if pred > 0 else 0.0
        if ratio < 0.25:
            delta = 0.25 * step
        elif ratio > 0.75 and step > 0.95 * delta:
            delta *= 2.0
        if Fn < F:
            x, c, Jc, dx, F_prev, F = xn, cn, Jcn, dxn, F, Fn
            if step <= 1e-10 * (1.0 + float(np.abs(x).max())) or \
                    (F_prev - F < 1e-12 * F_prev and ratio > 0.25):
                return x
        elif step <= 1e-10 * (1.0 + float(np.abs(x).max())) or pred <= 1e-15 * F:
            return x  # no decrease left at rounding level: converged
    return None


def _polish(ori: _Orientation, x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
    """Stage 2 of _root_fast: minimum-norm Gauss–Newton on c(x) = 0 within the limits; x when
    it converges to ORIENTATION_TOL, else None."""
    from scipy.linalg.lapack import dposv

    n = len(x)
    c, _, Jc = ori(x)
    norm_c = float(np.sqrt(c @ c))
    for _ in range(_MAX_STEPS):
        if n >= 3:  # d = −Jcᵀ (Jc Jcᵀ)⁻¹ c
            _, y, info = dposv(Jc @ Jc.T, c)
            d = -(Jc.T @ y)
        else:  # fewer unknowns than residuals: the least-squares step
            _, d, info = dposv(Jc.T @ Jc, -(Jc.T @ c))
        if info != 0:
            return None
        x = x + d
        if not _inside(x, lo, hi):
            return None
        c, _, Jc = ori(x)
        norm_prev, norm_c = norm_c, float(np.sqrt(c @ c))
        if norm_c > 2.0 * norm_prev + 1e-14:
            return None  # diverging: leave it to the trust-region solver
        if float(np.abs(d).max()) <= 1e-13 * (1.0 + float(np.abs(x).max())):
            break
    else:
        return None
    return x if norm_c <= ORIENTATION_TOL else None


def _constraint_hessian(Jb: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Σ_k λ_k ∇²c_k at a zero of c (n × n): ½ λ·(J_b,i × J_b,j) for i before j in the chain
    (ψ first, then the free joints in index order: the arm is serial, joint i's parent is joint
    i − 1; symmetric, zero diagonal).

    With c = log(E), E = R_targetᵀ R(x), Jr⁻¹(c) = I + ½[c]× + O(c²) gives ∂(∂c/∂x_j)/∂x_i =
    ½ J_b,i × J_b,j + ∂J_b,j/∂x_i at c = 0, and for a serial chain in the tool frame ∂J_b,j/∂x_i =
    J_b,j × J_b,i when joint i is after joint j (0 otherwise)."""
    lx, ly, lz = (float(v) for v in lam)
    L = np.array([[0.0, -lz, ly], [lz, 0.0, -lx], [-ly, lx, 0.0]])
    S = Jb.T @ (L.T @ Jb)  # S_ij = λ·(J_b,i × J_b,j), antisymmetric
    return 0.5 * (np.triu(S) - np.tril(S))


def _closest_newton(ori: _Orientation, x: np.ndarray, x_prev: np.ndarray, w2: np.ndarray,
                    lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
    """Fast path of _closest_on_manifold: Newton's method on the KKT conditions of
    min ½‖√w2 (x − x_prev)‖² s.t. c(x) = 0, from a zero x of c, with the exact Hessian of the
    Lagrangian (diag(w2) + _constraint_hessian).

    Returns the local minimum (reduced Hessian positive definite, strictly within the joint limits,
    orientation residual ≤ ORIENTATION_TOL), or None (then the caller runs SLSQP with bounds)."""
    from scipy.linalg.lapack import dgesv, dposv, dpotrf

    n = len(x)
    c, Jb, Jc = ori(x)
    g = w2 * (x - x_prev)
    _, lam, info = dposv(Jc @ Jc.T, -(Jc @ g))  # least-squares multipliers at the start
    if info != 0:
        return None
    K = np.zeros((n + 3, n + 3))
    rhs = np.empty(n + 3)
    for _ in range(_MAX_STEPS):
        H = _constraint_hessian(Jb, lam)
        H.flat[::n + 1] += w2
        K[:n, :n] = H
        K[:n, n:] = Jc.T
        K[n:, :n] = Jc
        rhs[:n], rhs[n:] = -g, -c
        _, _, sol, info = dgesv(K, rhs)
        if info != 0:
            return None
        d, lam = sol[:n], sol[n:]
        x = x + d
        if not _inside(x, lo, hi):
            return None
        c, Jb, Jc = ori(x)
        g = w2 * (x - x_prev)
        if float(np.abs(d).max()) <= 1e-13 * (1.0 + float(np.abs(x).max())):
            break
    else:
        return None
    # a minimum, not a saddle: the Hessian of the Lagrangian is positive definite on the tangent
    # space of the solution manifold (the null space of ∂c/∂x)
    Z = np.linalg.svd(Jc)[2][3:].T
    H = _constraint_hessian(Jb, lam)
    H.flat[::n + 1] += w2
    _, info = dpotrf(Z.T @ H @ Z)
    if info != 0 or float(np.sqrt(c @ c)) > ORIENTATION_TOL:
        return None
    return x


def _wrap_near(psi: float, ref: float) -> float:
    return ref + (psi - ref + np.pi) % (2 * np.pi) - np.pi


def _closest_on_manifold(x, x_prev, w, lo, hi, resid, jac=None):
    """Among the configurations with the same tool orientation (redundant arm), the one closest
    to the previous configuration: min ‖w (x − x_prev)‖² s.t. orientation residual = 0 (SLSQP)."""
    from scipy.optimize import minimize

    bounds = [(None if not np.isfinite(a) else a, None if not np.isfinite(b) else b)
              for a, b in zip(lo, hi)]
    r = minimize(lambda z: float(np.sum((w * (z - x_prev)) ** 2)), x,
                 jac=lambda z: 2 * w * w * (z - x_prev), method="SLSQP", bounds=bounds,
                 constraints=[{"type": "eq", "fun": lambda z: resid(z, 0.0)[:3],
                               **({"jac": lambda z: jac(z, 0.0)[:3]} if jac is not None else {})}],
                 options={"ftol": 1e-14, "maxiter": 200})
    if r.success and np.linalg.norm(resid(r.x, 0.0)[:3]) <= ORIENTATION_TOL:
        return r.x
    return x


class _Problem:
    """One hover-IK problem in the unknowns x = [ψ, η_free] (see `solve`): the orientation
    residual, the bounds, the weights and the previous configuration."""

    REG = 1e-3  # weight of the distance to x_prev in the first (regularized) stage

    def __init__(self, vm: VehicleModel, quat, prev_psi: float, prev_eta, fixed, weights):
        self.vm, self.R_target = vm, _quat_matrix(quat)
        k = vm.k
        fixed = dict(fixed or {})
        last = vm.desc.tool.parent
        # joints that cannot change the tool orientation keep their previous value
        self.free = free = [i for i in range(k) if i not in fixed and i <= last
                            and vm.desc.joints[i].kind == "revolute"]
        self.base_eta = np.array(prev_eta, dtype=float)
        for i, v in fixed.items():
            self.base_eta[i] = v
        w = np.ones(1 + k) if weights is None else np.asarray(weights, dtype=float)
        self.w_free = np.sqrt(np.concatenate([[w[0]], w[1:][free]]))
        self.lo = np.concatenate([[-np.inf], vm.eta_lower[free]])
        self.hi = np.concatenate([[np.inf], vm.eta_upper[free]])
        self.lo_c = np.where(np.isfinite(self.lo), self.lo, -1e9)
        self.hi_c = np.where(np.isfinite(self.hi), self.hi, 1e9)
        self.ori = _Orientation(vm, self.R_target, self.base_eta, free)
        self.prev_psi = float(prev_psi)
        self.x_prev = np.concatenate([[prev_psi], self.base_eta[free]])
        self.d2 = (self.REG * self.w_free) ** 2

    def unpack(self, x) -> tuple[float, np.ndarray]:
        eta = self.base_eta.copy()
        eta[self.free] = x[1:]
        return float(x[0]), eta

    def resid(self, x, reg):
        return np.concatenate([self.ori(x)[0], reg * self.w_free * (x - self.x_prev)])

    def jac(self, x, reg):
        """∂resid/∂x: the orientation rows are Jr⁻¹(r)·R_btᵀ [e3, J_ω(free joints)] (the tool's
        angular velocity in its own frame per unit rate, through SO(3)'s inverse right
        Jacobian), the regularization rows reg·diag(w)."""
        J = np.empty((3 + len(x), len(x)))
        J[:3] = self.ori(x)[2]
        J[3:] = np.diag(reg * self.w_free)
        return J

    def error(self, x) -> float:
        return float(np.linalg.norm(self.ori(x)[0]))

    def starts(self):
        """Seeds, tried in order until one converges: the previous configuration; yaws facing
        the target's heading and its opposite/perpendiculars, each from the previous joints and
        the mid-range ones; then, only when all of those failed, the nominal configuration
        (η = 0 within the limits) and joints spread over their ranges, at each of those yaws
        (a previous configuration far from the target, e.g. a large roll, can leave every local
        solve near a singular configuration)."""
        lo_j, hi_j = self.lo[1:], self.hi[1:]
        x_prev_c = np.clip(self.x_prev, self.lo, self.hi)
        yield x_prev_c
        yaw_t = _heading(self.R_target)
        yaws = [_wrap_near(y, self.prev_psi)
                for y in (yaw_t, yaw_t + np.pi, yaw_t - np.pi / 2, yaw_t + np.pi / 2)]
        mid = np.concatenate([[0.0], (lo_j + hi_j) / 2])
        for yaw in yaws:
            for base in (x_prev_c, mid):
                yield np.concatenate([[yaw], base[1:]])
        nominal = np.clip(np.zeros(len(lo_j)), lo_j, hi_j)
        spread = [nominal] + [lo_j + f * (hi_j - lo_j) for f in _spread(4, len(lo_j))]
        for eta in spread:
            for yaw in yaws + [self.prev_psi]:
                yield np.concatenate([[yaw], eta])

    def root(self, x0: np.ndarray) -> np.ndarray:
        """A zero of the orientation residual near x0 (the fast path, else SciPy's TRF)."""
        x0 = np.clip(x0, self.lo_c, self.hi_c)
        x = _root_fast(self.ori, x0, self.x_prev, self.d2, self.lo, self.hi)
        if x is None:  # a bound is active or the fast path failed: SciPy's TRF with bounds
            r1 = least_squares(self.resid, x0, jac=self.jac, bounds=(self.lo, self.hi),
                               args=(self.REG,), xtol=1e-12, ftol=1e-12)
            r2 = least_squares(self.resid, r1.x, jac=self.jac, bounds=(self.lo, self.hi),
                               args=(0.0,), xtol=1e-14, ftol=1e-14, gtol=1e-14)
            x = r2.x.copy()
        x[0] = _wrap_near(x[0], self.prev_psi)
        return x

    def closest(self, x: np.ndarray) -> np.ndarray:
        """Redundancy resolution: the solution with the same orientation nearest x_prev."""
        if len(x) <= 3:
            return x
        xc = _closest_newton(self.ori, x, self.x_prev, self.w_free ** 2, self.lo, self.hi)
        return xc if xc is not None else _closest_on_manifold(
            x, self.x_prev, self.w_free, self.lo, self.hi, self.resid, self.jac)


def _heading(R: np.ndarray) -> float:
    """The yaw a tool orientation faces: its x axis' heading, or, when that axis is nearly
    vertical (a tool pointing down: ZYX Euler angles are at their gimbal lock), its z axis'."""
    x, z = R[:, 0], R[:, 2]
    a = x if np.hypot(x[0], x[1]) > 0.1 else z
    return float(np.arctan2(a[1], a[0]))


def _spread(n_seeds: int, n: int) -> np.ndarray:
    """(n_seeds, n) joint-range fractions in [0.1, 0.9], spread evenly and deterministically
    (a Kronecker sequence: seed i, joint j → frac(i·√p_j), p_j the j-th prime)."""
    primes = [p for p in range(2, 200) if all(p % q for q in range(2, int(p ** 0.5) + 1))]
    alpha = np.sqrt(np.array((primes * (n // len(primes) + 1))[:n], dtype=float)) % 1.0
    return 0.1 + 0.8 * ((np.arange(1, n_seeds + 1)[:, None] * alpha[None, :]) % 1.0)


def _best_root(pb: _Problem) -> tuple[np.ndarray, float, int]:
    """(x, orientation error, seeds tried): the first seed's root within ORIENTATION_TOL, else
    the root with the smallest error over every seed (a seed can stall near a singular
    configuration short of a root another one reaches; only a target that no seed reaches
    exactly is taken as reached within ORIENTATION_ACCEPT, by the caller)."""
    best = None
    n = 0
    for n, x0 in enumerate(pb.starts(), start=1):
        x = pb.root(x0)
        err = pb.error(x)
        dist = float(np.sum((pb.w_free * (x - pb.x_prev)) ** 2))
        key = (err > ORIENTATION_TOL, dist if err <= ORIENTATION_TOL else err)
        if best is None or key < best[0]:
            best = (key, x, err)
        if err <= ORIENTATION_TOL:
            break  # the local solution from the earliest seed is the closest one
    return best[1], best[2], n


def _unreachable(vm: VehicleModel, waypoint: str, err: float, seeds: int,
                 pb: _Problem | None = None, x: np.ndarray | None = None) -> InfeasibleError:
    """The orientation error; with the problem and its best root (pb, x), also the orientation
    the arm reaches there."""
    from ..rotations import rotation_to_rpy

    closest = ""
    if pb is not None and x is not None:
        psi, eta = pb.unpack(x)
        R = rz(psi) @ vm.tool_in_body(eta)[0]
        near = rotation_to_rpy(R[None])[0] + 0.0
        closest = (f"; the closest it reaches is rpy {np.round(near, 4).tolist()}, tool x along "
                   f"{np.round(R[:, 0], 3).tolist()} and z along {np.round(R[:, 2], 3).tolist()} "
                   f"in E (yaw {psi:.4f}, joints {np.round(eta, 4).tolist()})")
    case, dirs = classify(vm)
    realize = {1: "Rz(ψ)·R_bt (roll and pitch fixed by the base/boom)",
               2: f"Rz(ψ)·R(γ, η) about the single axis γ = "
                  f"{np.round(dirs[0], 3).tolist() if dirs else []}",
               3: "orientations within the joint limits"}[case]
    amount = f"{err:.4f}" if err >= 1e-3 else f"{err:.2e}"  # never "0.0000"
    return InfeasibleError(waypoint, "orientation",
                           f"tool orientation unreachable at hover (Case {case}): best remaining "
                           f"error {amount} rad ({np.degrees(err):.3g}°) over {seeds} seeds, "
                           f"tolerance {ORIENTATION_ACCEPT:g} rad; this arm realizes {realize}"
                           f"{closest}")


def solve(vm: VehicleModel, waypoint: str, position: np.ndarray, quat: np.ndarray,
          prev_psi: float, prev_eta: np.ndarray, fixed: dict[int, float] | None = None,
          weights: np.ndarray | None = None) -> HoverConfig:
    """Hover IK for a tool pose. fixed: joint index → value (e.g. the gripper opening).

    weights: (1 + k,) weights of ψ and η in the distance to the previous configuration.
    The orientation is reached when the remaining error is within ORIENTATION_ACCEPT (the
    precision of the files' angles); else InfeasibleError naming the waypoint, the Case, the
    best remaining orientation error over every seed (`_Problem.starts`) and the closest
    orientation the arm reaches.

    Each start first runs a fast path (_root_fast: trust-region Gauss–Newton then a Gauss–Newton
    polish, with the analytic Jacobian, no bounds) and falls back to SciPy's bounded TRF when a
    joint limit would become active or that path does not converge; likewise _closest_newton
    (Newton on the KKT conditions) before SLSQP for the redundancy resolution.
    """
    pb = _Problem(vm, quat, prev_psi, prev_eta, fixed, weights)
    x, err, seeds = _best_root(pb)
    if err > ORIENTATION_ACCEPT:
        raise _unreachable(vm, waypoint, err, seeds, pb, x)
    if err > ORIENTATION_TOL:
        # within the data's rounding of a reachable orientation: the redundancy resolution
        # among the configurations that reach that orientation exactly (the closest one)
        psi, eta = pb.unpack(x)
        R = rz(psi) @ vm.tool_in_body(eta)[0]
        near = _Problem(vm, Rotation.from_matrix(R).as_quat(), prev_psi, prev_eta, fixed, weights)
        x = near.closest(x)
    else:
        x = pb.closest(x)
    err = pb.error(x)
    psi, eta = pb.unpack(x)
    cfg = config_from(vm, psi, eta, np.asarray(position, dtype=float))
    return HoverConfig(cfg.p_ec, cfg.psi, cfg.eta, cfg.p_eb, cfg.tool_position, cfg.tool_R,
                       float(np.linalg.norm(cfg.tool_position - position)),
                       orientation_error(cfg.tool_R, pb.R_target))
