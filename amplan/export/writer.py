"""Write a SampledPlan as an MCAP file of ROS 2 / PX4 setpoints (see amplan/export/__init__.py).

The file is written atomically: a temporary file in the destination folder, fsync, rename, then
fsync of the folder. Output is deterministic: no wall-clock time anywhere (attachment and
metadata times are the mission start time), fixed chunk size, no compression, sorted JSON.
"""
from __future__ import annotations

import json
import logging
from pathlib import Path
from types import SimpleNamespace
from typing import BinaryIO, Iterator

import numpy as np

from .. import __version__
from ..atomic import atomic_path, check_interrupt
from ..errors import AmplanError, ExportError
from ..rotations import quat_multiply, rotation_to_quat
from ..mission.types import MAX_FRAME_S, PX4_TIMESTAMPS, PX4_VERSIONS, ExportOptions
from ..plan.types import SampledPlan
from . import ros
from .cdr_encode import PerSample, encode_rows, take
from .framing import Framing, frame_plan
from .rosbag2 import rosbag2_metadata

log = logging.getLogger(__name__)

FORMAT_VERSION = "2"   # 2: lead-in and tail, mission_start_ns, PX4 timestamp 0, Jazzy texts
CHUNK_SIZE = 768 * 1024  # bytes: the MCAP C++ writer's default, which rosbag2 uses
COMPRESSION = "none"     # chunks uncompressed (rosbag2's default; bytes independent of zstd builds)
MISSION_ATTACHMENT = "mission.yaml"
VEHICLE_ATTACHMENT = "vehicle.yaml"
YAML_MEDIA_TYPE = "application/yaml"
FRAME_CONVENTIONS = {
    "world_frame": "world: ENU (x east, y north, z up)",
    "body_frame": "base_link: FLU (x forward, y left, z up), thrust along +z",
    "quaternion_order": "x,y,z,w",
    "px4_frames": "NED world, FRD body: (x,y,z)_ned = (y,x,-z)_enu; yaw_ned = pi/2 - psi "
                  "wrapped to (-pi, pi]; yawspeed_ned = -(R*omega_b)_z",
    "px4_timestamp_zero": "0: PX4 stamps each message when it arrives (uxrce_dds_client)",
    "px4_timestamp_stamp": "microseconds = header stamp / 1000 (start time + file time)",
    "twist_accel_frame": "world (angular = R*omega_b, R*alpha_b)",
    "wrench_frame": "base_link (force.z = total thrust, torque = body torque)",
}


def _library() -> str:
    from mcap.writer import __version__ as mcap_version

    return f"amplan {__version__}; mcap-python {mcap_version}"


# ---------------------------------------------------------------------------------- validation

def _validate(plan: SampledPlan, vm, path: Path, start_time_ns,
              options: ExportOptions | None = None) -> None:
    """Collect every problem of the plan; raise one ExportError listing them (nothing written)."""
    problems: list[str] = []
    _check_options(options or ExportOptions(), problems)
    t = np.asarray(plan.t)
    if not isinstance(start_time_ns, (int, np.integer)) or isinstance(start_time_ns, bool) \
            or start_time_ns < 0:
        problems.append(f"start_time_ns: expected an integer ≥ 0 (ns), found {start_time_ns!r}")
    elif t.size and np.isfinite(t[-1]) and \
            int(start_time_ns) + int(round((float(t[-1]) + _frame_s(options, plan.rate_hz)) * 1e9)) \
            > ros.MAX_STAMP_NS:
        problems.append(f"start_time_ns: expected a start time + plan duration (with its lead-in "
                        f"and tail) within ROS time (≤ {ros.MAX_STAMP_NS} ns, int32 seconds), "
                        f"found {int(start_time_ns)} ns + "
                        f"{float(t[-1]) + _frame_s(options, plan.rate_hz):.4g} s")
    rate = plan.rate_hz
    if not (isinstance(rate, (int, float, np.number)) and np.isfinite(rate) and rate > 0):
        problems.append(f"rate_hz: expected a finite rate > 0 Hz, found {rate!r}")
    if t.ndim != 1 or t.shape[0] < 1:
        problems.append(f"t: expected shape (N,) with N ≥ 1, found {t.shape}")
        raise ExportError(str(path), _summary(plan, problems))
    check = _Checker(t, problems)
    _check_times(check)
    _check_arrays(check, plan, vm)
    _check_segments(check, plan)
    if len(vm.desc.joint_names) != vm.k:
        problems.append(f"vehicle: {len(vm.desc.joint_names)} joint names for k = {vm.k}")
    if problems:
        raise ExportError(str(path), _summary(plan, problems))


class _Checker:
    """Problems of per-sample arrays of N samples at times t, worded with the sample and time."""

    def __init__(self, t: np.ndarray, problems: list[str]):
        self.t, self.N, self.problems = t, t.shape[0], problems

    def when(self, i: int) -> str:
        ti = self.t[i] if np.isfinite(self.t[i]) else float("nan")
        return f"sample {i} (t = {ti:.6g} s)"

    def __call__(self, name: str, value, shape: tuple) -> None:
        """`value` must be a finite number array of `shape`."""
        problems = self.problems
        if value is None:
            problems.append(f"{name}: missing")
            return
        a = np.asarray(value)
        if a.shape != shape:
            problems.append(f"{name}: expected shape {shape}, found {a.shape}")
            return
        if a.dtype == object or not np.issubdtype(a.dtype, np.number):
            problems.append(f"{name}: expected numbers, found dtype {a.dtype}")
            return
        N = self.N
        bad = ~np.isfinite(a.reshape(N, -1)).all(axis=1) if a.size else np.zeros(N, bool)
        if bad.any():
            i = int(np.argmax(bad))
            problems.append(f"{name}: NaN or inf at {self.when(i)} ({int(bad.sum())} samples)")


def _check_times(check: _Checker) -> None:
    """t: finite, strictly increasing, from mission time ≥ 0."""
    t, N = check.t, check.N
    check("t", t, (N,))
    if np.isfinite(t).all():
        if N > 1 and not np.all(np.diff(t) > 0):
            i = int(np.argmax(~(np.diff(t) > 0))) + 1
            check.problems.append(f"t: expected strictly increasing times, not at {check.when(i)}")
        if t[0] < 0:
            check.problems.append(f"t: expected mission time ≥ 0, found t[0] = {t[0]:.6g} s")


def _check_arrays(check: _Checker, plan: SampledPlan, vm) -> None:
    """Every per-sample state and input array: its shape, finite numbers."""
    N, k, n_rot = check.N, vm.k, len(vm.desc.rotors)
    kin = plan.kin
    for name, shape in (("p", (N, 3)), ("v", (N, 3)), ("a", (N, 3)), ("R", (N, 3, 3)),
                        ("quat", (N, 4)), ("omega", (N, 3)), ("alpha", (N, 3)),
                        ("eta", (N, k)), ("deta", (N, k)), ("ddeta", (N, k))):
        check(f"kin.{name}", getattr(kin, name, None), shape)
    check("base_jerk", plan.base_jerk, (N, 3))
    check("tool_position", plan.tool_position, (N, 3))
    check("tool_quat", plan.tool_quat, (N, 4))
    if plan.has_feedforward:
        inp = plan.inp
        if inp is None:
            check.problems.append("inp: missing although has_feedforward is true")
        else:
            for name, shape in (("f_t", (N,)), ("tau_b", (N, 3)), ("tau_eta", (N, k)),
                                ("rotor_thrust", (N, n_rot))):
                check(f"inp.{name}", getattr(inp, name, None), shape)


def _check_segments(check: _Checker, plan: SampledPlan) -> None:
    """The segment table and the per-sample segment, moving and gripper columns."""
    problems, N, when = check.problems, check.N, check.when
    indices = [s.index for s in plan.segments]
    if not plan.segments:
        problems.append("segments: expected at least one segment, found none")
    elif len(set(indices)) != len(indices):
        problems.append(f"segments: expected unique indices, found {indices}")
    seg = np.asarray(plan.segment)
    if seg.shape != (N,):
        problems.append(f"segment: expected shape {(N,)}, found {seg.shape}")
    elif plan.segments:
        unknown = ~np.isin(seg, indices)
        if unknown.any():
            i = int(np.argmax(unknown))
            problems.append(f"segment: index {seg[i].item()!r} at {when(i)} is not a segment "
                            f"{indices}")
    if np.asarray(plan.moving).shape != (N,):
        problems.append(f"moving: expected shape {(N,)}, found {np.asarray(plan.moving).shape}")
    grip = np.asarray(plan.gripper, dtype=object)
    if grip.shape != (N,):
        problems.append(f"gripper: expected shape {(N,)}, found {grip.shape}")
    else:
        bad = [i for i, g in enumerate(grip) if g not in (None, "open", "closed")]
        if bad:
            problems.append(f"gripper: expected 'open', 'closed' or None, found {grip[bad[0]]!r} "
                            f"at {when(bad[0])}")
    for s in plan.segments:
        if not (np.isfinite([s.t_start, s.t_move_end, s.t_end]).all()
                and s.t_start <= s.t_move_end <= s.t_end):
            problems.append(f"segments[{s.index}] '{s.name}': expected t_start ≤ t_move_end ≤ "
                            f"t_end, found {s.t_start!r}, {s.t_move_end!r}, {s.t_end!r}")
        if s.gripper not in (None, "open", "closed"):
            problems.append(f"segments[{s.index}] '{s.name}': gripper {s.gripper!r}")


def _summary(plan: SampledPlan, problems: list[str]) -> str:
    return (f"plan of mission '{plan.mission_name}' rejected, nothing written:\n"
            + "\n".join(f"  - {p}" for p in problems))


# ---------------------------------------------------------------------------------- messages

def _types(px4: str = "v1.16") -> SimpleNamespace:
    T = ros.typestore(px4).types
    names = {
        "Time": "builtin_interfaces/msg/Time", "Duration": "builtin_interfaces/msg/Duration",
        "Header": "std_msgs/msg/Header", "String": "std_msgs/msg/String",
        "ColorRGBA": "std_msgs/msg/ColorRGBA",
        "Float64MultiArray": "std_msgs/msg/Float64MultiArray",
        "MultiArrayLayout": "std_msgs/msg/MultiArrayLayout",
        "MultiArrayDimension": "std_msgs/msg/MultiArrayDimension",
        "Point": "geometry_msgs/msg/Point", "Quaternion": "geometry_msgs/msg/Quaternion",
        "Vector3": "geometry_msgs/msg/Vector3", "Pose": "geometry_msgs/msg/Pose",
        "PoseStamped": "geometry_msgs/msg/PoseStamped", "Twist": "geometry_msgs/msg/Twist",
        "TwistStamped": "geometry_msgs/msg/TwistStamped", "Accel": "geometry_msgs/msg/Accel",
        "AccelStamped": "geometry_msgs/msg/AccelStamped", "Wrench": "geometry_msgs/msg/Wrench",
        "WrenchStamped": "geometry_msgs/msg/WrenchStamped",
        "Transform": "geometry_msgs/msg/Transform",
        "TransformStamped": "geometry_msgs/msg/TransformStamped",
        "JointState": "sensor_msgs/msg/JointState", "TFMessage": "tf2_msgs/msg/TFMessage",
        "CompressedImage": "sensor_msgs/msg/CompressedImage",
        "Marker": "visualization_msgs/msg/Marker",
        "MarkerArray": "visualization_msgs/msg/MarkerArray",
        "MeshFile": "visualization_msgs/msg/MeshFile",
        "TrajectorySetpoint": "px4_msgs/msg/TrajectorySetpoint",
        "OffboardControlMode": "px4_msgs/msg/OffboardControlMode",
    }
    return SimpleNamespace(**{k: T[v] for k, v in names.items()})


def _relative_frames(vm, eta: np.ndarray):
    """Per sample, the TF chain below base_link: (parent, child, R (N,3,3), p (N,3)) per edge,
    parents as in the URDF (link i under link i−1, the tool under its parent joint's link)."""
    N = eta.shape[0]
    names = list(vm.link_names) + ["tool"]
    R_b = np.empty((N, len(names), 3, 3))
    p_b = np.empty((N, len(names), 3))
    for i in range(N):
        for j, (R, p) in enumerate(vm.frames_in_body(eta[i])):
            R_b[i, j], p_b[i, j] = R, p
    tool_parent = vm.desc.tool.parent
    k = len(names) - 1
    parents = ([-1] + list(range(k - 1)) if k else []) + [tool_parent]  # −1 = base_link
    edges = []
    for j, par in enumerate(parents):
        if par < 0:
            Rr, pr = R_b[:, j], p_b[:, j]
            pname = ros.BODY_FRAME
        else:
            Rp = R_b[:, par]
            Rr = np.einsum("nji,njk->nik", Rp, R_b[:, j])
            pr = np.einsum("nji,nj->ni", Rp, p_b[:, j] - p_b[:, par])
            pname = names[par]
        edges.append((pname, names[j], Rr, pr))
    return edges


def _box_center_size(box) -> tuple[np.ndarray, np.ndarray] | None:
    lo, hi = np.asarray(box.lo, float), np.asarray(box.hi, float)
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
        return None
    return (lo + hi) / 2, hi - lo


def _markers(M, plan: SampledPlan, mission, stamp) -> object:
    """Waypoint tool axes (x red, y green, z blue arrows) with name labels, corridor boxes."""
    empty_u8 = np.zeros(0, dtype=np.uint8)

    def marker(ns, mid, mtype, pos, quat, scale, color, text=""):
        return M.Marker(
            header=M.Header(stamp=stamp, frame_id=ros.WORLD_FRAME), ns=ns, id=mid, type=mtype,
            action=M.Marker.ADD,
            pose=M.Pose(position=M.Point(*map(float, pos)),
                        orientation=M.Quaternion(*map(float, quat))),
            scale=M.Vector3(*map(float, scale)), color=M.ColorRGBA(*map(float, color)),
            lifetime=M.Duration(sec=0, nanosec=0), frame_locked=False, points=[], colors=[],
            texture_resource="",
            texture=M.CompressedImage(header=M.Header(stamp=M.Time(sec=0, nanosec=0), frame_id=""),
                                      format="", data=empty_u8),
            uv_coordinates=[], text=text, mesh_resource="",
            mesh_file=M.MeshFile(filename="", data=empty_u8), mesh_use_embedded_materials=False)

    s2 = np.sqrt(0.5)
    axis_rot = ((np.array([0.0, 0.0, 0.0, 1.0]), (1.0, 0.1, 0.1, 1.0)),   # x: identity
                (np.array([0.0, 0.0, s2, s2]), (0.1, 0.9, 0.1, 1.0)),     # y: Rz(+90°)
                (np.array([0.0, -s2, 0.0, s2]), (0.1, 0.3, 1.0, 1.0)))    # z: Ry(−90°)
    out = []
    box_id = 0
    for s in plan.segments:
        q = np.asarray(s.target_quat, float)
        q = q / np.linalg.norm(q)
        for a, (qa, color) in enumerate(axis_rot):
            out.append(marker("waypoint_axes", 3 * s.index + a, M.Marker.ARROW, s.target_position,
                              quat_multiply(q, qa), (0.15, 0.01, 0.02), color))
        label_pos = np.asarray(s.target_position, float) + np.array([0.0, 0.0, 0.08])
        out.append(marker("waypoint_names", s.index, M.Marker.TEXT_VIEW_FACING, label_pos,
                          (0, 0, 0, 1), (0, 0, 0.06), (1, 1, 1, 1), text=f"{s.index}: {s.name}"))
        for box in s.corridor:
            cs = _box_center_size(box)
            if cs is not None:
                out.append(marker("corridor", box_id, M.Marker.CUBE, cs[0], (0, 0, 0, 1), cs[1],
                                  (0.2, 0.6, 1.0, 0.15)))
                box_id += 1
    limits = getattr(mission, "limits", None)
    if limits is not None and getattr(limits, "corridor", None) is not None:
        cs = _box_center_size(limits.corridor)
        if cs is not None:
            out.append(marker("mission_corridor", 0, M.Marker.CUBE, cs[0], (0, 0, 0, 1), cs[1],
                              (0.6, 0.6, 0.6, 0.08)))
    return M.MarkerArray(markers=out)


def _segments_json(plan: SampledPlan) -> list[dict]:
    return [{"index": int(s.index), "name": s.name, "t_start": float(s.t_start),
             "t_move_end": float(s.t_move_end), "t_end": float(s.t_end), "gripper": s.gripper,
             "target_position": [float(x) for x in s.target_position],
             "target_quat": [float(x) for x in s.target_quat]} for s in plan.segments]


def _dumps(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=False)


def _texts(plan: SampledPlan, vm, mission) -> dict:
    """Mission/vehicle file names, bytes and sha256 (the plan's, else the mission's/vehicle's)."""
    import hashlib

    desc = vm.desc
    m_text = plan.mission_text or getattr(mission, "text", b"") or b""
    v_text = plan.vehicle_text or getattr(desc, "source_text", b"") or b""
    return {
        "mission_file": plan.mission_file or getattr(mission, "file", "") or "",
        "mission_text": bytes(m_text),
        "mission_sha256": plan.mission_sha256 or getattr(mission, "sha256", "")
        or (hashlib.sha256(m_text).hexdigest() if m_text else ""),
        "vehicle_file": plan.vehicle_file or getattr(desc, "file", "") or "",
        "vehicle_text": bytes(v_text),
        "vehicle_sha256": plan.vehicle_sha256 or getattr(desc, "sha256", "")
        or (hashlib.sha256(v_text).hexdigest() if v_text else ""),
    }


def plan_metadata(plan: SampledPlan, vm, start_time_ns: int, mission=None,
                  options: ExportOptions | None = None) -> dict[str, str]:
    """The `amplan` MCAP metadata record (all values strings; JSON for structured ones)."""
    opts = _options(options, mission)
    fr = frame_plan(plan, opts.lead_in_s, opts.tail_s)
    tx = _texts(plan, vm, mission)
    t = np.asarray(plan.t, float)
    md = {
        "amplan_version": __version__,
        "format_version": FORMAT_VERSION,
        "mission_name": plan.mission_name,
        "mission_file": tx["mission_file"],
        "mission_sha256": tx["mission_sha256"],
        "vehicle_name": vm.desc.name,
        "vehicle_file": tx["vehicle_file"],
        "vehicle_sha256": tx["vehicle_sha256"],
        "planner": plan.planner,
        "has_feedforward": "true" if plan.has_feedforward else "false",
        "rate_hz": repr(float(plan.rate_hz)),
        "start_time_ns": str(int(start_time_ns)),
        "mission_start_ns": str(int(start_time_ns) + fr.offset_ns),
        "mission_start_s": repr(fr.offset_ns / 1e9),
        "lead_in_s": repr(fr.lead_in_s),
        "tail_s": repr(fr.tail_s),
        "mission_end_s": repr(fr.t_end),
        "n_samples": str(fr.n),
        "n_mission_samples": str(t.shape[0]),
        "duration_s": repr(float(t[-1] - t[0])),
        "file_duration_s": repr(float(fr.t[-1] - fr.t[0])),
        "times": "header stamp = log time = start_time_ns + mission_start_s + t; t = mission "
                 "time (summary.json), < 0 in the lead-in; phase lead_in/tail on /amplan/segment",
        "px4_version": opts.px4,
        "px4_msgs": _px4_source(opts.px4),
        "px4_supported": "v1.14 (px4: v1.14), v1.15 (px4: v1.15), v1.16, v1.17, v1.18 and "
                         "main (px4: v1.16, the default); not v1.13 (other layouts and topics)",
        "px4_timestamp": opts.px4_timestamp,
        "joint_names": _dumps(list(vm.desc.joint_names)),
        "link_names": _dumps(list(vm.link_names)),
        "rotor_count": str(len(vm.desc.rotors)),
        "segments": _dumps(_segments_json(plan)),
        "mission_attachment": MISSION_ATTACHMENT if tx["mission_text"] else "",
        "vehicle_attachment": VEHICLE_ATTACHMENT if tx["vehicle_text"] else "",
        "ros_distro": ros.ROS_DISTRO,
        "compression": COMPRESSION,
        "chunk_size": str(CHUNK_SIZE),
    }
    md.update(FRAME_CONVENTIONS)
    return md


def _px4_source(px4: str) -> str:
    """'PX4/px4_msgs release/1.16 392e831c…' of the shipped texts (msg/SOURCES.txt)."""
    from importlib import resources

    text = (resources.files("amplan.export") / "msg" / "SOURCES.txt").read_text("utf-8")
    rel = ros.px4_release(px4)
    for line in text.splitlines():
        parts = line.split()
        if len(parts) == 5 and parts[0].startswith(f"px4_msgs/{rel}/"):
            return f"{parts[1]} {parts[2]} {parts[3]}"
    return ""


def _options(options: ExportOptions | None, mission) -> ExportOptions:
    """The options given, else the mission's `export:` section, else the defaults."""
    if options is not None:
        return options
    return getattr(mission, "export", None) or ExportOptions()


def _frame_s(opts, rate) -> float:
    """The longest the lead-in and the tail add to the plan (s): both, plus a setpoint period
    of rounding each (0 when the options or the rate are not valid: their checks say so)."""
    try:
        extra = float(opts.lead_in_s) + float(opts.tail_s) + 2.0 / float(rate)
    except (TypeError, ValueError, AttributeError, ZeroDivisionError):
        return 0.0
    return extra if np.isfinite(extra) and extra >= 0 else 0.0


def _check_options(opts, problems: list[str]) -> None:
    for name in ("lead_in_s", "tail_s"):
        v = getattr(opts, name, None)
        if not (isinstance(v, (int, float, np.number)) and not isinstance(v, bool)
                and np.isfinite(v) and 0 <= v <= MAX_FRAME_S):
            problems.append(f"options.{name}: expected a time in [0, {MAX_FRAME_S:g}] s, "
                            f"found {v!r}")
    if getattr(opts, "px4", None) not in PX4_VERSIONS:
        problems.append(f"options.px4: expected one of {list(PX4_VERSIONS)}, "
                        f"found {getattr(opts, 'px4', None)!r}")
    if getattr(opts, "px4_timestamp", None) not in PX4_TIMESTAMPS:
        problems.append(f"options.px4_timestamp: expected one of {list(PX4_TIMESTAMPS)}, "
                        f"found {getattr(opts, 'px4_timestamp', None)!r}")


def iter_messages(plan: SampledPlan, vm, start_time_ns: int = 0, mission=None,
                  options: ExportOptions | None = None) -> Iterator[tuple[str, int, object]]:
    """(topic, time ns, rosbags message object) in log-time order: the latched topics at the
    start time, then every per-sample topic for each sample."""
    opts = _options(options, mission)
    yield from _latched(plan, vm, start_time_ns, mission, opts.px4)
    ns, topics = _per_sample(plan, vm, start_time_ns, opts)
    for i in range(ns.shape[0]):
        n = int(ns[i])
        for topic, obj in topics:
            yield topic, n, take(obj, i)


def _latched(plan: SampledPlan, vm, start_time_ns: int, mission, px4: str = "v1.16"):
    from ..vehicle.urdf import vehicle_urdf

    M = _types(px4)
    t0 = int(start_time_ns)  # the latched topics, once, with the file's first message
    stamp = M.Time(sec=t0 // 1_000_000_000, nanosec=t0 % 1_000_000_000)
    return [(ros.ROBOT_DESCRIPTION, t0, M.String(data=vehicle_urdf(vm.desc))),
            (ros.MARKERS, t0, _markers(M, plan, mission, stamp))]


def _per_sample(plan: SampledPlan, vm, start_time_ns: int,
                options: ExportOptions | None = None):
    """The sample times (ns, (M,) int64: lead-in, plan, tail, see framing.py) and, in the order
    each sample writes them, every per-sample topic as one message whose per-sample fields are
    PerSample columns (cdr_encode.take(message, i) is sample i's message)."""
    opts = options or ExportOptions()
    M = _types(opts.px4)
    fr = frame_plan(plan, opts.lead_in_s, opts.tail_s)
    ns = fr.stamps_ns(start_time_ns)
    S = PerSample
    st = M.Time(sec=S(ns // 1_000_000_000), nanosec=S(ns % 1_000_000_000))
    c = _Columns(M, plan, vm, st, fr)
    stamp_us = ns // 1000 if opts.px4_timestamp == "stamp" else np.zeros_like(ns)
    out = [*_px4_topics(c, S(stamp_us.astype(np.uint64)), opts.px4), *_state_topics(c),
           *_arm_topics(c),
           (ros.TOOL_POSE, M.PoseStamped(header=c.hw, pose=c.pose(c.tool_p, c.tool_q))),
           (ros.SEGMENT, M.String(data=S(_segment_texts(plan, fr)))),
           (ros.TF, _tf(c))]
    return ns, out


class _Columns:
    """The per-sample arrays of a plan the topics are made of, and message builders over them
    (world vectors in ENU; headers in world and base_link)."""

    def __init__(self, M, plan: SampledPlan, vm, stamp, fr: Framing):
        self.M, self.plan, self.vm, self.fr = M, plan, vm, fr
        N = np.asarray(plan.t).shape[0]
        kin = plan.kin
        hold, rest = fr.hold, fr.rest   # lead-in and tail: the end poses, at rest
        self.R = R = hold(np.asarray(kin.R, float))
        self.p, self.quat = hold(np.asarray(kin.p, float)), hold(np.asarray(kin.quat, float))
        self.v, self.a = rest(kin.v), rest(kin.a)
        self.w_world = np.einsum("nij,nj->ni", R, rest(kin.omega))
        self.dw_world = np.einsum("nij,nj->ni", R, rest(kin.alpha))
        self.jerk = rest(plan.base_jerk)
        self.psi = np.arctan2(R[:, 1, 0], R[:, 0, 0])
        self.eta = hold(np.asarray(kin.eta, float).reshape(N, vm.k))
        self.deta = rest(np.asarray(kin.deta, float).reshape(N, vm.k))
        self.tool_p = hold(np.asarray(plan.tool_position, float))
        self.tool_q = hold(np.asarray(plan.tool_quat, float))
        self.stamp = stamp
        self.hw = M.Header(stamp=stamp, frame_id=ros.WORLD_FRAME)
        self.hb = M.Header(stamp=stamp, frame_id=ros.BODY_FRAME)

    def vec(self, x):
        S = PerSample
        return self.M.Vector3(x=S(x[:, 0]), y=S(x[:, 1]), z=S(x[:, 2]))

    def rot(self, q):
        S = PerSample
        return self.M.Quaternion(x=S(q[:, 0]), y=S(q[:, 1]), z=S(q[:, 2]), w=S(q[:, 3]))

    def pose(self, pos, q):
        S, M = PerSample, self.M
        return M.Pose(position=M.Point(x=S(pos[:, 0]), y=S(pos[:, 1]), z=S(pos[:, 2])),
                      orientation=self.rot(q))


def _px4_topics(c: _Columns, timestamp, px4: str) -> list:
    """TrajectorySetpoint (NED, float32) and the OffboardControlMode heartbeat (position,
    velocity and acceleration control) in the layout of PX4 release `px4`. The jerk is NaN, "not
    controlled" in px4_msgs: the plan's base jerk steps at every segment end (σ⁽⁵⁾ ≠ 0 at a
    hover end), and PX4's position controller does not use it (README, "Method")."""
    M, S, f32 = c.M, PerSample, np.float32
    jerk = np.full_like(np.asarray(c.jerk, float), np.nan)
    # v1.14: one `actuator` flag; v1.15 and later: thrust_and_torque, direct_actuator
    off = dict(actuator=False) if px4 == "v1.14" else \
        dict(thrust_and_torque=False, direct_actuator=False)
    return [
        (ros.TRAJECTORY_SETPOINT, M.TrajectorySetpoint(
            timestamp=timestamp, position=S(ros.enu_to_ned(c.p).astype(f32)),
            velocity=S(ros.enu_to_ned(c.v).astype(f32)),
            acceleration=S(ros.enu_to_ned(c.a).astype(f32)),
            jerk=S(ros.enu_to_ned(jerk).astype(f32)),
            yaw=S(ros.yaw_enu_to_ned(c.psi).astype(f32)),
            yawspeed=S((-c.w_world[:, 2]).astype(f32)))),
        (ros.OFFBOARD_CONTROL_MODE, M.OffboardControlMode(
            timestamp=timestamp, position=True, velocity=True, acceleration=True, attitude=False,
            body_rate=False, **off)),
    ]


def _state_topics(c: _Columns) -> list:
    """Base pose, twist and acceleration in world."""
    M = c.M
    return [
        (ros.BASE_POSE, M.PoseStamped(header=c.hw, pose=c.pose(c.p, c.quat))),
        (ros.BASE_TWIST, M.TwistStamped(header=c.hw, twist=M.Twist(
            linear=c.vec(c.v), angular=c.vec(c.w_world)))),
        (ros.BASE_ACCEL, M.AccelStamped(header=c.hw, accel=M.Accel(
            linear=c.vec(c.a), angular=c.vec(c.dw_world)))),
    ]


def _arm_topics(c: _Columns) -> list:
    """Joint setpoints and, with feedforward, the wrench and rotor thrusts."""
    M, S, plan, vm, hold = c.M, PerSample, c.plan, c.vm, c.fr.hold
    ff = plan.has_feedforward
    N = np.asarray(plan.t).shape[0]
    tau_eta = hold(np.asarray(plan.inp.tau_eta, float).reshape(N, vm.k)) if ff else None
    out = [(ros.JOINT_SETPOINT, M.JointState(
        header=c.hb, name=list(vm.desc.joint_names), position=S(c.eta), velocity=S(c.deta),
        effort=S(tau_eta) if ff else np.zeros(0, dtype=np.float64)))]
    if ff:
        rotor = hold(np.asarray(plan.inp.rotor_thrust, float))
        nr = rotor.shape[1]
        out.append((ros.FEEDFORWARD, M.WrenchStamped(
            header=c.hb, wrench=M.Wrench(force=M.Vector3(x=0.0, y=0.0,
                                                         z=S(hold(np.asarray(plan.inp.f_t, float)))),
                                         torque=c.vec(hold(np.asarray(plan.inp.tau_b, float)))))))
        out.append((ros.ROTOR_THRUST, M.Float64MultiArray(
            layout=M.MultiArrayLayout(
                dim=[M.MultiArrayDimension(label="rotor", size=nr, stride=nr)], data_offset=0),
            data=S(rotor))))
    return out


def _segment_texts(plan: SampledPlan, fr: Framing) -> list[str]:
    """The /amplan/segment JSON of every sample (lead-in: the first segment's, tail: the last's,
    with phase 'lead_in' / 'tail'; t mission time)."""
    segs = {s.index: s for s in plan.segments}
    texts = []
    for i in range(fr.n):
        j = int(fr.index[i])
        s = segs[int(plan.segment[j])]
        texts.append(_dumps({
            "index": int(s.index), "name": s.name, "phase": fr.phase[i],
            "gripper": plan.gripper[j], "segment_gripper": s.gripper, "t": float(fr.t[i]),
            "t_start": float(s.t_start), "t_move_end": float(s.t_move_end),
            "t_end": float(s.t_end)}))
    return texts


def _tf(c: _Columns):
    """world → base_link, then every edge of the chain below base_link."""
    M = c.M
    edges = _relative_frames(c.vm, c.eta)
    transforms = [M.TransformStamped(
        header=c.hw, child_frame_id=ros.BODY_FRAME,
        transform=M.Transform(translation=c.vec(c.p), rotation=c.rot(c.quat)))]
    for parent, child, Rr, pr in edges:
        transforms.append(M.TransformStamped(
            header=M.Header(stamp=c.stamp, frame_id=parent), child_frame_id=child,
            transform=M.Transform(translation=c.vec(pr), rotation=c.rot(rotation_to_quat(Rr)))))
    return M.TFMessage(transforms=transforms)


def _write_stream(stream: BinaryIO, plan: SampledPlan, vm, start_time_ns: int, mission,
                  bulk: bool = True, options: ExportOptions | None = None,
                  file_name: str = "plan.mcap") -> dict:
    """The MCAP records. bulk: per-sample topics serialized all at once where they can be
    (cdr_encode.encode_rows); False: message by message with rosbags (the reference; the same
    bytes). file_name: the file's name, for rosbag2's metadata record."""
    from mcap.writer import CompressionType, Writer

    opts = _options(options, mission)
    store = ros.typestore(opts.px4)
    w = Writer(stream, chunk_size=CHUNK_SIZE, compression=CompressionType.NONE,
               enable_crcs=True, enable_data_crcs=True)
    w.start(profile="ros2", library=_library())
    topics = ros.topics_for(plan.has_feedforward)
    channel_ids = _register(w, topics, opts.px4)
    tx = _texts(plan, vm, mission)
    start = int(start_time_ns)
    if tx["mission_text"]:
        w.add_attachment(start, start, MISSION_ATTACHMENT, YAML_MEDIA_TYPE, tx["mission_text"])
    if tx["vehicle_text"]:
        w.add_attachment(start, start, VEHICLE_ATTACHMENT, YAML_MEDIA_TYPE, tx["vehicle_text"])
    w.add_metadata("amplan", plan_metadata(plan, vm, start, mission, opts))
    seq = {name: 0 for name in channel_ids}
    counts = dict(seq)

    def add(topic: str, n: int, data: bytes) -> None:
        w.add_message(channel_ids[topic], log_time=n, data=data, publish_time=n,
                      sequence=seq[topic])
        seq[topic] += 1
        counts[topic] += 1

    for topic, n, msg in _latched(plan, vm, start, mission, opts.px4):
        add(topic, n, bytes(store.serialize_cdr(msg, ros.TOPIC_BY_NAME[topic].msgtype)))
    ns, per = _per_sample(plan, vm, start, opts)
    N = ns.shape[0]
    # per topic: (topic, message, its type, all rows serialized at once or None)
    plan_rows = []
    for topic, obj in per:
        msgtype = ros.TOPIC_BY_NAME[topic].msgtype
        rows = encode_rows(store, msgtype, ros.message_definition(msgtype, opts.px4), obj, N) \
            if bulk else None
        plan_rows.append((topic, obj, msgtype, rows))
    for i in range(N):
        check_interrupt()  # a deferred SIGINT/SIGTERM stops the write here (amplan.atomic)
        n = int(ns[i])
        for topic, obj, msgtype, rows in plan_rows:
            add(topic, n, rows[i].tobytes() if rows is not None else
                bytes(store.serialize_cdr(take(obj, i), msgtype)))
    # as rosbag2 does when it closes a bag: the bag's metadata, counts included (rosbag2.py)
    w.add_metadata("rosbag2", rosbag2_metadata(
        [(t.name, t.msgtype, t.latched, counts[t.name]) for t in topics], start, int(ns[-1]),
        file_name, ros.ROS_DISTRO))
    w.finish()
    return counts


def _register(w, topics, px4: str) -> dict[str, int]:
    """Schemas (one per type, rosbag2's full text) and channels (rosbag2's QoS metadata)."""
    schema_ids: dict[str, int] = {}
    channel_ids: dict[str, int] = {}
    for spec in topics:
        if spec.msgtype not in schema_ids:
            schema_ids[spec.msgtype] = w.register_schema(
                spec.msgtype, "ros2msg", ros.message_definition(spec.msgtype, px4).encode("utf-8"))
        channel_ids[spec.name] = w.register_channel(
            spec.name, "cdr", schema_ids[spec.msgtype], {"offered_qos_profiles": spec.qos})
    return channel_ids


def write_mcap(plan: SampledPlan, vehicle_model, path, start_time_ns: int = 0,
               mission=None, options: ExportOptions | None = None) -> Path:
    """Write `plan` to `path` (atomically) as an MCAP file of ROS 2 messages; returns the path.

    vehicle_model: the VehicleModel the plan was made with (joint/link names, TF, URDF).
    start_time_ns: time of the file's first message (ns since an epoch the user chooses;
    default 0); the mission starts the lead-in later (framing.py): every log/publish time and
    header stamp is start_time_ns + lead-in + round(t·1e9), t mission time. mission: optional
    Mission (adds the mission-wide corridor marker, fills mission text/sha256 the plan lacks,
    and gives the export options when `options` is None). options: lead-in, tail, PX4 release
    and PX4 timestamp (ExportOptions; default: the mission's, else ExportOptions()).

    Raises ExportError (nothing written, no temporary file left) if the plan has NaN/inf,
    inconsistent shapes or segments, bad options, or if serialization or I/O fails.
    """
    path = Path(path)
    opts = _options(options, mission)
    _validate(plan, vehicle_model, path, start_time_ns, opts)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ExportError(str(path), f"cannot create the folder: {e.strerror or e}") from None
    try:
        # atomic_path: temporary file, fsync, rename, folder fsync; SIGINT/SIGTERM while the
        # temporary file exists stop the write at the next message and remove it (amplan.atomic)
        with atomic_path(path) as tmp, open(tmp, "wb") as f:
            counts = _write_stream(f, plan, vehicle_model, int(start_time_ns), mission,
                                   options=opts, file_name=path.name)
    except BaseException as e:
        if isinstance(e, AmplanError) or not isinstance(e, Exception):
            raise
        raise ExportError(str(path), f"writing failed, nothing written: "
                                     f"{type(e).__name__}: {e}") from e
    log.info("wrote %s: %d messages on %d topics", path, sum(counts.values()), len(counts))
    return path
