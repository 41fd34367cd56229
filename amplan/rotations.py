"""Rotations in amplan's conventions, one home for every conversion: ZYX Euler angles
(R = Rz(yaw)·Ry(pitch)·Rx(roll), the URDF rpy convention), quaternions in ROS order (x, y, z, w),
rotation matrices 3×3 (or stacked (..., 3, 3)), angles wrapped to (−π, π].

The plant FMU's symbolic rotation (amplan.plant.dynamics, CasADi) is kept apart on purpose: it is
the independent forward-dynamics path the planner is checked against.
"""
from __future__ import annotations

import math

import numpy as np


def rpy_matrix(rpy) -> np.ndarray:
    """R = Rz(yaw)·Ry(pitch)·Rx(roll) for rpy = (roll, pitch, yaw) (URDF and ZYX convention)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def quat_from_rpy(rpy) -> np.ndarray:
    """(roll, pitch, yaw) in rad, ZYX (R = Rz·Ry·Rx) → unit quaternion (x, y, z, w), (4,)."""
    r, p, y = (0.5 * float(a) for a in rpy)
    cr, sr, cp, sp = math.cos(r), math.sin(r), math.cos(p), math.sin(p)
    cy, sy = math.cos(y), math.sin(y)
    return np.array([sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy,
                     cr * cp * cy + sr * sp * sy])


def quat_to_matrix(q: np.ndarray, normalize: bool = False) -> np.ndarray:
    """Quaternions (..., 4) as (x, y, z, w) → rotation matrices (..., 3, 3); unit quaternions
    expected unless `normalize`."""
    q = np.asarray(q, dtype=float)
    if normalize:
        q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=-2)


def rotation_to_quat(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) → unit quaternions (N, 4) as (x, y, z, w), w ≥ 0.

    Per sample, the formula of the largest of (R00, R11, R22, trace) (numerically safe),
    evaluated on the samples of each case only."""
    R = np.asarray(R, dtype=float)
    tr = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]
    case = np.argmax(np.stack([R[:, 0, 0], R[:, 1, 1], R[:, 2, 2], tr], axis=1), axis=1)
    q = np.empty((R.shape[0], 4))
    for c in range(4):
        sel = case == c
        if c == 3 and sel.all():
            sel = slice(None)
        elif not sel.any():
            continue
        r = R[sel]
        r00, r01, r02 = r[:, 0, 0], r[:, 0, 1], r[:, 0, 2]
        r10, r11, r12 = r[:, 1, 0], r[:, 1, 1], r[:, 1, 2]
        r20, r21, r22 = r[:, 2, 0], r[:, 2, 1], r[:, 2, 2]
        if c == 3:
            s = 2.0 * np.sqrt(1.0 + tr[sel])
            vals = ((r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s, s / 4)
        elif c == 0:
            s = 2.0 * np.sqrt(1.0 + r00 - r11 - r22)
            vals = (s / 4, (r01 + r10) / s, (r02 + r20) / s, (r21 - r12) / s)
        elif c == 1:
            s = 2.0 * np.sqrt(1.0 + r11 - r00 - r22)
            vals = ((r01 + r10) / s, s / 4, (r12 + r21) / s, (r02 - r20) / s)
        else:
            s = 2.0 * np.sqrt(1.0 + r22 - r00 - r11)
            vals = ((r02 + r20) / s, (r12 + r21) / s, s / 4, (r10 - r01) / s)
        q[sel] = np.stack(vals, axis=1)
    q *= np.where(q[:, 3:4] < 0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def rotation_to_rpy(R: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (roll, pitch, yaw) of R = Rz(ψ)Ry(θ)Rx(φ): (..., 3, 3) → (..., 3)."""
    R = np.asarray(R, dtype=float)
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    pitch = -np.arcsin(np.clip(R[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)


def wrap_pi(x: np.ndarray) -> np.ndarray:
    """Wrap angles (rad) to (−π, π]."""
    return np.pi - np.mod(np.pi - np.asarray(x, dtype=float), 2 * np.pi)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b of (..., 4) quaternions in (x, y, z, w) order."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)
