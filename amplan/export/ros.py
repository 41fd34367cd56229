"""ROS 2 side of the MCAP contract: topics, message types and definitions, QoS, frame maps.

Message types come from rosbags' ROS 2 Humble typestore (the standard interfaces) plus the
PX4 types read from the upstream .msg files kept in `msg/px4_msgs/` (package data). Schema
texts are written in the layout rosbag2 and mcap-ros2-support use: the main definition, then
for each dependency a line of 80 '=', `MSG: pkg/Type` and its text.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np

from ..rotations import wrap_pi

ROS_DISTRO = "humble"
WORLD_FRAME = "world"
BODY_FRAME = "base_link"
PX4_PACKAGE = "px4_msgs"

# rmw enum values as rosbag2 (metadata version ≤ 8, i.e. Humble) writes them as integers
HISTORY_UNKNOWN = 3          # what rosbag2 records for a publisher (history is not advertised)
RELIABILITY_RELIABLE = 1
DURABILITY_TRANSIENT_LOCAL = 1
DURABILITY_VOLATILE = 2
LIVELINESS_AUTOMATIC = 1
_INFINITE = "    sec: 9223372036\n    nsec: 854775807\n"  # RMW_DURATION_INFINITE
#: The latest time a builtin_interfaces/Time header stamp can hold (int32 sec, uint32 nanosec),
#: in ns: every message stamp of a plan (start time + sample time) must be at most this.
MAX_STAMP_NS = (2 ** 31 - 1) * 1_000_000_000 + 999_999_999


def qos_profiles_yaml(latched: bool) -> str:
    """The `offered_qos_profiles` channel metadata for one reliable publisher.

    Byte-for-byte the YAML rosbag2 (Humble; yaml-cpp `YAML::Dump`, so no trailing newline)
    records: history unknown / depth 0, reliable, volatile or transient-local, infinite
    deadline, lifespan and lease, automatic liveliness.
    """
    durability = DURABILITY_TRANSIENT_LOCAL if latched else DURABILITY_VOLATILE
    return (f"- history: {HISTORY_UNKNOWN}\n  depth: 0\n  reliability: {RELIABILITY_RELIABLE}\n"
            f"  durability: {durability}\n  deadline:\n{_INFINITE}  lifespan:\n{_INFINITE}"
            f"  liveliness: {LIVELINESS_AUTOMATIC}\n  liveliness_lease_duration:\n{_INFINITE}"
            "  avoid_ros_namespace_conventions: false")


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the contract. latched: published once at the start with transient-local
    durability. feedforward: carries model-based inputs, omitted when the plan has none."""

    name: str
    msgtype: str
    latched: bool = False
    feedforward: bool = False

    @property
    def qos(self) -> str:
        return qos_profiles_yaml(self.latched)


TRAJECTORY_SETPOINT = "/fmu/in/trajectory_setpoint"
OFFBOARD_CONTROL_MODE = "/fmu/in/offboard_control_mode"
BASE_POSE = "/amplan/base_pose"
BASE_TWIST = "/amplan/base_twist"
BASE_ACCEL = "/amplan/base_accel"
JOINT_SETPOINT = "/amplan/joint_setpoint"
FEEDFORWARD = "/amplan/feedforward"
ROTOR_THRUST = "/amplan/rotor_thrust"
TOOL_POSE = "/amplan/tool_pose"
SEGMENT = "/amplan/segment"
TF = "/tf"
ROBOT_DESCRIPTION = "/robot_description"
MARKERS = "/amplan/markers"

TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec(TRAJECTORY_SETPOINT, "px4_msgs/msg/TrajectorySetpoint"),
    TopicSpec(OFFBOARD_CONTROL_MODE, "px4_msgs/msg/OffboardControlMode"),
    TopicSpec(BASE_POSE, "geometry_msgs/msg/PoseStamped"),
    TopicSpec(BASE_TWIST, "geometry_msgs/msg/TwistStamped"),
    TopicSpec(BASE_ACCEL, "geometry_msgs/msg/AccelStamped"),
    TopicSpec(JOINT_SETPOINT, "sensor_msgs/msg/JointState"),
    TopicSpec(FEEDFORWARD, "geometry_msgs/msg/WrenchStamped", feedforward=True),
    TopicSpec(ROTOR_THRUST, "std_msgs/msg/Float64MultiArray", feedforward=True),
    TopicSpec(TOOL_POSE, "geometry_msgs/msg/PoseStamped"),
    TopicSpec(SEGMENT, "std_msgs/msg/String"),
    TopicSpec(TF, "tf2_msgs/msg/TFMessage"),
    TopicSpec(ROBOT_DESCRIPTION, "std_msgs/msg/String", latched=True),
    TopicSpec(MARKERS, "visualization_msgs/msg/MarkerArray", latched=True),
)
TOPIC_BY_NAME = {t.name: t for t in TOPICS}
PX4_TYPES = ("px4_msgs/msg/TrajectorySetpoint", "px4_msgs/msg/OffboardControlMode")


def topics_for(has_feedforward: bool) -> tuple[TopicSpec, ...]:
    """The topics a plan is written with (feedforward topics only when the plan has inputs)."""
    return tuple(t for t in TOPICS if has_feedforward or not t.feedforward)


def px4_msg_text(msgtype: str) -> str:
    """Upstream .msg text of a px4_msgs type, e.g. 'px4_msgs/msg/TrajectorySetpoint'."""
    pkg, _, name = msgtype.split("/")
    return (resources.files("amplan.export") / "msg" / pkg / f"{name}.msg").read_text("utf-8")


@lru_cache(maxsize=1)
def typestore():
    """rosbags typestore: ROS 2 Humble interfaces + the px4_msgs types of msg/px4_msgs/."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    for t in PX4_TYPES:
        store.register(get_types_from_msg(px4_msg_text(t), t))
    return store


@lru_cache(maxsize=None)
def message_definition(msgtype: str) -> str:
    """ros2msg schema text with dependencies (see the module docstring).

    px4_msgs types have no dependencies: their text is the upstream file verbatim. Standard
    types are generated from the typestore (field list and constants of the upstream .msg,
    comments and default values dropped), dependencies depth-first in first-use order.
    """
    if msgtype.startswith(PX4_PACKAGE + "/"):
        return px4_msg_text(msgtype)
    text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
    return text


# ---------------------------------------------------------------------------------- frames

def enu_to_ned(v: np.ndarray) -> np.ndarray:
    """World vectors ENU (x east, y north, z up) → NED: (x, y, z) → (y, x, −z). (..., 3)."""
    v = np.asarray(v, dtype=float)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def ned_to_enu(v: np.ndarray) -> np.ndarray:
    """Inverse of enu_to_ned (the map is an involution)."""
    return enu_to_ned(v)


def yaw_enu_to_ned(psi: np.ndarray) -> np.ndarray:
    """ZYX yaw of FLU in ENU → ZYX yaw of FRD in NED: π/2 − ψ wrapped to (−π, π]."""
    return wrap_pi(np.pi / 2 - np.asarray(psi, dtype=float))
