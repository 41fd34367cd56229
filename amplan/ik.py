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

from .errors import InfeasibleError
from .vehicle.model import VehicleModel

log = logging.getLogger(__name__)
ORIENTATION_TOL = 1e-6  # rad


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
    """Geodesic angle between two rotations (rad)."""
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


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
    """Inverse right Jacobian of SO(3) at the rotation vector r: log(exp(r) exp(δ)) ≈ r + Jr⁻¹ δ."""
    th = float(np.linalg.norm(r))
    K = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    if th < 1e-4:
        c = 1.0 / 12.0 + th * th / 720.0
    elif th > np.pi - 1e-6:
        c = 1.0 / th ** 2  # the log is not differentiable at π; any bounded value will do
    else:
        c = 1.0 / th ** 2 - (1.0 + math.cos(th)) / (2.0 * th * math.sin(th))
    return np.eye(3) + 0.5 * K + c * (K @ K)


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


def solve(vm: VehicleModel, waypoint: str, position: np.ndarray, quat: np.ndarray,
          prev_psi: float, prev_eta: np.ndarray, fixed: dict[int, float] | None = None,
          weights: np.ndarray | None = None) -> HoverConfig:
    """Hover IK for a tool pose. fixed: joint index → value (e.g. the gripper opening).

    weights: (1 + k,) weights of ψ and η in the distance to the previous configuration.
    Raises InfeasibleError naming the waypoint, the Case and the remaining orientation error.
    """
    R_target = Rotation.from_quat(quat).as_matrix()
    k = vm.k
    fixed = dict(fixed or {})
    last = vm.desc.tool.parent
    free = [i for i in range(k) if i not in fixed and i <= last and vm.desc.joints[i].kind == "revolute"]
    # joints that cannot change the tool orientation keep their previous value
    base_eta = np.array(prev_eta, dtype=float)
    for i, v in fixed.items():
        base_eta[i] = v
    w = np.ones(1 + k) if weights is None else np.asarray(weights, dtype=float)
    w_free = np.sqrt(np.concatenate([[w[0]], w[1:][free]]))
    lo = np.concatenate([[-np.inf], vm.eta_lower[free]])
    hi = np.concatenate([[np.inf], vm.eta_upper[free]])

    def unpack(x):
        eta = base_eta.copy()
        eta[free] = x[1:]
        return x[0], eta

    def resid(x, reg):
        psi, eta = unpack(x)
        R_bt, _ = vm.tool_in_body(eta)
        r = rotvec(R_target.T @ rz(psi) @ R_bt)
        return np.concatenate([r, reg * w_free * (x - x_prev)])

    def jac(x, reg):
        """∂resid/∂x: the orientation rows are Jr⁻¹(r)·R_btᵀ [e3, J_ω(free joints)] (the tool's
        angular velocity in its own frame per unit rate, through SO(3)'s inverse right
        Jacobian), the regularization rows reg·diag(w)."""
        psi, eta = unpack(x)
        R_bt, _ = vm.tool_in_body(eta)
        r = rotvec(R_target.T @ rz(psi) @ R_bt)
        Jw = np.empty((3, len(x)))
        Jw[:, 0] = (0.0, 0.0, 1.0)
        if len(x) > 1:
            Jw[:, 1:] = vm.tool_jacobian_body(eta)[3:, free]
        J = np.empty((3 + len(x), len(x)))
        J[:3] = _jr_inv(r) @ (R_bt.T @ Jw)
        J[3:] = np.diag(reg * w_free)
        return J

    x_prev = np.concatenate([[prev_psi], base_eta[free]])
    x_prev_c = np.clip(x_prev, lo, hi)
    yaw_t = float(Rotation.from_matrix(R_target).as_euler("ZYX")[0])
    mid = np.concatenate([[0.0], (vm.eta_lower[free] + vm.eta_upper[free]) / 2])
    starts = [x_prev_c]
    for yaw in (yaw_t, yaw_t + np.pi, yaw_t - np.pi / 2, yaw_t + np.pi / 2):
        for base in (x_prev_c, mid):
            s = base.copy()
            s[0] = _wrap_near(yaw, prev_psi)
            starts.append(s)
    best = None
    for x0 in starts:
        x0 = np.clip(x0, np.where(np.isfinite(lo), lo, -1e9), np.where(np.isfinite(hi), hi, 1e9))
        r1 = least_squares(resid, x0, jac=jac, bounds=(lo, hi), args=(1e-3,), xtol=1e-12,
                           ftol=1e-12)
        r2 = least_squares(resid, r1.x, jac=jac, bounds=(lo, hi), args=(0.0,), xtol=1e-14,
                           ftol=1e-14, gtol=1e-14)
        err = float(np.linalg.norm(r2.fun[:3]))
        x = r2.x.copy()
        x[0] = _wrap_near(x[0], prev_psi)
        dist = float(np.sum((w_free * (x - x_prev)) ** 2))
        key = (err > ORIENTATION_TOL, dist if err <= ORIENTATION_TOL else err)
        if best is None or key < best[0]:
            best = (key, x, err)
        if best[2] <= ORIENTATION_TOL:
            break  # the local solution from the previous configuration is the closest one
    _, x, err = best
    if err <= ORIENTATION_TOL and len(x) > 3:
        x = _closest_on_manifold(x, x_prev, w_free, lo, hi, resid, jac)
        err = float(np.linalg.norm(resid(x, 0.0)[:3]))
    if err > ORIENTATION_TOL:
        case, dirs = classify(vm)
        realize = {1: "Rz(ψ)·R_bt (roll and pitch fixed by the base/boom)",
                   2: f"Rz(ψ)·R(γ, η) about the single axis γ = {np.round(dirs[0], 3).tolist() if dirs else []}",
                   3: "orientations within the joint limits"}[case]
        raise InfeasibleError(waypoint, "orientation",
                              f"tool orientation unreachable at hover (Case {case}): "
                              f"remaining error {err:.4f} rad ({np.degrees(err):.2f}°); "
                              f"this arm realizes {realize}")
    psi, eta = unpack(x)
    cfg = config_from(vm, psi, eta, np.asarray(position, dtype=float))
    return HoverConfig(cfg.p_ec, cfg.psi, cfg.eta, cfg.p_eb, cfg.tool_position, cfg.tool_R,
                       float(np.linalg.norm(cfg.tool_position - position)),
                       orientation_error(cfg.tool_R, R_target))
