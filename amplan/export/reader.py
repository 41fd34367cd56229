"""Read an amplan plan.mcap back: CRC-validated scan (`mcap_info`) and decoded plan (`read_mcap`).

The records come from mcap_scan's CRC-validated scan, which also gives the McapInfo summary
here (with the Statistics record checked against what the file holds). Messages are decoded
from the schema texts stored in the file (not from amplan's own type definitions), as
mcap-ros2-support decodes them: topics whose messages share one CDR layout in bulk as numpy
columns (cdr_bulk), because decoding them one by one in pure Python made `amplan verify` slow;
any other topic, or one failing a check, message by message by mcap-ros2-support, which raises
the errors. This module checks that the file is a complete, consistent amplan plan and
assembles the PlanRecording. `_read_generic` is the reference path alone (library scan,
mcap-ros2-support decoder), kept for the tests.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ExportError
from ..rotations import quat_to_matrix
from . import ros
from .cdr_bulk import _bulk, _Table
from .mcap_scan import _Scan, _scan_file
from .mcap_scan import _Fallback, _scan_fast  # noqa: F401 – the tests reach them as reader._…


class InconsistentPlanError(ExportError):
    """A readable plan file whose topics disagree (a missing or extra sample, a header in the
    wrong frame or at the wrong time). Exit code 1: what PX4 would be sent is not the plan."""

    exit_code = 1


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

    N counts every sample of the file: lead-in, the plan's own samples, tail (phase 'lead_in',
    'move', 'hold', 'tail'; in_mission marks the plan's). t (N,) s mission time
    (stamp_ns − mission_start_ns; < 0 in the lead-in); stamp_ns (N,) int ns.
    base_position, base_velocity, base_acceleration (N, 3) in world; base_quat (N, 4) xyzw;
    base_angular_velocity, base_angular_acceleration (N, 3) in world (as written);
    body_rates, body_angular_acceleration (N, 3) in base_link (Rᵀ·world vector).
    base_jerk (N, 3) ENU, from the PX4 jerk (float32 precision; NaN: not controlled, what amplan
    writes).
    px4_*: the TrajectorySetpoint fields as written (NED, float32 values); px4_timestamp_us (N,).
    joint_position, joint_velocity (N, k); joint_effort (N, k) or None (no feedforward).
    thrust (N,), torque (N, 3) in base_link, rotor_thrust (N, n): None without feedforward.
    tool_position (N, 3), tool_quat (N, 4). segment (N,) int, segment_name/phase/gripper (N,)
    object arrays, moving (N,) bool. metadata: the `amplan` metadata record.
    px4_offboard: OffboardControlMode's flags as written, name → (N,) bool.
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
    mission_start_ns: int = 0
    px4_offboard: dict = field(default_factory=dict, repr=False)

    @property
    def n_samples(self) -> int:
        return int(self.t.shape[0])

    @property
    def in_mission(self) -> np.ndarray:
        """(N,) bool: the plan's own samples (not the lead-in or the tail)."""
        return ~np.isin(self.phase, ("lead_in", "tail"))

    @property
    def lead_in_s(self) -> float:
        return float(self.metadata.get("lead_in_s", "0"))

    @property
    def tail_s(self) -> float:
        return float(self.metadata.get("tail_s", "0"))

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
        """The mission's duration (s), lead-in and tail excluded."""
        t = self.t[self.in_mission]
        return float(t[-1] - t[0]) if t.size else 0.0


# ---------------------------------------------------------------------------------- scanning

def _scan(path: Path, fast: bool = True) -> tuple[_Scan, McapInfo]:
    """CRC-validated scan. fast=False: the mcap library's StreamReader only (reference)."""
    s = _scan_file(path, fast)
    return s, _info(str(path), s)


def _info(name: str, s: _Scan) -> McapInfo:
    """What the scan found; ExportError when its Statistics record does not count the messages
    the file holds."""
    counts = {cid: len(s.messages[cid]) if cid in s.messages else 0 for cid in s.channels}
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
    n_messages = sum(len(m) for m in s.messages.values())
    starts = [int(m.log_time.min()) for m in s.messages.values() if len(m)]
    ends = [int(m.log_time.max()) for m in s.messages.values() if len(m)]
    return McapInfo(
        path=name, profile=s.header.profile, library=s.header.library, topics=tuple(topics),
        message_count=n_messages, start_ns=min(starts) if starts else 0,
        end_ns=max(ends) if ends else 0, metadata=dict(s.metadata),
        attachments=tuple(AttachmentInfo(a.name, a.media_type, len(a.data)) for a in s.attachments),
        chunk_count=s.chunk_count, compressions=tuple(sorted(s.compressions)),
        has_statistics=s.statistics is not None)


def check_metadata(name: str, md: dict) -> None:
    """ExportError listing every problem of an `amplan` metadata record (see metadata_check)."""
    from .metadata_check import metadata_problems

    problems = metadata_problems(md)
    if problems:
        raise ExportError(name, "bad 'amplan' metadata record:\n  - " + "\n  - ".join(problems))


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

    Topics whose messages all share one CDR layout (every per-sample topic of a plan amplan
    wrote) are decoded in bulk with numpy; any other topic, and any topic failing a check, goes
    through mcap-ros2-support's decoder, which gives exactly the same arrays and errors.
    """
    return _read_bulk(Path(path))


# ------------------------------------------------------------------------ reading a plan file
#
# A topic is read as a cdr_bulk _Table (or _Strings) when it decodes in bulk, else as _Objects
# (its messages decoded by mcap-ros2-support), which has the same methods.

class _Objects:
    """Messages decoded by mcap-ros2-support; the reference path's array expressions."""

    def __init__(self, msgs: list):
        self.msgs = msgs

    def get(self, path: str) -> list:
        out = self.msgs
        for name in path.split("."):
            out = [getattr(m, name) for m in out]
        return out

    def vec(self, path: str) -> np.ndarray:
        return np.array([_xyz(v) for v in self.get(path)])

    def quat(self, path: str) -> np.ndarray:
        return np.array([_xyz(q) + [q.w] for q in self.get(path)])

    def arr(self, path: str, dtype) -> np.ndarray:
        return np.array(self.get(path), dtype=dtype)

    def seq(self, path: str) -> np.ndarray:
        return np.array([list(v) for v in self.get(path)], dtype=float)

    def scalar(self, path: str) -> np.ndarray:
        return np.array(self.get(path))

    def names0(self, path: str) -> tuple[str, ...]:
        return tuple(getattr(self.msgs[0], path)) if self.msgs else ()

    def strings(self, path: str) -> list[str]:
        return self.get(path)


# the fields read_mcap reads of each topic, as _Table.require takes them
_HEADER = (("header.stamp.sec", "<i4|<u4"), ("header.stamp.nanosec", "<u4|<i4"),
           ("header.frame_id", "text"))
_POSE = _HEADER + tuple((f"pose.position.{c}", "<f8") for c in "xyz") \
    + tuple((f"pose.orientation.{c}", "<f8") for c in "xyzw")
_TWIST = _HEADER + tuple((f"twist.{v}.{c}", "<f8") for v in ("linear", "angular") for c in "xyz")
_ACCEL = _HEADER + tuple((f"accel.{v}.{c}", "<f8") for v in ("linear", "angular") for c in "xyz")
_WRENCH = _HEADER + (("wrench.force.z", "<f8"),) + tuple((f"wrench.torque.{c}", "<f8")
                                                         for c in "xyz")
_SETPOINT = (("timestamp", "<u8"), *((f, "<f4", True) for f in
                                     ("position", "velocity", "acceleration", "jerk")),
             ("yaw", "<f4"), ("yawspeed", "<f4"))
_JOINTS = _HEADER + (("name", "texts"), ("position", "<f8", True), ("velocity", "<f8", True),
                     ("effort", "<f8", True))
_FLOATS = (("data", "<f8", True),)
_TEXT = (("data", "text"),)


class _PlanFile:
    """A scanned plan file that holds the `amplan` metadata record and every topic read_mcap
    needs (else ExportError), and the checks and reads both read paths share.

    trace: filled with topic → 'bulk' or 'decoder' (how it was read).
    """

    def __init__(self, path: Path, fast: bool, trace: dict | None = None):
        self.name = name = str(path)
        s, self.info = _scan(path, fast)
        self.s = s
        md = s.metadata.get("amplan")
        if md is None:
            raise ExportError(name, "not an amplan plan file: no 'amplan' metadata record")
        check_metadata(name, md)
        self.md = md
        self.has_ff = has_ff = md.get("has_feedforward") == "true"
        self.by_topic = by_topic = {ch.topic: cid for cid, ch in s.channels.items()}
        needed = [*_PER_SAMPLE, ros.ROBOT_DESCRIPTION, ros.MARKERS,
                  *(_FEEDFORWARD if has_ff else ())]
        missing = [t for t in needed if t not in by_topic]
        if missing:
            raise ExportError(name, f"not a complete amplan plan file: missing topics {missing}")
        self.trace = {} if trace is None else trace
        self._factory = None

    def decoded(self, topic: str) -> list:
        """(log time, message) of every message on `topic`, in (log time, sequence) order,
        decoded by mcap-ros2-support."""
        from mcap_ros2.decoder import DecoderFactory

        if self._factory is None:
            self._factory = DecoderFactory()
        self.trace[topic] = "decoder"
        s = self.s
        cid = self.by_topic[topic]
        ch = s.channels[cid]
        ms = s.messages.get(cid)
        recs = sorted(ms.records(), key=lambda r: (r[0], r[1])) if ms is not None else []
        try:
            dec = self._factory.decoder_for(ch.message_encoding, s.schemas.get(ch.schema_id))
            if dec is None:
                raise ValueError(f"no ros2msg/cdr decoder for encoding '{ch.message_encoding}'")
            return [(lt, dec(data)) for lt, _, data in recs]
        except Exception as e:
            raise ExportError(self.name,
                              f"cannot decode {topic}: {type(e).__name__}: {e}") from None

    def bulk(self, topic: str, fields, check=None):
        """The topic as a _Table/_Strings if it decodes in bulk and passes `check`, else None."""
        try:
            t = _bulk(self.s, self.by_topic[topic]).require(fields)
            if check is not None and not check(t):
                return None
        except Exception:  # noqa: BLE001 – the reference decoder reads it (and words any error)
            return None
        self.trace[topic] = "bulk"
        return t

    def base_pose(self) -> tuple[np.ndarray, list]:
        """Log times (int64 ns) and decoded messages of the base pose, the topic that sets the
        samples: at least one, each stamped with its log time in the world frame."""
        name = self.name
        out = self.decoded(ros.BASE_POSE)
        if len(out) == 0:
            raise ExportError(name, f"no messages on {ros.BASE_POSE}")
        log_ns = np.array([lt for lt, _ in out], dtype=np.int64)
        msgs = [m for _, m in out]
        for i, m in enumerate(msgs):
            if m.header.frame_id != ros.WORLD_FRAME or _stamp(m.header) != log_ns[i]:
                raise InconsistentPlanError(name, f"inconsistent plan file: {ros.BASE_POSE} message {i} "
                                        f"header ({m.header.frame_id!r}, {_stamp(m.header)} ns)")
        return log_ns, msgs

    def per_sample(self, topic: str, frame: str | None, log_ns: np.ndarray) -> list:
        """The decoded messages of a per-sample topic: one logged at each of `log_ns`, each
        stamped with its log time in `frame` (frame None: no header)."""
        name = self.name
        out = self.decoded(topic)
        lt = np.array([x for x, _ in out], dtype=np.int64)
        self.check_samples(topic, lt, log_ns)
        msgs = [m for _, m in out]
        if frame is not None:
            for i, m in enumerate(msgs):
                if m.header.frame_id != frame or _stamp(m.header) != log_ns[i]:
                    raise InconsistentPlanError(
                        name, f"inconsistent plan file: {topic} message {i} "
                              f"(t = {self.when(log_ns[i])}) has "
                                            f"header ({m.header.frame_id!r}, "
                                            f"{_stamp(m.header)} ns), expected ({frame!r}, "
                                            f"{log_ns[i]} ns)")
        return msgs

    def when(self, log_ns: int) -> str:
        """A log time as mission time, e.g. '2.350 s'."""
        try:
            start = int(self.md.get("mission_start_ns", self.md.get("start_time_ns", "0")))
        except ValueError:
            start = 0
        return f"{(int(log_ns) - start) / 1e9:.3f} s"

    def check_samples(self, topic: str, lt: np.ndarray, log_ns: np.ndarray) -> None:
        """`topic` has one message at each sample time of the base pose, and no other: else
        InconsistentPlanError naming the first time missing on one of the two topics."""
        if lt.shape == log_ns.shape and np.array_equal(lt, log_ns):
            return
        missing = np.setdiff1d(log_ns, lt)
        extra = np.setdiff1d(lt, log_ns)
        if missing.size:
            where = f"{topic} has no message at t = {self.when(missing[0])}"
        elif extra.size:
            where = f"{ros.BASE_POSE} has no message at t = {self.when(extra[0])} ({topic} has)"
        else:
            i = int(np.argmax(np.sort(lt) != lt)) if lt.shape == log_ns.shape else 0
            where = f"{topic} messages out of order or repeated (message {i})"
        raise InconsistentPlanError(self.name, f"inconsistent plan file: {where}; {lt.shape[0]} "
                                               f"messages on {topic}, {log_ns.shape[0]} on "
                                               f"{ros.BASE_POSE}")

    def segments(self, texts) -> tuple[list, tuple[SegmentRow, ...], int]:
        """The JSON of each /amplan/segment message (texts), and the segment rows and mission
        start time (ns) of the `amplan` metadata record."""
        name, md = self.name, self.md
        seg_json = []
        for i, text in enumerate(texts):
            try:
                seg_json.append(json.loads(text))
            except ValueError as e:
                raise ExportError(name, f"{ros.SEGMENT} message {i} is not JSON: {e}") from None
        try:
            rows = tuple(SegmentRow(int(d["index"]), d["name"], float(d["t_start"]),
                                    float(d["t_move_end"]), float(d["t_end"]), d.get("gripper"))
                         for d in json.loads(md.get("segments", "[]")))
            start = int(md.get("mission_start_ns", md.get("start_time_ns", "0")))
        except (ValueError, KeyError, TypeError) as e:
            msg = f"bad 'amplan' metadata record: {type(e).__name__}: {e}"
            raise ExportError(name, msg) from None
        return seg_json, rows, start

    def start_time_ns(self) -> int:
        """The file's start time (ns) of the metadata (0 when unreadable: segments() checks)."""
        try:
            return int(self.md.get("start_time_ns", "0"))
        except ValueError:
            return 0

    def attachment(self, what: str) -> bytes:
        """The attachment the metadata names for `what` ('mission', 'vehicle'; default name
        `what`.yaml), b"" when there is none."""
        atts = {a.name: bytes(a.data) for a in self.s.attachments}
        return atts.get(self.md.get(f"{what}_attachment") or f"{what}.yaml", b"")


def _segment_columns(seg_json: list) -> dict:
    """PlanRecording's per-sample segment fields, from the segment JSON of each sample."""
    return dict(segment=np.array([d["index"] for d in seg_json], dtype=int),
                segment_name=np.array([d["name"] for d in seg_json], dtype=object),
                phase=np.array([d["phase"] for d in seg_json], dtype=object),
                moving=np.array([d["phase"] == "move" for d in seg_json], dtype=bool),
                gripper=np.array([d.get("gripper") for d in seg_json], dtype=object))


def _read_bulk(path: Path, trace: dict | None = None) -> PlanRecording:
    """read_mcap; trace (optional): filled with topic → 'bulk' or 'decoder' (how it was read)."""
    plan = _PlanFile(path, True, trace)
    rows = _Rows(plan)
    sp = rows(ros.TRAJECTORY_SETPOINT, None, _SETPOINT)
    twist = rows(ros.BASE_TWIST, ros.WORLD_FRAME, _TWIST)
    accel = rows(ros.BASE_ACCEL, ros.WORLD_FRAME, _ACCEL)
    joints = rows(ros.JOINT_SETPOINT, ros.BODY_FRAME, _JOINTS)
    tool = rows(ros.TOOL_POSE, ros.WORLD_FRAME, _POSE)
    segs = rows(ros.SEGMENT, None, _TEXT)
    offboard = rows(ros.OFFBOARD_CONTROL_MODE, None, ())
    N, log_ns, pose = rows.n, rows.log_ns, rows.pose
    joint_names = joints.names0("name")
    k = len(joint_names)
    ff = _feedforward_columns(plan, rows, joints, N, k)
    seg_json, seg_rows, start = plan.segments(segs.strings("data"))
    return PlanRecording(
        path=plan.name, info=plan.info, metadata=dict(plan.md),
        start_time_ns=plan.start_time_ns(), mission_start_ns=start,
        stamp_ns=log_ns, t=(log_ns - start) / 1e9, px4_offboard=_flags(offboard),
        **_base_columns(pose.vec("pose.position"), pose.quat("pose.orientation"),
                        twist, accel),
        **_setpoint_columns(sp),
        joint_names=joint_names,
        joint_position=joints.seq("position").reshape(N, k),
        joint_velocity=joints.seq("velocity").reshape(N, k),
        **ff,
        tool_position=tool.vec("pose.position"),
        tool_quat=tool.quat("pose.orientation"),
        **_segment_columns(seg_json),
        segments=seg_rows,
        **_latched_fields(plan),
        mission_yaml=plan.attachment("mission"),
        vehicle_yaml=plan.attachment("vehicle"))


class _Rows:
    """The per-sample topics of a plan file as bulk tables where they decode in bulk, else as
    _Objects; the base pose sets the samples (n, log_ns) and every other topic is checked
    against it (plan.per_sample's checks)."""

    def __init__(self, plan: _PlanFile):
        self.plan = plan
        pose = plan.bulk(ros.BASE_POSE, _POSE,
                         lambda t: t.text_is("header.frame_id", ros.WORLD_FRAME)
                         and np.array_equal(t.stamp_ns(), t.log_ns))
        if pose is not None:
            self.n, self.log_ns = pose.n, pose.log_ns
        else:
            self.log_ns, msgs = plan.base_pose()
            self.n = len(self.log_ns)
            pose = _Objects(msgs)
        self.pose = pose

    def __call__(self, topic: str, frame: str | None, fields):
        N, log_ns = self.n, self.log_ns

        def check(t) -> bool:
            return (t.n == N and np.array_equal(t.log_ns, log_ns)
                    and (frame is None or (t.text_is("header.frame_id", frame)
                                           and np.array_equal(t.stamp_ns(), log_ns))))
        t = self.plan.bulk(topic, fields, check)
        return t if t is not None else _Objects(self.plan.per_sample(topic, frame, log_ns))


_OFFBOARD_FLAGS = ("position", "velocity", "acceleration", "attitude", "body_rate",
                   "thrust_and_torque", "direct_actuator", "actuator")


def _flags(offboard) -> dict[str, np.ndarray]:
    """OffboardControlMode's bool fields that the file's definition has (v1.14: `actuator`;
    v1.15 and later: `thrust_and_torque`, `direct_actuator`), name → (N,) bool, and its
    `timestamp` (N,) int64 µs."""
    if isinstance(offboard, _Table):
        num = offboard.lay.num
        out = {f: offboard.col(f).astype(bool) for f in _OFFBOARD_FLAGS
               if f in num and num[f][2] is None}
        if "timestamp" in num and num["timestamp"][2] is None:
            out["timestamp"] = offboard.col("timestamp").astype(np.int64)
        return out
    msgs = offboard.msgs
    out = {f: np.array([bool(getattr(m, f)) for m in msgs], dtype=bool)
           for f in _OFFBOARD_FLAGS if msgs and hasattr(msgs[0], f)}
    if msgs and hasattr(msgs[0], "timestamp"):
        out["timestamp"] = np.array([int(m.timestamp) for m in msgs], dtype=np.int64)
    return out


def _base_columns(base_p, base_q, twist, accel) -> dict:
    """PlanRecording's base state fields (world, and body rates in base_link)."""
    Rm = quat_to_matrix(base_q, normalize=True)
    w_world = twist.vec("twist.angular")
    dw_world = accel.vec("accel.angular")
    return dict(base_position=base_p, base_quat=base_q,
                base_velocity=twist.vec("twist.linear"),
                base_angular_velocity=w_world,
                body_rates=np.einsum("nji,nj->ni", Rm, w_world),
                base_acceleration=accel.vec("accel.linear"),
                base_angular_acceleration=dw_world,
                body_angular_acceleration=np.einsum("nji,nj->ni", Rm, dw_world))


def _setpoint_columns(sp) -> dict:
    """PlanRecording's px4_* fields (as written: NED, float32) and the ENU base jerk."""
    f32 = np.float32
    px4_jerk = sp.arr("jerk", f32)
    return dict(base_jerk=ros.ned_to_enu(px4_jerk.astype(float)),
                px4_timestamp_us=sp.arr("timestamp", np.int64),
                px4_position=sp.arr("position", f32),
                px4_velocity=sp.arr("velocity", f32),
                px4_acceleration=sp.arr("acceleration", f32),
                px4_jerk=px4_jerk,
                px4_yaw=sp.arr("yaw", f32),
                px4_yawspeed=sp.arr("yawspeed", f32))


def _feedforward_columns(plan: _PlanFile, rows: _Rows, joints, N: int, k: int) -> dict:
    """Joint efforts, thrust, torque and rotor thrusts; None without feedforward."""
    if not plan.has_ff:
        return dict(joint_effort=None, thrust=None, torque=None, rotor_thrust=None)
    wrench = rows(ros.FEEDFORWARD, ros.BODY_FRAME, _WRENCH)
    rotor = rows(ros.ROTOR_THRUST, None, _FLOATS)
    return dict(joint_effort=joints.seq("effort").reshape(N, k),
                thrust=wrench.scalar("wrench.force.z"), torque=wrench.vec("wrench.torque"),
                rotor_thrust=rotor.seq("data"))


def _latched_fields(plan: _PlanFile) -> dict:
    """The URDF of /robot_description and the marker count of /amplan/markers."""
    urdf = plan.bulk(ros.ROBOT_DESCRIPTION, _TEXT)
    if urdf is not None:
        urdf = urdf.strings("data")[0]
    else:
        urdf_msgs = plan.decoded(ros.ROBOT_DESCRIPTION)
        urdf = urdf_msgs[0][1].data if urdf_msgs else ""
    markers = plan.bulk(ros.MARKERS, (),
                        lambda t: isinstance(t, _Table) and "markers" in t.lay.seqlen)
    if markers is not None:
        marker_count = markers.lay.seqlen["markers"]
    else:
        marker_msgs = plan.decoded(ros.MARKERS)
        marker_count = len(marker_msgs[0][1].markers) if marker_msgs else 0
    return dict(urdf=urdf, marker_count=marker_count)


# -------------------------------------------------------------- reference path (generic decoder)

def _read_generic(path) -> PlanRecording:
    """read_mcap through the mcap library's scan and mcap-ros2-support's decoder only, one
    message at a time: the reference the bulk path must reproduce exactly (kept for tests)."""
    plan = _PlanFile(Path(path), False)
    log_ns, poses = plan.base_pose()
    N = len(log_ns)

    def per_sample(topic: str, frame: str | None) -> list:
        return plan.per_sample(topic, frame, log_ns)

    sp = per_sample(ros.TRAJECTORY_SETPOINT, None)
    twist = per_sample(ros.BASE_TWIST, ros.WORLD_FRAME)
    accel = per_sample(ros.BASE_ACCEL, ros.WORLD_FRAME)
    joints = per_sample(ros.JOINT_SETPOINT, ros.BODY_FRAME)
    tool = per_sample(ros.TOOL_POSE, ros.WORLD_FRAME)
    segs = per_sample(ros.SEGMENT, None)
    offboard = _Objects(per_sample(ros.OFFBOARD_CONTROL_MODE, None))

    base_p = np.array([_xyz(m.pose.position) for m in poses])
    base_q = np.array([_xyz(m.pose.orientation) + [m.pose.orientation.w] for m in poses])
    Rm = quat_to_matrix(base_q, normalize=True)
    w_world = np.array([_xyz(m.twist.angular) for m in twist])
    dw_world = np.array([_xyz(m.accel.angular) for m in accel])
    f32 = np.float32
    px4_pos = np.array([m.position for m in sp], dtype=f32)
    px4_jerk = np.array([m.jerk for m in sp], dtype=f32)
    joint_names = tuple(joints[0].name) if joints else ()
    k = len(joint_names)
    j_eff = None
    if plan.has_ff:
        j_eff = np.array([list(m.effort) for m in joints], dtype=float).reshape(N, k)
        wrench = per_sample(ros.FEEDFORWARD, ros.BODY_FRAME)
        rotor = per_sample(ros.ROTOR_THRUST, None)
        thrust = np.array([m.wrench.force.z for m in wrench])
        torque = np.array([_xyz(m.wrench.torque) for m in wrench])
        rotor_thrust = np.array([list(m.data) for m in rotor], dtype=float)
    else:
        thrust = torque = rotor_thrust = None
    seg_json, seg_rows, start = plan.segments(m.data for m in segs)
    urdf_msgs = plan.decoded(ros.ROBOT_DESCRIPTION)
    markers = plan.decoded(ros.MARKERS)
    return PlanRecording(
        path=plan.name, info=plan.info, metadata=dict(plan.md),
        start_time_ns=plan.start_time_ns(), mission_start_ns=start,
        stamp_ns=log_ns, t=(log_ns - start) / 1e9, px4_offboard=_flags(offboard),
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
        **_segment_columns(seg_json),
        segments=seg_rows,
        urdf=urdf_msgs[0][1].data if urdf_msgs else "",
        marker_count=len(markers[0][1].markers) if markers else 0,
        mission_yaml=plan.attachment("mission"),
        vehicle_yaml=plan.attachment("vehicle"))
