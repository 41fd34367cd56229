"""Typed, frozen mission objects (produced by amplan.mission.load_missions).

World frame E is ENU, SI units, angles in rad, quaternions (x, y, z, w).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..vehicle.types import VehicleDescription


@dataclass(frozen=True, eq=False)
class Box:
    """Axis-aligned box in E (m). The whole vehicle (every solid of vehicle.geometry) stays inside."""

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


DEFAULT_KINETIC_ENERGY_WEIGHT = 0.01  # s²/m²·(1/W): J = T + w·E favours cruising near 1/√w = 10 m/s


@dataclass(frozen=True)
class Objective:
    """The optimal mode's objective J = T + kinetic_energy·E, E = ∫₀ᵀ σ̇ᵀ W σ̇ dt (W the
    planner weights, eq. 14a). Along a cruise at speed v, J is least at v = 1/√kinetic_energy
    (position weight 1), so the weight says which speed is worth its energy."""

    kinetic_energy: float = DEFAULT_KINETIC_ENERGY_WEIGHT


@dataclass(frozen=True, eq=False)
class PlannerOptions:
    mode: str = "optimal"          # "optimal" | "presolve"
    order: int = 9                 # polynomial order m ≥ 9 per piece (the presolve path)
    hover_derivatives: int = 4     # derivatives set to zero at hover ends (≥ 4: vel…snap…)
    weights: np.ndarray | None = None  # (4 + k,) diagonal of W
    objective: Objective = field(default_factory=Objective)


@dataclass(frozen=True)
class VerifyOptions:
    """Tolerances for `amplan verify` (m); feedforward mode used by `amplan plan`."""

    feedforward: str = "full"
    tool_rms_m: float = 0.05
    tool_max_m: float = 0.15
    base_rms_m: float = 0.05
    base_max_m: float = 0.15
    final_tool_error_m: float = 0.05


#: PX4 releases whose px4_msgs layouts the export can write (upstream .msg texts shipped in
#: amplan/export/msg/px4_msgs/release-<x.y>/); v1.16's is also the layout of v1.17, v1.18, main
PX4_VERSIONS = ("v1.14", "v1.15", "v1.16")
#: what PX4's `timestamp` fields hold: 0 (PX4 stamps each message on arrival) or the header stamp
PX4_TIMESTAMPS = ("zero", "stamp")
MAX_FRAME_S = 3600.0   # longest lead-in or tail (s)


@dataclass(frozen=True)
class ExportOptions:
    """How plan.mcap frames the mission for PX4 offboard (the mission's `export:` section, or
    `amplan plan` options).

    lead_in_s: hover setpoints at the start pose, with the offboard heartbeat, before the
    mission starts (time to switch PX4 to Offboard); tail_s: hold at the final pose after the
    mission ends (time to switch out before the heartbeat stops); both s, in [0, 3600], rounded
    up to whole setpoint periods. px4: the PX4 release whose px4_msgs layout is written
    (PX4_VERSIONS). px4_timestamp: 'zero' (PX4 stamps on arrival: a replayed file) or 'stamp'
    (the header stamp in µs, for a sender whose clock PX4 is time-synced to).
    """

    lead_in_s: float = 3.0
    tail_s: float = 3.0
    px4: str = "v1.16"
    px4_timestamp: str = "zero"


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
    export: ExportOptions = ExportOptions()
