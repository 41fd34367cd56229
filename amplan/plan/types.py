"""The planned trajectory as sampled arrays: what export writes and verify/report consume.

Times are mission-relative seconds from 0 (the MCAP start time is added by the exporter).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..dynamics.flatness import FlatInputs, FlatKinematics
from ..mission.types import Box


@dataclass(frozen=True, eq=False)
class SegmentInfo:
    """One segment: the move that reaches waypoint `name`, then its hold at hover.

    t_start..t_move_end is the move, t_move_end..t_end the hold (s, mission time).
    gripper: command during this segment's hold ('open' | 'closed' | None).
    target_position/quat: the waypoint tool pose (E, xyzw). corridor: its boxes.
    """

    index: int
    name: str
    t_start: float
    t_move_end: float
    t_end: float
    gripper: str | None
    target_position: np.ndarray
    target_quat: np.ndarray
    corridor: tuple[Box, ...] = ()


@dataclass(frozen=True, eq=False)
class SampledPlan:
    """The whole mission sampled at rate_hz, hover holds included.

    t: (N,) s. kin/inp: flatness state and inputs at those samples (see flatness.py for shapes).
    base_jerk: (N, 3) m/s³ in E. tool_position (N, 3), tool_quat (N, 4) xyzw in E.
    segment: (N,) int segment index of each sample; moving: (N,) bool (False during holds).
    gripper: (N,) object array of the gripper command in force ('open' | 'closed' | None).
    """

    mission_name: str
    rate_hz: float
    t: np.ndarray
    kin: FlatKinematics
    inp: FlatInputs
    base_jerk: np.ndarray
    tool_position: np.ndarray
    tool_quat: np.ndarray
    segment: np.ndarray
    moving: np.ndarray
    gripper: np.ndarray
    segments: tuple[SegmentInfo, ...]
    planner: str = "flatness"  # "flatness" | "waypoint" (kinematic baseline: inp is None-like)
    has_feedforward: bool = True
    mission_file: str = ""
    mission_text: bytes = field(default=b"", repr=False)
    vehicle_file: str = ""
    vehicle_text: bytes = field(default=b"", repr=False)
    mission_sha256: str = ""
    vehicle_sha256: str = ""
