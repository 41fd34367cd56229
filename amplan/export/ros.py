"""ROS 2 side of the MCAP contract: topics, message types and definitions, QoS, frame maps.

Message definitions are the upstream .msg files shipped in `msg/` (see msg/SOURCES.txt: ROS 2
Jazzy's common_interfaces, geometry2 and rcl_interfaces; px4_msgs of the PX4 release chosen),
comments and default values intact. Schema texts are built from them as rosbag2 (Jazzy,
rosbag2_cpp's LocalMessageDefinitionSource) builds them: the main file, then each dependency
not yet written, depth-first, in sorted order, each after a blank line, a line of 80 '=' and
`MSG: pkg/Type`. Messages are serialized with rosbags' ROS 2 Jazzy typestore plus the px4_msgs
types read from the shipped files (the same layouts as the texts; tests check it).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np

from ..rotations import wrap_pi

ROS_DISTRO = "jazzy"
MSG_DIR = "ros2-jazzy"          # msg/<MSG_DIR>/<package>/<Type>.msg
WORLD_FRAME = "world"
BODY_FRAME = "base_link"
PX4_PACKAGE = "px4_msgs"

# rmw enum values as rosbag2 up to metadata version 8 writes them, as integers: Humble's reader
# needs them so, and Jazzy's (rosbag2_storage qos.cpp) recognizes the integer form by itself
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


def px4_release(px4: str) -> str:
    """'v1.16' → 'release-1.16', the folder of that release's px4_msgs texts."""
    return "release-" + px4.removeprefix("v")


def msg_text(msgtype: str, px4: str = "v1.16") -> str:
    """Upstream .msg text of a type, e.g. 'px4_msgs/msg/TrajectorySetpoint' (of PX4 `px4`) or
    'geometry_msgs/Pose' (of ROS 2 Jazzy)."""
    m = _TYPENAME.match(msgtype)
    if m is None:
        raise ValueError(f"not a message type name: {msgtype!r}")
    pkg, name = m.group(1), m.group(2)
    folder = (PX4_PACKAGE, px4_release(px4)) if pkg == PX4_PACKAGE else (MSG_DIR, pkg)
    return (resources.files("amplan.export").joinpath("msg", *folder, f"{name}.msg")
            .read_text("utf-8"))


def px4_msg_text(msgtype: str, px4: str = "v1.16") -> str:
    """Upstream .msg text of a px4_msgs type, e.g. 'px4_msgs/msg/TrajectorySetpoint'."""
    return msg_text(msgtype, px4)


# rosbag2_cpp local_message_definition_source.cpp: PACKAGE_TYPENAME_REGEX, MSG_FIELD_TYPE_REGEX
_TYPENAME = re.compile(r"^([a-zA-Z0-9_]+)/(?:msg/|srv/)?([a-zA-Z0-9_]+)$")
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
               "int32", "uint32", "int64", "uint64", "string"}


def _dependencies(text: str, package: str) -> list[str]:
    """The message types a .msg text uses, as rosbag2 finds them (sorted, like its std::set)."""
    deps = set()
    for m in _FIELD_TYPE.finditer(text):
        t = m.group(1)
        if t not in _PRIMITIVES:
            deps.add(t if "/" in t else f"{package}/{t}")
    return sorted(deps)


def typestore(px4: str = "v1.16"):
    """rosbags typestore: ROS 2 Jazzy interfaces + the px4_msgs types of PX4 release `px4`
    (one store per release, however it is asked for)."""
    return _typestore(px4)


@lru_cache(maxsize=4)
def _typestore(px4: str):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    for t in PX4_TYPES:
        store.register(get_types_from_msg(px4_msg_text(t, px4), t))
    return store


@lru_cache(maxsize=None)
def message_definition(msgtype: str, px4: str = "v1.16") -> str:
    """ros2msg schema text with dependencies, built as rosbag2 builds it (module docstring)."""
    seen: set[str] = set()
    delimiter = "=" * 80 + "\n"

    def full(name: str, depth: int) -> str:
        if depth <= 0:
            raise ValueError(f"definition of {msgtype} nests too deep")
        text = msg_text(name, px4)
        out = [text]
        for dep in _dependencies(text, _TYPENAME.match(name).group(1)):
            if dep not in seen:
                seen.add(dep)
                out.append(f"\n{delimiter}MSG: {dep}\n" + full(dep, depth - 1))
        return "".join(out)

    return full(msgtype, 50)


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
