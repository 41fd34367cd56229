"""Vehicle description types: the multirotor, its rotors, the arm's joints and links, the tool,
the gripper, d_am (frozen dataclasses).

All quantities SI, frames FLU (x forward, y left, z up), rotations as 3×3 matrices. Built by
`vehicle.loader` from `plants/*.yaml` (the arm optionally from a URDF, `vehicle.urdf`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

G = 9.80665

CCW, CW = +1, -1


@dataclass(frozen=True, eq=False)
class Body:
    """A rigid body: mass (kg), CoM (m, in its own frame), inertia about the CoM (kg·m², 3×3).

    Shape (m; the solids the corridor is checked on, vehicle.geometry; None: its default):
    size (3,) the base's central box (full edge lengths, centred on the base origin); radius an
    arm link's tube."""

    name: str
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    size: np.ndarray | None = None
    radius: float | None = None


@dataclass(frozen=True, eq=False)
class Rotor:
    """One rotor: position in B (m), spin (+1 CCW / −1 CW seen from above), max thrust (N)."""

    position: np.ndarray
    spin: int
    max_thrust: float


@dataclass(frozen=True, eq=False)
class Joint:
    """One arm joint and the link it moves.

    origin_R, origin_p: pose of the joint frame in the parent (previous joint's, or B) frame.
    axis: unit axis in the joint frame. Limits in rad / m, rad/s / m/s, N·m / N: position
    [lower, upper]; velocity and effort [velocity_min, velocity] and [effort_min, effort]
    (velocity, effort > 0; their minimums < 0, None: −velocity, −effort, symmetric limits).
    """

    name: str
    kind: str  # "revolute" | "prismatic"
    axis: np.ndarray
    origin_R: np.ndarray
    origin_p: np.ndarray
    link: Body
    lower: float
    upper: float
    velocity: float
    effort: float
    velocity_min: float | None = None
    effort_min: float | None = None

    @property
    def velocity_range(self) -> tuple[float, float]:
        return (-self.velocity if self.velocity_min is None else self.velocity_min, self.velocity)

    @property
    def effort_range(self) -> tuple[float, float]:
        return (-self.effort if self.effort_min is None else self.effort_min, self.effort)


@dataclass(frozen=True, eq=False)
class Tool:
    """Tool frame: fixed pose relative to the frame of joint `parent` (index, −1 = the base)."""

    name: str
    kind: str  # "camera" | "gripper" | "sensor" | "none"
    parent: int
    origin_R: np.ndarray
    origin_p: np.ndarray
    size: np.ndarray | None = None   # (3,) m, its box in the tool frame (None: by kind)


@dataclass(frozen=True)
class Gripper:
    """Gripper opening is joint `joint` (index); `open`/`closed` positions of that joint."""

    joint: int
    open: float
    closed: float


@dataclass(frozen=True, eq=False)
class VehicleDescription:
    name: str
    file: str
    sha256: str
    base: Body
    rotors: tuple[Rotor, ...]
    moment_ratio: float  # c_m / c_f (m): yaw reaction torque per newton of thrust
    rotor_time_constant: float  # s, first-order thrust lag (plant model)
    body_torque_max: np.ndarray  # (3,) N·m
    joints: tuple[Joint, ...]
    tool: Tool
    gripper: Gripper | None
    d_am: np.ndarray | None  # (3,) m, the paper's enclosing ellipsoid (checked, not used)
    description: str = ""
    source_text: bytes = field(default=b"", repr=False)
    prop_radius: float | None = None  # m; None: half the smallest distance between two rotors

    @property
    def k(self) -> int:
        return len(self.joints)

    @property
    def n_rotors(self) -> int:
        return len(self.rotors)

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def total_mass(self) -> float:
        return self.base.mass + sum(j.link.mass for j in self.joints)
