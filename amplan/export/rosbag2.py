"""The `rosbag2` metadata record, as rosbag2's MCAP storage plugin (Jazzy) writes it.

rosbag2_storage_mcap (ros2/rosbag2, branch jazzy, src/mcap_storage.cpp `update_metadata`) writes
a metadata record named `rosbag2` with one key, `serialized_metadata`: the bag's BagMetadata as
rosbag2_storage's YAML encoder (`include/rosbag2_storage/yaml.hpp`, `convert<BagMetadata>`)
builds it, dumped by yaml-cpp. On reading, the plugin (`read_metadata`) decodes it and takes
the metadata version from it; a record without it makes Jazzy warn ("did not contain key
'serialized_metadata'") and guess version 8. The writer records the final state, as rosbag2
does when it closes the bag. The channels' `offered_qos_profiles` stay in the integer form
(ros.qos_profiles_yaml): Humble's reader needs it, and Jazzy's QoS decoder (qos.cpp
`convert<rclcpp::QoS>::decode`) recognizes it by itself whatever the version says.

What is not like a recording: no `topic_type_hash` (type description hashes, RIHS01) per
channel and an empty `type_description_hash`, which rosbag2 only uses to tell types apart.
"""
from __future__ import annotations

VERSION = 9                       # rosbag2_storage BagMetadata::version on Jazzy
STORAGE_IDENTIFIER = "mcap"
_INFINITE = {"sec": 9223372036, "nsec": 854775807}   # RMW_DURATION_INFINITE


def _qos(latched: bool) -> dict:
    """One offered QoS profile, version 9 form (rmw's enum names), as ros.qos_profiles_yaml."""
    return {"history": "unknown", "depth": 0, "reliability": "reliable",
            "durability": "transient_local" if latched else "volatile",
            "deadline": _INFINITE, "lifespan": _INFINITE, "liveliness": "automatic",
            "liveliness_lease_duration": _INFINITE, "avoid_ros_namespace_conventions": False}


def bag_metadata(topics: list[tuple[str, str, bool, int]], start_ns: int, end_ns: int,
                 file_name: str, ros_distro: str) -> dict:
    """BagMetadata as convert<BagMetadata>::encode orders it. topics: (name, type, latched,
    message count) in channel order; start_ns, end_ns: first and last log time."""
    count = sum(n for *_, n in topics)
    duration = {"nanoseconds": int(end_ns) - int(start_ns)}
    starting = {"nanoseconds_since_epoch": int(start_ns)}
    return {
        "version": VERSION,
        "storage_identifier": STORAGE_IDENTIFIER,
        "duration": duration,
        "starting_time": starting,
        "message_count": count,
        "topics_with_message_count": [
            {"topic_metadata": {"name": name, "type": msgtype, "serialization_format": "cdr",
                                "offered_qos_profiles": [_qos(latched)],
                                "type_description_hash": ""},
             "message_count": n} for name, msgtype, latched, n in topics],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [file_name],
        "files": [{"path": file_name, "starting_time": starting, "duration": duration,
                   "message_count": count}],
        "custom_data": None,      # an empty map: yaml-cpp writes a null node
        "ros_distro": ros_distro,
    }


def _scalar(v) -> str:
    if v is None:
        return "~"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    s = str(v)
    plain = s and s.strip() == s and not any(c in s for c in ":#{}[],&*!|>'\"%@`\n") \
        and s.lower() not in ("~", "null", "true", "false", "yes", "no", "on", "off") \
        and not s[0].isdigit() and s[0] not in "-?"
    return s if plain else '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _emit(v, indent: int, out: list[str], in_seq: bool = False) -> None:
    """yaml-cpp's block style (YAML::Dump): 2 spaces per level, '- ' items."""
    pad = " " * indent
    if isinstance(v, dict):
        for j, (k, x) in enumerate(v.items()):
            lead = "" if (in_seq and j == 0) else pad
            if isinstance(x, (dict, list)) and x:
                out.append(f"{lead}{k}:")
                _emit(x, indent + 2, out)
            else:
                out.append(f"{lead}{k}: {_scalar(x) if x != [] else '[]'}")
    else:
        for x in v:
            if isinstance(x, dict):
                out.append(f"{pad}- ")
                body: list[str] = []
                _emit(x, indent + 2, body, in_seq=True)
                out[-1] += body[0]
                out.extend(body[1:])
            else:
                out.append(f"{pad}- {_scalar(x)}")


def rosbag2_metadata(topics: list[tuple[str, str, bool, int]], start_ns: int, end_ns: int,
                     file_name: str, ros_distro: str) -> dict[str, str]:
    """The `rosbag2` metadata record: {'serialized_metadata': YAML of bag_metadata(...)}."""
    lines: list[str] = []
    _emit(bag_metadata(topics, start_ns, end_ns, file_name, ros_distro), 0, lines)
    return {"serialized_metadata": "\n".join(lines)}
