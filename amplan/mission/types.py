"""Typed, frozen mission objects (produced by amplan.mission.load_missions).

World frame E is ENU, SI units, angles in rad, quaternions (x, y, z, w).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..vehicle.types import VehicleDescription


@dataclass(frozen=True, eq=False)
class Box:
    """Axis-aligned box in E (m). The vehicle (its d_am ellipsoid around the base) stays inside."""

    lo: np.ndarray  # (3,)
    hi: np.ndarray  # (3,)


@dataclass(frozen=True, eq=False)
class Waypoint:
    """A tool pose to reach and hold. corridor: boxes the segment reaching it passes through, in
    order (empty = the mission-wide corridor). gripper: 'open' | 'closed' | None (unchanged)."""

    name: str
    position: np.ndarray  # (3,) p_et in E
    quat: np.ndarray      # (4,) R_et as (x, y, z, w)
    hold_s: float
    corridor: tuple[Box, ...]
    gripper: str | None
    line: int | None = None


@dataclass(frozen=True, eq=False)
class StartState:
    """Start hover state: either (base_position, yaw, joints) or a tool pose to solve by IK."""

    base_position: np.ndarray | None  # (3,)
    yaw: float | None
    joints: np.ndarray | None         # (k,)
    tool_position: np.ndarray | None  # (3,)
    tool_quat: np.ndarray | None      # (4,)


@dataclass(frozen=True, eq=False)
class Limits:
    """Table I limits that are not vehicle properties. Symmetric bounds, per axis."""

    corridor: Box | None        # mission-wide corridor (None: unbounded)
    base_velocity: np.ndarray   # (3,) m/s, |ṗ_eb,i| ≤ value
    body_rate: np.ndarray       # (3,) rad/s, |ω_b,i| ≤ value
    tilt: float                 # rad, |φ| ≤ tilt and |θ| ≤ tilt


@dataclass(frozen=True, eq=False)
class PlannerOptions:
    mode: str = "optimal"          # "optimal" | "presolve"
    order: int = 9                 # polynomial order m ≥ 4 per piece
    hover_derivatives: int = 4     # derivatives set to zero at hover ends (1..4: vel…snap)
    weights: np.ndarray | None = None  # (4 + k,) diagonal of W


@dataclass(frozen=True)
class VerifyOptions:
    """Tolerances for `amplan verify` (m); feedforward mode used by `amplan plan`."""

    feedforward: str = "full"
    tool_rms_m: float = 0.05
    tool_max_m: float = 0.15
    base_rms_m: float = 0.05
    base_max_m: float = 0.15
    final_tool_error_m: float = 0.05


@dataclass(frozen=True, eq=False)
class Mission:
    name: str                 # as written
    safe_name: str            # sanitized to [A-Za-z0-9._-], used for outputs/<safe_name>/
    file: str
    line: int | None
    plant_path: str
    vehicle: VehicleDescription
    rate_hz: float
    start: StartState
    limits: Limits
    planner: PlannerOptions
    verify: VerifyOptions
    waypoints: tuple[Waypoint, ...]
    text: bytes = field(default=b"", repr=False)   # the mission file's bytes
    sha256: str = ""
