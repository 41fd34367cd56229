"""Read an amplan plan.mcap back: CRC-validated scan (`mcap_info`) and decoded plan (`read_mcap`).

Every record is read linearly with the mcap library's CRC checks (chunk CRCs and the data
section CRC in DataEnd), plus the summary-section CRC in the Footer and each attachment's CRC,
which the library does not check. Messages are decoded with mcap-ros2-support from the schema
texts stored in the file (not from amplan's own type definitions).
"""
from __future__ import annotations

import io
import json
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ExportError
from . import ros

FOOTER_SIZE = 1 + 8 + 8 + 8 + 4   # opcode, length, summary_start, summary_offset_start, crc
MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True)
class TopicStats:
    """One channel: topic, message type, message count, QoS text, transient-local or not."""

    name: str
    msgtype: str
    count: int
    qos: str
    latched: bool


@dataclass(frozen=True)
class AttachmentInfo:
    name: str
    media_type: str
    size: int


@dataclass(frozen=True, eq=False)
class McapInfo:
    """What a CRC-validated scan of an MCAP file finds (no message decoding).

    start_ns/end_ns: first and last message log time (ns); metadata: every metadata record by
    name; compressions: the chunk compressions used ('' = none).
    """

    path: str
    profile: str
    library: str
    topics: tuple[TopicStats, ...]
    message_count: int
    start_ns: int
    end_ns: int
    metadata: dict[str, dict[str, str]]
    attachments: tuple[AttachmentInfo, ...]
    chunk_count: int
    compressions: tuple[str, ...]
    has_statistics: bool

    def topic(self, name: str) -> TopicStats | None:
        return next((t for t in self.topics if t.name == name), None)


@dataclass(frozen=True)
class SegmentRow:
    """A segment as recorded in the `amplan` metadata (times in s, mission time)."""

    index: int
    name: str
    t_start: float
    t_move_end: float
    t_end: float
    gripper: str | None


@dataclass(frozen=True, eq=False)
class PlanRecording:
    """A plan read back from its MCAP file. N samples, k joints, n rotors; world = ENU.

    t (N,) s mission time (stamp_ns − start_time_ns); stamp_ns (N,) int ns.
    base_position, base_velocity, base_acceleration (N, 3) in world; base_quat (N, 4) xyzw;
    base_angular_velocity, base_angular_acceleration (N, 3) in world (as written);
    body_rates, body_angular_acceleration (N, 3) in base_link (Rᵀ·world vector).
    base_jerk (N, 3) ENU, from the PX4 jerk (float32 precision).
    px4_*: the TrajectorySetpoint fields as written (NED, float32 values); px4_timestamp_us (N,).
    joint_position, joint_velocity (N, k); joint_effort (N, k) or None (no feedforward).
    thrust (N,), torque (N, 3) in base_link, rotor_thrust (N, n): None without feedforward.
    tool_position (N, 3), tool_quat (N, 4). segment (N,) int, segment_name/phase/gripper (N,)
    object arrays, moving (N,) bool. metadata: the `amplan` metadata record.
    """

    path: str
    info: McapInfo
    metadata: dict[str, str]
    start_time_ns: int
    stamp_ns: np.ndarray
    t: np.ndarray
    base_position: np.ndarray
    base_quat: np.ndarray
    base_velocity: np.ndarray
    base_angular_velocity: np.ndarray
    body_rates: np.ndarray
    base_acceleration: np.ndarray
    base_angular_acceleration: np.ndarray
    body_angular_acceleration: np.ndarray
    base_jerk: np.ndarray
    px4_timestamp_us: np.ndarray
    px4_position: np.ndarray
    px4_velocity: np.ndarray
    px4_acceleration: np.ndarray
    px4_jerk: np.ndarray
    px4_yaw: np.ndarray
    px4_yawspeed: np.ndarray
    joint_names: tuple[str, ...]
    joint_position: np.ndarray
    joint_velocity: np.ndarray
    joint_effort: np.ndarray | None
    thrust: np.ndarray | None
    torque: np.ndarray | None
    rotor_thrust: np.ndarray | None
    tool_position: np.ndarray
    tool_quat: np.ndarray
    segment: np.ndarray
    segment_name: np.ndarray
    phase: np.ndarray
    moving: np.ndarray
    gripper: np.ndarray
    segments: tuple[SegmentRow, ...]
    urdf: str
    marker_count: int
    mission_yaml: bytes = field(default=b"", repr=False)
    vehicle_yaml: bytes = field(default=b"", repr=False)

    @property
    def n_samples(self) -> int:
        return int(self.t.shape[0])

    @property
    def rate_hz(self) -> float:
        return float(self.metadata.get("rate_hz", "nan"))

    @property
    def has_feedforward(self) -> bool:
        return self.metadata.get("has_feedforward") == "true"

    @property
    def mission_name(self) -> str:
        return self.metadata.get("mission_name", "")

    @property
    def planner(self) -> str:
        return self.metadata.get("planner", "")

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0


# ---------------------------------------------------------------------------------- scanning

@dataclass
class _Scan:
    header: object = None
    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    messages: dict = field(default_factory=dict)   # channel id → list of Message
    attachments: list = field(default_factory=list)
    metadata: dict = field(default_factory=dict)
    statistics: object = None
    chunk_count: int = 0
    compressions: set = field(default_factory=set)


def _scan(path: Path) -> tuple[_Scan, McapInfo]:
    from mcap.records import (Attachment, AttachmentIndex, Channel, Chunk, Header, Message,
                              Metadata, Schema, Statistics)
    from mcap.stream_reader import StreamReader, breakup_chunk

    name = str(path)
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise ExportError(name, f"cannot read the file: {e.strerror or e}") from None
    if len(data) < 2 * len(MAGIC) + FOOTER_SIZE or not data.startswith(MAGIC):
        raise ExportError(name, "not an MCAP file (no MCAP magic at the start)")
    if not data.endswith(MAGIC):
        raise ExportError(name, "truncated MCAP file (no MCAP magic at the end)")
    s = _Scan()
    att_index = []
    try:
        # emit_chunks: count and CRC-check chunks ourselves so compressions are known
        for r in StreamReader(io.BytesIO(data), emit_chunks=True, validate_crcs=True).records:
            if isinstance(r, Chunk):
                s.chunk_count += 1
                s.compressions.add(r.compression)
                for cr in breakup_chunk(r, validate_crc=True):
                    _take(s, cr, Schema, Channel, Message)
            elif isinstance(r, Header):
                s.header = r
            elif isinstance(r, Attachment):
                s.attachments.append(r)
            elif isinstance(r, AttachmentIndex):
                att_index.append(r)
            elif isinstance(r, Metadata):
                s.metadata[r.name] = dict(r.metadata)
            elif isinstance(r, Statistics):
                s.statistics = r
            else:
                _take(s, r, Schema, Channel, Message)
        _check_summary_crc(data)
        for ai in att_index:
            _check_attachment_crc(data, ai)
    except ExportError:
        raise
    except Exception as e:  # mcap raises CRCValidationError, McapError, EndOfFile, struct.error…
        raise ExportError(name, f"corrupted MCAP file: {type(e).__name__}: {e}") from None
    if s.header is None:
        raise ExportError(name, "corrupted MCAP file: no Header record")

    counts = {cid: len(s.messages.get(cid, [])) for cid in s.channels}
    if s.statistics is not None:
        st = s.statistics
        if st.message_count != sum(counts.values()):
            raise ExportError(name, f"inconsistent MCAP file: Statistics counts {st.message_count} "
                                    f"messages, the file holds {sum(counts.values())}")
        for cid, c in st.channel_message_counts.items():
            if counts.get(cid, 0) != c:
                topic = s.channels[cid].topic if cid in s.channels else f"channel {cid}"
                raise ExportError(name, f"inconsistent MCAP file: Statistics counts {c} messages "
                                        f"on {topic}, the file holds {counts.get(cid, 0)}")
    topics = []
    for cid, ch in s.channels.items():
        schema = s.schemas.get(ch.schema_id)
        qos = ch.metadata.get("offered_qos_profiles", "")
        topics.append(TopicStats(ch.topic, schema.name if schema else "", counts[cid], qos,
                                 "durability: 1" in qos or "transient_local" in qos))
    times = [m.log_time for ms in s.messages.values() for m in ms]
    info = McapInfo(
        path=name, profile=s.header.profile, library=s.header.library, topics=tuple(topics),
        message_count=len(times), start_ns=min(times) if times else 0,
        end_ns=max(times) if times else 0, metadata=dict(s.metadata),
        attachments=tuple(AttachmentInfo(a.name, a.media_type, len(a.data)) for a in s.attachments),
        chunk_count=s.chunk_count, compressions=tuple(sorted(s.compressions)),
        has_statistics=s.statistics is not None)
    return s, info


def _take(s: _Scan, r, Schema, Channel, Message) -> None:
    if isinstance(r, Schema):
        s.schemas[r.id] = r
    elif isinstance(r, Channel):
        s.channels[r.id] = r
    elif isinstance(r, Message):
        s.messages.setdefault(r.channel_id, []).append(r)


def _check_summary_crc(data: bytes) -> None:
    """Footer summary_crc: CRC32 of the summary section through the footer's offset field."""
    footer = len(data) - len(MAGIC) - FOOTER_SIZE
    summary_start, _, crc = struct.unpack_from("<QQI", data, footer + 9)
    if summary_start and crc:
        actual = zlib.crc32(data[summary_start:footer + FOOTER_SIZE - 4])
        if actual != crc:
            raise ValueError(f"summary section CRC mismatch (expected {crc:#010x}, "
                             f"calculated {actual:#010x})")


def _check_attachment_crc(data: bytes, index) -> None:
    """An Attachment record ends with the CRC32 of its fields before it (0 = not computed)."""
    start, length = index.offset, index.length
    body = data[start + 9:start + length]
    (crc,) = struct.unpack_from("<I", body, len(body) - 4)
    if crc and zlib.crc32(body[:-4]) != crc:
        raise ValueError(f"CRC mismatch in attachment '{index.name}'")


def mcap_info(path) -> McapInfo:
    """Scan an MCAP file with every CRC checked; raises ExportError naming the file."""
    return _scan(Path(path))[1]


# ---------------------------------------------------------------------------------- decoding

_PER_SAMPLE = (ros.TRAJECTORY_SETPOINT, ros.OFFBOARD_CONTROL_MODE, ros.BASE_POSE, ros.BASE_TWIST,
               ros.BASE_ACCEL, ros.JOINT_SETPOINT, ros.TOOL_POSE, ros.SEGMENT, ros.TF)
_FEEDFORWARD = (ros.FEEDFORWARD, ros.ROTOR_THRUST)


def _xyz(v) -> list[float]:
    return [v.x, v.y, v.z]


def _stamp(h) -> int:
    return int(h.stamp.sec) * 1_000_000_000 + int(h.stamp.nanosec)


def read_mcap(path) -> PlanRecording:
    """Read a plan.mcap written by `write_mcap` (CRC-validated) into arrays.

    Raises ExportError naming the file when it is unreadable, corrupted (any CRC), not an amplan
    plan (no `amplan` metadata record, missing topics) or internally inconsistent (per-sample
    topics with different counts or stamps, headers in the wrong frame).
    """
    from mcap_ros2.decoder import DecoderFactory

    path = Path(path)
    name = str(path)
    s, info = _scan(path)
    md = s.metadata.get("amplan")
    if md is None:
        raise ExportError(name, "not an amplan plan file: no 'amplan' metadata record")
    has_ff = md.get("has_feedforward") == "true"
    by_topic = {ch.topic: cid for cid, ch in s.channels.items()}
    needed = [*_PER_SAMPLE, ros.ROBOT_DESCRIPTION, ros.MARKERS, *(_FEEDFORWARD if has_ff else ())]
    missing = [t for t in needed if t not in by_topic]
    if missing:
        raise ExportError(name, f"not a complete amplan plan file: missing topics {missing}")

    factory = DecoderFactory()

    def decoded(topic: str) -> list:
        cid = by_topic[topic]
        ch = s.channels[cid]
        msgs = sorted(s.messages.get(cid, []), key=lambda m: (m.log_time, m.sequence))
        try:
            dec = factory.decoder_for(ch.message_encoding, s.schemas.get(ch.schema_id))
            if dec is None:
                raise ValueError(f"no ros2msg/cdr decoder for encoding '{ch.message_encoding}'")
            return [(m.log_time, dec(m.data)) for m in msgs]
        except Exception as e:
            raise ExportError(name, f"cannot decode {topic}: {type(e).__name__}: {e}") from None

    pose = decoded(ros.BASE_POSE)
    N = len(pose)
    if N == 0:
        raise ExportError(name, f"no messages on {ros.BASE_POSE}")
    log_ns = np.array([lt for lt, _ in pose], dtype=np.int64)

    def per_sample(topic: str, frame: str | None) -> list:
        out = decoded(topic)
        if len(out) != N:
            raise ExportError(name, f"inconsistent plan file: {len(out)} messages on {topic}, "
                                    f"{N} on {ros.BASE_POSE}")
        lt = np.array([x for x, _ in out], dtype=np.int64)
        if not np.array_equal(lt, log_ns):
            i = int(np.argmax(lt != log_ns))
            raise ExportError(name, f"inconsistent plan file: {topic} message {i} logged at "
                                    f"{lt[i]} ns, {ros.BASE_POSE} at {log_ns[i]} ns")
        msgs = [m for _, m in out]
        if frame is not None:
            for i, m in enumerate(msgs):
                if m.header.frame_id != frame or _stamp(m.header) != log_ns[i]:
                    raise ExportError(name, f"inconsistent plan file: {topic} message {i} has "
                                            f"header ({m.header.frame_id!r}, "
                                            f"{_stamp(m.header)} ns), expected ({frame!r}, "
                                            f"{log_ns[i]} ns)")
        return msgs

    poses = [m for _, m in pose]
    for i, m in enumerate(poses):
        if m.header.frame_id != ros.WORLD_FRAME or _stamp(m.header) != log_ns[i]:
            raise ExportError(name, f"inconsistent plan file: {ros.BASE_POSE} message {i} header "
                                    f"({m.header.frame_id!r}, {_stamp(m.header)} ns)")
    sp = per_sample(ros.TRAJECTORY_SETPOINT, None)
    twist = per_sample(ros.BASE_TWIST, ros.WORLD_FRAME)
    accel = per_sample(ros.BASE_ACCEL, ros.WORLD_FRAME)
    joints = per_sample(ros.JOINT_SETPOINT, ros.BODY_FRAME)
    tool = per_sample(ros.TOOL_POSE, ros.WORLD_FRAME)
    segs = per_sample(ros.SEGMENT, None)
    per_sample(ros.OFFBOARD_CONTROL_MODE, None)

    base_p = np.array([_xyz(m.pose.position) for m in poses])
    base_q = np.array([_xyz(m.pose.orientation) + [m.pose.orientation.w] for m in poses])
    Rm = ros.quat_to_matrix(base_q)
    w_world = np.array([_xyz(m.twist.angular) for m in twist])
    dw_world = np.array([_xyz(m.accel.angular) for m in accel])
    f32 = np.float32
    px4_pos = np.array([m.position for m in sp], dtype=f32)
    px4_jerk = np.array([m.jerk for m in sp], dtype=f32)
    joint_names = tuple(joints[0].name) if joints else ()
    k = len(joint_names)
    j_eff = None
    if has_ff:
        j_eff = np.array([list(m.effort) for m in joints], dtype=float).reshape(N, k)
        wrench = per_sample(ros.FEEDFORWARD, ros.BODY_FRAME)
        rotor = per_sample(ros.ROTOR_THRUST, None)
        thrust = np.array([m.wrench.force.z for m in wrench])
        torque = np.array([_xyz(m.wrench.torque) for m in wrench])
        rotor_thrust = np.array([list(m.data) for m in rotor], dtype=float)
    else:
        thrust = torque = rotor_thrust = None
    seg_json = []
    for i, m in enumerate(segs):
        try:
            seg_json.append(json.loads(m.data))
        except ValueError as e:
            raise ExportError(name, f"{ros.SEGMENT} message {i} is not JSON: {e}") from None
    try:
        rows = tuple(SegmentRow(int(d["index"]), d["name"], float(d["t_start"]),
                                float(d["t_move_end"]), float(d["t_end"]), d.get("gripper"))
                     for d in json.loads(md.get("segments", "[]")))
        start = int(md.get("start_time_ns", "0"))
    except (ValueError, KeyError, TypeError) as e:
        raise ExportError(name, f"bad 'amplan' metadata record: {type(e).__name__}: {e}") from None
    urdf_msgs = decoded(ros.ROBOT_DESCRIPTION)
    markers = decoded(ros.MARKERS)
    atts = {a.name: bytes(a.data) for a in s.attachments}
    return PlanRecording(
        path=name, info=info, metadata=dict(md), start_time_ns=start, stamp_ns=log_ns,
        t=(log_ns - start) / 1e9,
        base_position=base_p, base_quat=base_q,
        base_velocity=np.array([_xyz(m.twist.linear) for m in twist]),
        base_angular_velocity=w_world,
        body_rates=np.einsum("nji,nj->ni", Rm, w_world),
        base_acceleration=np.array([_xyz(m.accel.linear) for m in accel]),
        base_angular_acceleration=dw_world,
        body_angular_acceleration=np.einsum("nji,nj->ni", Rm, dw_world),
        base_jerk=ros.ned_to_enu(px4_jerk.astype(float)),
        px4_timestamp_us=np.array([m.timestamp for m in sp], dtype=np.int64),
        px4_position=px4_pos,
        px4_velocity=np.array([m.velocity for m in sp], dtype=f32),
        px4_acceleration=np.array([m.acceleration for m in sp], dtype=f32),
        px4_jerk=px4_jerk,
        px4_yaw=np.array([m.yaw for m in sp], dtype=f32),
        px4_yawspeed=np.array([m.yawspeed for m in sp], dtype=f32),
        joint_names=joint_names,
        joint_position=np.array([list(m.position) for m in joints], dtype=float).reshape(N, k),
        joint_velocity=np.array([list(m.velocity) for m in joints], dtype=float).reshape(N, k),
        joint_effort=j_eff, thrust=thrust, torque=torque, rotor_thrust=rotor_thrust,
        tool_position=np.array([_xyz(m.pose.position) for m in tool]),
        tool_quat=np.array([_xyz(m.pose.orientation) + [m.pose.orientation.w] for m in tool]),
        segment=np.array([d["index"] for d in seg_json], dtype=int),
        segment_name=np.array([d["name"] for d in seg_json], dtype=object),
        phase=np.array([d["phase"] for d in seg_json], dtype=object),
        moving=np.array([d["phase"] == "move" for d in seg_json], dtype=bool),
        gripper=np.array([d.get("gripper") for d in seg_json], dtype=object),
        segments=rows,
        urdf=urdf_msgs[0][1].data if urdf_msgs else "",
        marker_count=len(markers[0][1].markers) if markers else 0,
        mission_yaml=atts.get(md.get("mission_attachment") or "mission.yaml", b""),
        vehicle_yaml=atts.get(md.get("vehicle_attachment") or "vehicle.yaml", b""))
