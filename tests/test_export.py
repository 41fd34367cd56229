"""MCAP export (issue 4): real files read back by independent readers.

rosbags' AnyReader (builds its types from the schema texts in the file) and the mcap library
check the round trip and the container; a Node script with the libraries Foxglove uses
(@mcap/core, @foxglove/rosmsg, @foxglove/rosmsg2-serialization) parses every schema and
deserializes and re-serializes every message. Expected values are recomputed here from the
in-memory plan, not taken from amplan.export.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from amplan.errors import AmplanError, ExportError
from amplan.export import mcap_info, read_mcap, write_mcap
from amplan.mission.types import ExportOptions
from amplan.vehicle.urdf import vehicle_urdf
from synthetic_plan import synthetic_plan, vehicle_model

ROOT = Path(__file__).resolve().parents[1]
NODE_DIR = Path(__file__).resolve().parent / "node"
CAMERA, GRIPPER = "plants/am4dof_camera.yaml", "plants/am3dof_gripper.yaml"
# the round-trip cases compare the file sample by sample with the plan: no lead-in, no tail
# (the synthetic plans end exactly at their mission end). tests/test_export_px4.py: the framing.
UNFRAMED = ExportOptions(lead_in_s=0.0, tail_s=0.0)
START_NS = 1_700_000_000_123_456_789  # not a multiple of 1000: PX4 µs are truncated
PER_SAMPLE = ["/fmu/in/trajectory_setpoint", "/fmu/in/offboard_control_mode", "/amplan/base_pose",
              "/amplan/base_twist", "/amplan/base_accel", "/amplan/joint_setpoint",
              "/amplan/feedforward", "/amplan/rotor_thrust", "/amplan/tool_pose",
              "/amplan/segment", "/tf"]
LATCHED = ["/robot_description", "/amplan/markers"]
TYPES = {
    "/fmu/in/trajectory_setpoint": "px4_msgs/msg/TrajectorySetpoint",
    "/fmu/in/offboard_control_mode": "px4_msgs/msg/OffboardControlMode",
    "/amplan/base_pose": "geometry_msgs/msg/PoseStamped",
    "/amplan/base_twist": "geometry_msgs/msg/TwistStamped",
    "/amplan/base_accel": "geometry_msgs/msg/AccelStamped",
    "/amplan/joint_setpoint": "sensor_msgs/msg/JointState",
    "/amplan/feedforward": "geometry_msgs/msg/WrenchStamped",
    "/amplan/rotor_thrust": "std_msgs/msg/Float64MultiArray",
    "/amplan/tool_pose": "geometry_msgs/msg/PoseStamped",
    "/amplan/segment": "std_msgs/msg/String",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/robot_description": "std_msgs/msg/String",
    "/amplan/markers": "visualization_msgs/msg/MarkerArray",
}
# written out here on purpose: the QoS YAML rosbag2 (Humble; integer enums) records for a
# reliable publisher
INF = "    sec: 9223372036\n    nsec: 854775807\n"
QOS = ("- history: 3\n  depth: 0\n  reliability: 1\n  durability: {d}\n  deadline:\n" + INF
       + "  lifespan:\n" + INF + "  liveliness: 1\n  liveliness_lease_duration:\n" + INF
       + "  avoid_ros_namespace_conventions: false")
QOS_VOLATILE, QOS_TRANSIENT_LOCAL = QOS.format(d=2), QOS.format(d=1)


# ---------------------------------------------------------------------------------- helpers

@dataclasses.dataclass
class Case:
    name: str
    plan: object
    vm: object
    path: Path


def _write(tmp: Path, vehicle: str, feedforward: bool = True, name: str = "plan.mcap") -> Case:
    plan = synthetic_plan(vehicle, feedforward=feedforward)
    vm = vehicle_model(vehicle)
    path = tmp / name
    write_mcap(plan, vm, path, start_time_ns=START_NS, options=UNFRAMED)
    return Case(Path(vehicle).stem, plan, vm, path)


@pytest.fixture(scope="module")
def camera(tmp_path_factory) -> Case:
    return _write(tmp_path_factory.mktemp("camera"), CAMERA)


@pytest.fixture(scope="module")
def gripper(tmp_path_factory) -> Case:
    return _write(tmp_path_factory.mktemp("gripper"), GRIPPER)


@pytest.fixture(scope="module")
def kinematic(tmp_path_factory) -> Case:
    return _write(tmp_path_factory.mktemp("kinematic"), CAMERA, feedforward=False)


@pytest.fixture(params=["camera", "gripper"])
def case(request) -> Case:
    return request.getfixturevalue(request.param)


def read_any(path: Path) -> dict[str, list[tuple[int, object]]]:
    """Every message by topic with its log time, via rosbags' AnyReader on the .mcap file."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list] = {}
    with AnyReader([path]) as reader:
        for conn, ts, raw in reader.messages():
            out.setdefault(conn.topic, []).append((ts, reader.deserialize(raw, conn.msgtype)))
    return out


def stamps(plan) -> np.ndarray:
    return START_NS + np.rint(np.asarray(plan.t) * 1e9).astype(np.int64)


def xyz(v) -> list[float]:
    return [v.x, v.y, v.z]


def xyzw(q) -> list[float]:
    return [q.x, q.y, q.z, q.w]


def quat_matrix(q) -> np.ndarray:
    x, y, z, w = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def ned(v) -> np.ndarray:
    v = np.asarray(v, float)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def wrap(x) -> np.ndarray:
    x = np.mod(np.asarray(x, float) + np.pi, 2 * np.pi) - np.pi  # [−π, π)
    return np.where(x == -np.pi, np.pi, x)                       # → (−π, π]


# ---------------------------------------------------------------------------------- round trip

def test_round_trip_every_topic_with_anyreader(case):
    plan, vm, desc = case.plan, case.vm, case.vm.desc
    msgs = read_any(case.path)
    N, ns = plan.t.shape[0], stamps(plan)
    assert set(msgs) == set(TYPES)
    for topic in PER_SAMPLE:
        assert [ts for ts, _ in msgs[topic]] == ns.tolist(), topic
    for topic in LATCHED:
        assert [ts for ts, _ in msgs[topic]] == [START_NS], topic
    R = plan.kin.R

    def headers(topic, frame):
        for i, (_, m) in enumerate(msgs[topic]):
            assert m.header.frame_id == frame, topic
            assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == ns[i], topic

    for topic in ["/amplan/base_pose", "/amplan/base_twist", "/amplan/base_accel",
                  "/amplan/tool_pose"]:
        headers(topic, "world")
    for topic in ["/amplan/joint_setpoint", "/amplan/feedforward"]:
        headers(topic, "base_link")

    pose = [m for _, m in msgs["/amplan/base_pose"]]
    np.testing.assert_array_equal([xyz(m.pose.position) for m in pose], plan.kin.p)
    np.testing.assert_array_equal([xyzw(m.pose.orientation) for m in pose], plan.kin.quat)
    twist = [m for _, m in msgs["/amplan/base_twist"]]
    np.testing.assert_array_equal([xyz(m.twist.linear) for m in twist], plan.kin.v)
    np.testing.assert_allclose([xyz(m.twist.angular) for m in twist],
                               np.einsum("nij,nj->ni", R, plan.kin.omega), rtol=0, atol=1e-12)
    acc = [m for _, m in msgs["/amplan/base_accel"]]
    np.testing.assert_array_equal([xyz(m.accel.linear) for m in acc], plan.kin.a)
    np.testing.assert_allclose([xyz(m.accel.angular) for m in acc],
                               np.einsum("nij,nj->ni", R, plan.kin.alpha), rtol=0, atol=1e-12)

    joints = [m for _, m in msgs["/amplan/joint_setpoint"]]
    urdf_joints = [j.get("name") for j in ET.fromstring(vehicle_urdf(desc)).iter("joint")
                   if j.get("type") != "fixed"]
    assert all(list(m.name) == urdf_joints == desc.joint_names for m in joints)
    np.testing.assert_array_equal([m.position for m in joints], plan.kin.eta)
    np.testing.assert_array_equal([m.velocity for m in joints], plan.kin.deta)
    np.testing.assert_array_equal([m.effort for m in joints], plan.inp.tau_eta)

    wrench = [m for _, m in msgs["/amplan/feedforward"]]
    np.testing.assert_array_equal([xyz(m.wrench.force) for m in wrench],
                                  np.column_stack([np.zeros((N, 2)), plan.inp.f_t]))
    np.testing.assert_array_equal([xyz(m.wrench.torque) for m in wrench], plan.inp.tau_b)
    rotor = [m for _, m in msgs["/amplan/rotor_thrust"]]
    np.testing.assert_array_equal([m.data for m in rotor], plan.inp.rotor_thrust)
    n = len(desc.rotors)
    assert all([(d.label, d.size, d.stride) for d in m.layout.dim] == [("rotor", n, n)]
               and m.layout.data_offset == 0 for m in rotor)

    tool = [m for _, m in msgs["/amplan/tool_pose"]]
    np.testing.assert_array_equal([xyz(m.pose.position) for m in tool], plan.tool_position)
    np.testing.assert_array_equal([xyzw(m.pose.orientation) for m in tool], plan.tool_quat)

    seg = [json.loads(m.data) for _, m in msgs["/amplan/segment"]]
    by_index = {s.index: s for s in plan.segments}
    for i, d in enumerate(seg):
        s = by_index[int(plan.segment[i])]
        assert (d["index"], d["name"], d["phase"], d["gripper"]) == \
            (s.index, s.name, "move" if plan.moving[i] else "hold", plan.gripper[i])
        assert (d["t_start"], d["t_move_end"], d["t_end"]) == (s.t_start, s.t_move_end, s.t_end)

    sp = [m for _, m in msgs["/fmu/in/trajectory_setpoint"]]
    assert [m.timestamp for m in sp] == [0] * N   # PX4 stamps on arrival
    f32 = np.float32
    np.testing.assert_array_equal([m.position for m in sp], ned(plan.kin.p).astype(f32))
    np.testing.assert_array_equal([m.velocity for m in sp], ned(plan.kin.v).astype(f32))
    np.testing.assert_array_equal([m.acceleration for m in sp], ned(plan.kin.a).astype(f32))
    assert np.isnan([m.jerk for m in sp]).all()   # not controlled (README, "Method")
    np.testing.assert_array_equal([m.yaw for m in sp],
                                  wrap(np.pi / 2 - plan.kin.rpy[:, 2]).astype(f32))
    np.testing.assert_array_equal(
        [m.yawspeed for m in sp], (-np.einsum("nij,nj->ni", R, plan.kin.omega)[:, 2]).astype(f32))
    ocm = [m for _, m in msgs["/fmu/in/offboard_control_mode"]]
    assert [m.timestamp for m in ocm] == [0] * N
    assert all((m.position, m.velocity, m.acceleration, m.attitude, m.body_rate,
                m.thrust_and_torque, m.direct_actuator)
               == (True, True, True, False, False, False, False) for m in ocm)

    assert msgs["/robot_description"][0][1].data == vehicle_urdf(desc)
    markers = msgs["/amplan/markers"][0][1].markers
    n_boxes = sum(len(s.corridor) for s in plan.segments)
    assert len(markers) == 4 * len(plan.segments) + n_boxes
    assert all(m.header.frame_id == "world" for m in markers)
    assert len({(m.ns, m.id) for m in markers}) == len(markers)
    axes = {(m.ns, m.id): m for m in markers if m.ns == "waypoint_axes"}
    for s in plan.segments:  # each arrow's x axis is the tool's x, y, z axis
        Rt = quat_matrix(s.target_quat)
        for a in range(3):
            m = axes[("waypoint_axes", 3 * s.index + a)]
            np.testing.assert_allclose(xyz(m.pose.position), s.target_position, atol=1e-12)
            np.testing.assert_allclose(quat_matrix(xyzw(m.pose.orientation))[:, 0], Rt[:, a],
                                       atol=1e-12)
    boxes = [m for m in markers if m.ns == "corridor"]
    for m, box in zip(boxes, [b for s in plan.segments for b in s.corridor]):
        np.testing.assert_allclose(xyz(m.pose.position), (box.lo + box.hi) / 2, atol=1e-12)
        np.testing.assert_allclose(xyz(m.scale), box.hi - box.lo, atol=1e-12)


def test_read_mcap_returns_the_plan(case):
    plan, vm = case.plan, case.vm
    rec = read_mcap(case.path)
    np.testing.assert_allclose(rec.t, plan.t, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(rec.stamp_ns, stamps(plan))
    assert rec.start_time_ns == START_NS and rec.n_samples == plan.t.shape[0]
    np.testing.assert_array_equal(rec.base_position, plan.kin.p)
    np.testing.assert_array_equal(rec.base_quat, plan.kin.quat)
    np.testing.assert_array_equal(rec.base_velocity, plan.kin.v)
    np.testing.assert_array_equal(rec.base_acceleration, plan.kin.a)
    np.testing.assert_allclose(rec.body_rates, plan.kin.omega, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rec.body_angular_acceleration, plan.kin.alpha, rtol=0, atol=1e-11)
    assert np.isnan(rec.base_jerk).all()   # the PX4 jerk: not controlled
    assert rec.joint_names == tuple(vm.desc.joint_names)
    np.testing.assert_array_equal(rec.joint_position, plan.kin.eta)
    np.testing.assert_array_equal(rec.joint_velocity, plan.kin.deta)
    np.testing.assert_array_equal(rec.joint_effort, plan.inp.tau_eta)
    np.testing.assert_array_equal(rec.thrust, plan.inp.f_t)
    np.testing.assert_array_equal(rec.torque, plan.inp.tau_b)
    np.testing.assert_array_equal(rec.rotor_thrust, plan.inp.rotor_thrust)
    np.testing.assert_array_equal(rec.tool_position, plan.tool_position)
    np.testing.assert_array_equal(rec.tool_quat, plan.tool_quat)
    np.testing.assert_array_equal(rec.segment, plan.segment)
    np.testing.assert_array_equal(rec.moving, plan.moving)
    assert list(rec.gripper) == list(plan.gripper)
    assert list(rec.phase) == ["move" if m else "hold" for m in plan.moving]
    assert [(s.index, s.name, s.t_start, s.t_move_end, s.t_end, s.gripper) for s in rec.segments] \
        == [(s.index, s.name, s.t_start, s.t_move_end, s.t_end, s.gripper) for s in plan.segments]
    assert rec.mission_yaml == plan.mission_text and rec.vehicle_yaml == plan.vehicle_text
    assert rec.urdf == vehicle_urdf(vm.desc)
    assert rec.has_feedforward and rec.planner == "flatness" and rec.rate_hz == plan.rate_hz
    assert rec.mission_name == plan.mission_name
    md = rec.metadata
    sha = hashlib.sha256
    assert md["mission_sha256"] == sha(rec.mission_yaml).hexdigest() == plan.mission_sha256
    assert md["vehicle_sha256"] == sha(rec.vehicle_yaml).hexdigest() == plan.vehicle_sha256
    assert md["start_time_ns"] == str(START_NS) and md["amplan_version"]
    assert md["world_frame"].startswith("world: ENU") and "NED" in md["px4_frames"]


def test_gripper_commands_recorded(gripper):
    rec = read_mcap(gripper.path)
    assert rec.segments[0].gripper == "open" and rec.segments[1].gripper == "closed"
    assert set(rec.gripper) == {None, "open", "closed"}
    first_open = int(np.argmax(rec.gripper == "open"))
    assert not rec.moving[first_open] and rec.segment[first_open] == 0  # commanded in the hold


# ---------------------------------------------------------------------------------- NED / TF

def test_yaw_and_axes_map_match_the_full_attitude():
    """yaw_ned = π/2 − ψ is the ZYX yaw of R_ned_frd = T·R_enu_flu·F for any attitude."""
    from amplan.export.ros import enu_to_ned, wrap_pi, yaw_enu_to_ned

    T = np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]])  # ENU → NED
    F = np.diag([1.0, -1, -1])                           # FRD → FLU
    rng = np.random.default_rng(4)
    for _ in range(200):
        q = rng.normal(size=4)
        R = quat_matrix(q)
        psi = np.arctan2(R[1, 0], R[0, 0])
        Rn = T @ R @ F
        assert abs(wrap_pi(yaw_enu_to_ned(psi) - np.arctan2(Rn[1, 0], Rn[0, 0]))) < 1e-12
        v = rng.normal(size=3)
        np.testing.assert_array_equal(enu_to_ned(v), T @ v)
    assert wrap_pi(np.pi) == np.pi and wrap_pi(-np.pi) == np.pi
    np.testing.assert_allclose(yaw_enu_to_ned([np.pi / 2, 0.0, -np.pi / 2, np.pi]),
                               [0.0, np.pi / 2, np.pi, -np.pi / 2], atol=1e-15)


def test_ned_consistency_between_topics(case):
    msgs = read_any(case.path)
    plan = case.plan
    sp = [m for _, m in msgs["/fmu/in/trajectory_setpoint"]]
    pose = [m for _, m in msgs["/amplan/base_pose"]]
    twist = [m for _, m in msgs["/amplan/base_twist"]]
    acc = [m for _, m in msgs["/amplan/base_accel"]]
    f32 = np.float32
    p_enu = np.array([xyz(m.pose.position) for m in pose])
    def swap(v):  # (x, y, z) → (y, x, −z), as float32
        v = np.asarray(v, float)
        return np.column_stack([v[:, 1], v[:, 0], -v[:, 2]]).astype(f32)

    np.testing.assert_array_equal([m.position for m in sp], swap(p_enu))
    v_enu = np.array([xyz(m.twist.linear) for m in twist])
    np.testing.assert_array_equal([m.velocity for m in sp], swap(v_enu))
    a_enu = np.array([xyz(m.accel.linear) for m in acc])
    np.testing.assert_array_equal([m.acceleration for m in sp], swap(a_enu))
    assert np.isnan([m.jerk for m in sp]).all()
    # yaw from the base_pose quaternion (ZYX yaw of R), then π/2 − ψ wrapped to (−π, π]
    q = np.array([xyzw(m.pose.orientation) for m in pose])
    x, y, z, w = q.T
    psi = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    yaw = np.array([m.yaw for m in sp], dtype=float)
    np.testing.assert_allclose(wrap(yaw - (np.pi / 2 - psi)), 0, atol=5e-7)
    assert np.all((yaw > -np.pi) & (yaw <= np.float32(np.pi)))
    assert yaw.min() < -np.pi / 2 and yaw.max() > np.pi / 2  # the path yaws through ±π in NED
    # yawspeed: NED z is −ENU z of ω_world (the twist's angular part)
    wz = np.array([m.twist.angular.z for m in twist])
    yawspeed = np.array([m.yawspeed for m in sp])
    np.testing.assert_array_equal(yawspeed, (-wz).astype(f32))
    # against the ZYX Euler rates: ω_world,z = ψ̇ − φ̇·sin θ (ENU), so
    # yawspeed_ned = −(ψ̇ − φ̇ sin θ); ENU yaw decreasing (clockwise seen from above) is a
    # positive NED yawspeed
    rpy = np.unwrap(plan.kin.rpy, axis=0)
    dphi, dpsi = np.gradient(rpy[:, 0], plan.t), np.gradient(rpy[:, 2], plan.t)
    fast = np.abs(dpsi) > 0.1
    assert fast.sum() > 10
    assert np.all(np.sign(yawspeed[fast]) == -np.sign(dpsi[fast]))
    np.testing.assert_allclose(yawspeed, -(dpsi - dphi * np.sin(rpy[:, 1])), rtol=0, atol=0.01)


def test_tf_chain_reproduces_tool_pose(case):
    msgs = read_any(case.path)
    tool = [m for _, m in msgs["/amplan/tool_pose"]]
    vm = case.vm
    expected_children = ["base_link"] + list(vm.link_names) + ["tool"]
    for i, (_, tfm) in enumerate(msgs["/tf"]):
        edges = {t.child_frame_id: t for t in tfm.transforms}
        assert [t.child_frame_id for t in tfm.transforms] == expected_children
        assert all(t.header.stamp == tfm.transforms[0].header.stamp for t in tfm.transforms)

        def pose_in_world(frame):
            if frame == "world":
                return np.eye(3), np.zeros(3)
            t = edges[frame]
            Rp, pp = pose_in_world(t.header.frame_id)
            Rl = quat_matrix(xyzw(t.transform.rotation))
            return Rp @ Rl, Rp @ np.asarray(xyz(t.transform.translation)) + pp

        R, p = pose_in_world("tool")
        np.testing.assert_allclose(p, xyz(tool[i].pose.position), rtol=0, atol=1e-9)
        np.testing.assert_allclose(R, quat_matrix(xyzw(tool[i].pose.orientation)),
                                   rtol=0, atol=1e-9)
        if i % 20 == 0:  # every link frame against the model's forward kinematics
            Rb, pb = pose_in_world("base_link")
            frames = vm.frames_in_body(case.plan.kin.eta[i])
            for name, (Rf, pf) in zip(vm.link_names + ["tool"], frames):
                Rw, pw = pose_in_world(name)
                np.testing.assert_allclose(Rb.T @ Rw, Rf, atol=1e-9)
                np.testing.assert_allclose(Rb.T @ (pw - pb), pf, atol=1e-9)
    # the TF tree is the URDF's: each child link's parent as in <joint><parent link=…>
    urdf = ET.fromstring(vehicle_urdf(vm.desc))
    parent_of = {j.find("child").get("link"): j.find("parent").get("link")
                 for j in urdf.iter("joint")}
    tfm = msgs["/tf"][0][1]
    assert {t.child_frame_id: t.header.frame_id for t in tfm.transforms} == \
        {"base_link": "world", **parent_of}


# ---------------------------------------------------------------------------------- container

def test_schemas_channels_statistics_and_crcs(case):
    from mcap.reader import make_reader
    from mcap.records import Chunk, DataEnd, Footer
    from mcap.stream_reader import StreamReader

    from amplan.export.ros import px4_msg_text

    N = case.plan.t.shape[0]
    with open(case.path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        header, summary = reader.get_header(), reader.get_summary()
        assert header.profile == "ros2"
        attachments = list(reader.iter_attachments())
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        times = [(m.log_time, m.publish_time)
                 for _, _, m in reader.iter_messages(log_time_order=False)]
    assert summary is not None and summary.statistics is not None
    channels = {c.topic: c for c in summary.channels.values()}
    assert set(channels) == set(TYPES)
    for topic, ch in channels.items():
        schema = summary.schemas[ch.schema_id]
        assert schema.name == TYPES[topic] and re.fullmatch(r"\w+/msg/\w+", schema.name)
        assert schema.encoding == "ros2msg" and ch.message_encoding == "cdr"
        assert ch.metadata["offered_qos_profiles"] == (QOS_TRANSIENT_LOCAL if topic in LATCHED
                                                       else QOS_VOLATILE), topic
        expected = 1 if topic in LATCHED else N
        assert summary.statistics.channel_message_counts[ch.id] == expected, topic
        text = schema.data.decode()
        if schema.name.startswith("px4_msgs/"):  # the upstream file, verbatim
            assert text == px4_msg_text(schema.name)
        else:
            blocks = text.split("\n" + "=" * 80 + "\n")
            assert all(b.startswith("MSG: ") for b in blocks[1:])
            deps = [b.split("\n", 1)[0][5:] for b in blocks[1:]]
            assert len(deps) == len(set(deps)) and all(re.fullmatch(r"\w+/\w+", d) for d in deps)
    assert "uint32 MESSAGE_VERSION = 0" in px4_msg_text("px4_msgs/msg/TrajectorySetpoint")
    assert summary.statistics.message_count == len(PER_SAMPLE) * N + len(LATCHED) == len(times)
    assert all(lt == pt for lt, pt in times)
    assert summary.statistics.message_start_time == START_NS
    assert {a.name: a.media_type for a in attachments} == \
        {"mission.yaml": "application/yaml", "vehicle.yaml": "application/yaml"}
    assert {a.name: a.data for a in attachments} == \
        {"mission.yaml": case.plan.mission_text, "vehicle.yaml": case.plan.vehicle_text}
    assert list(metadata["rosbag2"]) == ["serialized_metadata"]   # tests/test_export_px4.py
    assert metadata["amplan"]["n_samples"] == str(N)
    # CRCs are on: chunks, data section, summary; chunks are uncompressed
    records = list(StreamReader(str(case.path), emit_chunks=True, validate_crcs=True).records)
    chunks = [r for r in records if isinstance(r, Chunk)]
    assert chunks and all(c.uncompressed_crc != 0 and c.compression == "" for c in chunks)
    assert next(r for r in records if isinstance(r, DataEnd)).data_section_crc != 0
    assert next(r for r in records if isinstance(r, Footer)).summary_crc != 0
    info = mcap_info(case.path)
    assert info.profile == "ros2" and info.has_statistics and info.compressions == ("",)
    assert {t.name: t.count for t in info.topics} == {t: 1 if t in LATCHED else N for t in TYPES}


def test_kinematic_baseline_has_no_feedforward(kinematic):
    msgs = read_any(kinematic.path)
    N = kinematic.plan.t.shape[0]
    assert set(msgs) == set(TYPES) - {"/amplan/feedforward", "/amplan/rotor_thrust"}
    assert all(len(m.effort) == 0 and len(m.position) == kinematic.vm.k
               for _, m in msgs["/amplan/joint_setpoint"])
    assert len(msgs["/fmu/in/trajectory_setpoint"]) == N
    rec = read_mcap(kinematic.path)
    assert not rec.has_feedforward and rec.planner == "waypoint"
    assert rec.thrust is None and rec.torque is None and rec.rotor_thrust is None
    assert rec.joint_effort is None
    np.testing.assert_array_equal(rec.joint_position, kinematic.plan.kin.eta)


# ---------------------------------------------------------------------------------- corruption

def _flip(src: Path, dst: Path, offset: int) -> Path:
    data = bytearray(src.read_bytes())
    data[offset] ^= 0x5A
    dst.write_bytes(bytes(data))
    return dst


def _message_payload_offset(path: Path, topic: str, index: int) -> int:
    """Offset in the file of the middle of message `index` on `topic` (chunks are uncompressed)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        msgs = [m for _, c, m in make_reader(f).iter_messages(topics=[topic])]
    data = path.read_bytes()
    payload = msgs[index].data
    at = data.find(payload)
    assert at > 0 and data.find(payload, at + 1) < 0
    return at + len(payload) // 2


@pytest.mark.parametrize("where", ["message", "attachment", "summary"])
def test_flipped_byte_is_a_clear_error(camera, tmp_path, where):
    data = camera.path.read_bytes()
    if where == "message":
        off = _message_payload_offset(camera.path, "/amplan/base_pose", 50)
    elif where == "attachment":
        off = data.find(camera.plan.vehicle_text) + 100
    else:  # inside the Statistics record of the summary section
        from mcap.records import Footer
        from mcap.stream_reader import StreamReader

        footer = next(r for r in StreamReader(str(camera.path)).records if isinstance(r, Footer))
        off = footer.summary_start + 20
    bad = _flip(camera.path, tmp_path / "bad plan.mcap", off)
    pattern = re.escape(str(bad)) + r": corrupted MCAP file: .*(crc|CRC)"
    with pytest.raises(ExportError, match=pattern):
        read_mcap(bad)
    with pytest.raises(ExportError, match="corrupted"):
        mcap_info(bad)
    assert issubclass(ExportError, AmplanError) and ExportError.exit_code == 2


def test_truncated_and_foreign_files(camera, tmp_path):
    short = tmp_path / "short.mcap"
    short.write_bytes(camera.path.read_bytes()[:-100])
    with pytest.raises(ExportError, match=re.escape(str(short)) + ": truncated"):
        read_mcap(short)
    text = tmp_path / "notes.mcap"
    text.write_text("hello " * 50)
    with pytest.raises(ExportError, match="not an MCAP file"):
        read_mcap(text)
    with pytest.raises(ExportError, match="cannot read the file"):
        read_mcap(tmp_path / "missing.mcap")
    # a valid MCAP that amplan did not write
    from mcap.writer import Writer

    other = tmp_path / "other.mcap"
    with open(other, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2")
        w.finish()
    with pytest.raises(ExportError, match="not an amplan plan file"):
        read_mcap(other)


# ---------------------------------------------------------------------------------- determinism

def test_same_plan_gives_byte_identical_files(camera, tmp_path):
    # the file's name is in rosbag2's metadata record: the same name in other folders
    again = tmp_path / "again" / "plan.mcap"
    write_mcap(camera.plan, camera.vm, again, start_time_ns=START_NS, options=UNFRAMED)
    assert again.read_bytes() == camera.path.read_bytes()
    rebuilt = synthetic_plan(CAMERA)  # a new plan object with the same content
    third = tmp_path / "third" / "plan.mcap"
    write_mcap(rebuilt, vehicle_model(CAMERA), third, start_time_ns=START_NS, options=UNFRAMED)
    assert third.read_bytes() == camera.path.read_bytes()
    shifted = tmp_path / "shifted" / "plan.mcap"
    write_mcap(camera.plan, camera.vm, shifted, start_time_ns=START_NS + 1, options=UNFRAMED)
    assert shifted.read_bytes() != camera.path.read_bytes()


@pytest.mark.parametrize("vehicle,ff", [(CAMERA, True), (GRIPPER, True), (CAMERA, False),
                                         ("plants/quad_boom.yaml", True)])
def test_bulk_serialization_writes_the_reference_bytes(vehicle, ff):
    """The writer's bulk CDR path (cdr_encode) gives the same file as serializing every message
    with rosbags, and it is the path taken for every topic without per-sample strings."""
    import io

    from amplan.export import ros
    from amplan.export.cdr_encode import encode_rows
    from amplan.export.writer import _per_sample, _write_stream

    plan, vm = synthetic_plan(vehicle, feedforward=ff), vehicle_model(vehicle)
    files = []
    for bulk in (True, False):
        f = io.BytesIO()
        _write_stream(f, plan, vm, START_NS, None, bulk=bulk)   # the default framing
        files.append(f.getvalue())
    assert files[0] == files[1]
    ns, per = _per_sample(plan, vm, START_NS)
    store = ros.typestore()
    bulk = {t: encode_rows(store, ros.TOPIC_BY_NAME[t].msgtype,
                           ros.message_definition(ros.TOPIC_BY_NAME[t].msgtype), obj, len(ns))
            is not None for t, obj in per}
    assert [t for t, ok in bulk.items() if not ok] == [ros.SEGMENT], bulk


def test_bulk_serialization_refuses_what_it_cannot_write_exactly():
    """Per-sample strings, or a sequence whose length changes between samples: None (the writer
    then serializes message by message)."""
    from amplan.export import ros
    from amplan.export.cdr_encode import PerSample, encode_rows
    from amplan.export.writer import _types

    M, store = _types(), ros.typestore()
    js = "sensor_msgs/msg/JointState"
    hdr = M.Header(stamp=M.Time(sec=PerSample(np.arange(4)), nanosec=0), frame_id="base_link")
    good = M.JointState(header=hdr, name=["a", "b"], position=PerSample(np.ones((4, 2))),
                        velocity=np.zeros(2), effort=np.zeros(0))
    rows = encode_rows(store, js, ros.message_definition(js), good, 4)
    assert rows is not None and rows.shape[0] == 4
    assert rows[3].tobytes() == bytes(store.serialize_cdr(
        M.JointState(header=M.Header(stamp=M.Time(sec=3, nanosec=0), frame_id="base_link"),
                     name=["a", "b"], position=np.ones(2), velocity=np.zeros(2),
                     effort=np.zeros(0)), js))
    ragged = M.JointState(header=hdr, name=["a", "b"], position=PerSample([np.ones(2)] * 4),
                          velocity=np.zeros(2), effort=np.zeros(0))
    assert encode_rows(store, js, ros.message_definition(js), ragged, 4) is None
    text = M.String(data=PerSample(["x", "yy", "z", "w"]))
    assert encode_rows(store, "std_msgs/msg/String",
                       ros.message_definition("std_msgs/msg/String"), text, 4) is None
    assert encode_rows(store, js, ros.message_definition(js), good, 5) is None  # 4 rows, not 5


# ---------------------------------------------------------------------------------- atomic write

def _no_leftovers(folder: Path, keep: set[str]) -> None:
    assert sorted(p.name for p in folder.iterdir()) == sorted(keep)


def test_nan_plan_is_rejected_before_writing(camera, tmp_path):
    plan = camera.plan
    p = plan.kin.p.copy()
    p[10, 1] = np.nan
    q = plan.tool_quat.copy()
    q[3:5] = np.inf
    bad = dataclasses.replace(plan, kin=dataclasses.replace(plan.kin, p=p), tool_quat=q)
    target = tmp_path / "plan.mcap"
    with pytest.raises(ExportError) as err:
        write_mcap(bad, camera.vm, target)
    msg = str(err.value)
    assert msg.startswith(f"{target}: plan of mission 'synthetic two-segment' rejected, "
                          "nothing written")
    assert "kin.p: NaN or inf at sample 10 (t = 0.5 s)" in msg
    assert "tool_quat: NaN or inf at sample 3 (t = 0.15 s) (2 samples)" in msg  # every problem
    _no_leftovers(tmp_path, set())
    # an existing file is left as it was
    target.write_bytes(b"previous plan")
    with pytest.raises(ExportError):
        write_mcap(bad, camera.vm, target)
    assert target.read_bytes() == b"previous plan"
    _no_leftovers(tmp_path, {"plan.mcap"})


def test_inconsistent_plans_are_rejected(camera, tmp_path):
    plan = camera.plan
    seg = plan.segment.copy()
    seg[7] = 5
    cases = [
        (dict(segment=seg), r"segment: index 5 at sample 7 .* is not a segment \[0, 1\]"),
        (dict(base_jerk=plan.base_jerk[:-1]), r"base_jerk: expected shape \(141, 3\)"),
        (dict(rate_hz=0.0), r"rate_hz: expected a finite rate > 0 Hz"),
        (dict(t=plan.t[::-1].copy()), r"t: expected strictly increasing times"),
        (dict(inp=None), r"inp: missing although has_feedforward is true"),
    ]
    for change, pattern in cases:
        with pytest.raises(ExportError, match=pattern):
            write_mcap(dataclasses.replace(plan, **change), camera.vm, tmp_path / "plan.mcap")
    with pytest.raises(ExportError, match="start_time_ns: expected an integer ≥ 0"):
        write_mcap(plan, camera.vm, tmp_path / "plan.mcap", start_time_ns=-5)
    _no_leftovers(tmp_path, set())


def test_failure_while_writing_leaves_nothing(camera, tmp_path, monkeypatch):
    from amplan.export import ros

    store = ros.typestore()
    real = store.serialize_cdr
    calls = {"n": 0}

    def flaky(msg, typename, *a, **kw):
        calls["n"] += 1
        if calls["n"] > 60:  # well into the data section (per-sample strings, after the bulk)
            raise RuntimeError("serializer exploded")
        return real(msg, typename, *a, **kw)

    monkeypatch.setattr(store, "serialize_cdr", flaky)
    target = tmp_path / "plan.mcap"
    target.write_bytes(b"previous plan")
    with pytest.raises(ExportError, match=r"writing failed, nothing written: RuntimeError: "
                                          r"serializer exploded"):
        write_mcap(camera.plan, camera.vm, target)
    assert calls["n"] == 61
    assert target.read_bytes() == b"previous plan"
    _no_leftovers(tmp_path, {"plan.mcap"})
    monkeypatch.undo()
    write_mcap(camera.plan, camera.vm, target, start_time_ns=START_NS,
               options=UNFRAMED)  # and works again
    assert target.read_bytes() == camera.path.read_bytes()
    assert oct(target.stat().st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask() -> int:
    old = os.umask(0)
    os.umask(old)
    return old


# ---------------------------------------------------------------------------------- inspect CLI

def _inspect(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "amplan.export.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)


def test_inspect_prints_topics_segments_and_metadata(gripper):
    r = _inspect(gripper.path)
    assert r.returncode == 0, r.stderr
    out = r.stdout
    N = gripper.plan.t.shape[0]
    for topic, typ in TYPES.items():
        count = 1 if topic in LATCHED else N
        durability = "transient-local" if topic in LATCHED else "volatile"
        assert re.search(rf"^  {re.escape(topic)}\s+{re.escape(typ)}\s+{count}\s+reliable, "
                         rf"{durability}$", out, re.M), topic
    assert "rate 20 Hz (measured 20 Hz), 141 samples, duration 7.000 s" in out
    assert re.search(r"^\s+0\s+reach_shelf\s+0\.000\s+2\.500\s+3\.500\s+open$", out, re.M)
    assert re.search(r"^\s+1\s+inspect_corner\s+3\.500\s+6\.500\s+7\.000\s+closed$", out, re.M)
    assert f"vehicle_sha256: {gripper.plan.vehicle_sha256}" in out
    assert "mission 'synthetic two-segment', vehicle 'am3dof_gripper', planner flatness" in out
    js = json.loads(_inspect("--json", gripper.path).stdout)
    assert js["samples"] == N and js["rate_hz"] == 20.0 and len(js["segments"]) == 2
    assert {t["topic"]: t["count"] for t in js["topics"]}["/tf"] == N


def test_inspect_reports_corruption_with_exit_code_2(camera, tmp_path):
    bad = _flip(camera.path, tmp_path / "bad.mcap",
                _message_payload_offset(camera.path, "/tf", 3))
    r = _inspect(bad)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.startswith(f"error: {bad}: corrupted MCAP file")
    r = _inspect(tmp_path / "missing.mcap")
    assert r.returncode == 2 and "cannot read the file" in r.stderr


# ---------------------------------------------------------------------------------- Foxglove

def _npm_ci() -> None:
    npm = shutil.which("npm")
    assert npm, "node is installed but npm is not: cannot install tests/node's packages"
    marker = NODE_DIR / "node_modules" / ".package-lock.json"
    lock = NODE_DIR / "package-lock.json"
    if marker.exists() and marker.stat().st_mtime >= lock.stat().st_mtime:
        return
    r = subprocess.run([npm, "ci", "--no-audit", "--no-fund"], cwd=NODE_DIR,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"npm ci failed:\n{r.stdout}\n{r.stderr}"


@pytest.mark.skipif(shutil.which("node") is None, reason="node is not installed")
@pytest.mark.parametrize("fixture", ["camera", "gripper", "kinematic"])
def test_foxglove_libraries_parse_every_schema_and_message(fixture, request):
    c = request.getfixturevalue(fixture)
    _npm_ci()
    r = subprocess.run(["node", "check.mjs", str(c.path)], cwd=NODE_DIR, capture_output=True,
                       text=True, timeout=300)
    assert r.stdout, r.stderr
    out = json.loads(r.stdout)
    assert out["errors"] == [] and r.returncode == 0
    plan, N = c.plan, c.plan.t.shape[0]
    topics = set(TYPES) - (set() if plan.has_feedforward else
                           {"/amplan/feedforward", "/amplan/rotor_thrust"})
    assert out["header"]["profile"] == "ros2"
    assert set(out["topics"]) == topics and set(out["schemas"]) == {TYPES[t] for t in topics}
    assert out["messages"] == out["reencoded_identical"] == (len(topics) - 2) * N + 2
    for topic, t in out["topics"].items():
        assert t["type"] == TYPES[topic] and t["messageEncoding"] == "cdr"
        assert t["schemaEncoding"] == "ros2msg" and "offered_qos_profiles" in t["metadata"]
        assert t["count"] == (1 if topic in LATCHED else N)
        assert out["statistics"]["channelMessageCounts"][topic] == str(t["count"])
    assert out["schemas"]["px4_msgs/msg/TrajectorySetpoint"]["fields"] == \
        ["timestamp", "position", "velocity", "acceleration", "jerk", "yaw", "yawspeed"]
    sp = out["topics"]["/fmu/in/trajectory_setpoint"]
    ns = stamps(plan)
    assert sp["last"]["timestamp"] == "0" and sp["lastLogTime"] == str(ns[-1])
    np.testing.assert_array_equal(np.float32(sp["last"]["position"]),
                                  ned(plan.kin.p[-1]).astype(np.float32))
    pose = out["topics"]["/amplan/base_pose"]["last"]["pose"]
    assert [pose["position"][k] for k in "xyz"] == plan.kin.p[-1].tolist()
    joint = out["topics"]["/amplan/joint_setpoint"]["last"]
    assert joint["name"] == c.vm.desc.joint_names and joint["position"] == plan.kin.eta[-1].tolist()
    assert out["topics"]["/robot_description"]["first"]["data"] == vehicle_urdf(c.vm.desc)


def test_mission_adds_its_corridor_and_fills_missing_texts(camera, tmp_path):
    from types import SimpleNamespace

    from amplan.mission.types import Box

    plan = dataclasses.replace(camera.plan, mission_text=b"", mission_sha256="", mission_file="")
    text = b"name: from the mission object\n"
    mission = SimpleNamespace(
        text=text, file="tasks/m.yaml", sha256=hashlib.sha256(text).hexdigest(),
        limits=SimpleNamespace(corridor=Box(np.array([-3.0, -2.0, 0.2]), np.array([3.0, 4.0, 3.0]))))
    out = write_mcap(plan, camera.vm, tmp_path / "m.mcap", start_time_ns=START_NS, mission=mission)
    assert out == tmp_path / "m.mcap"
    markers = read_any(out)["/amplan/markers"][0][1].markers
    box = [m for m in markers if m.ns == "mission_corridor"]
    assert len(box) == 1 and xyz(box[0].pose.position) == [0.0, 1.0, 1.6]
    assert xyz(box[0].scale) == [6.0, 6.0, 2.8]
    rec = read_mcap(out)
    assert rec.mission_yaml == text and rec.metadata["mission_file"] == "tasks/m.yaml"
    assert rec.metadata["mission_sha256"] == mission.sha256


def test_vehicle_without_arm_round_trips(tmp_path):
    """k = 0 (fixed boom, Case 1): the TF chain is base_link → tool only."""
    from amplan.export import read_mcap, write_mcap
    from amplan.mission.loader import load_missions
    from amplan.plan.planner import plan_mission
    from amplan.vehicle.model import VehicleModel

    m = load_missions("tasks/case1_boom.yaml")[0]
    res = plan_mission(m, toppra=False)
    assert res.status == "ok"
    path = write_mcap(res.plan, VehicleModel(m.vehicle), tmp_path / "plan.mcap", mission=m)
    rec = read_mcap(path)
    mission = rec.in_mission   # the mission's own samples; its 3 s lead-in and tail around
    np.testing.assert_allclose(rec.tool_position[mission], res.plan.tool_position, atol=1e-12)
    assert rec.joint_position.shape == (rec.n_samples, 0) and mission.sum() == len(res.plan.t)


# ---------------------------------------------------------------------------------- schema texts

def _closure_order(store, name: str) -> list[str]:
    """rosbag2's order of the dependency blocks (LocalMessageDefinitionSource): depth first,
    each type's direct dependencies in sorted order, each written once; the graph is read from
    rosbags' own parse of the ROS 2 Jazzy interfaces (not from amplan's regexes)."""
    def deps(t):
        out = set()
        for _, (kind, sub) in store.fielddefs[t][1]:
            while kind.name in ("ARRAY", "SEQUENCE"):
                (kind, sub), _ = sub
            if kind.name == "NAME":
                out.add(sub)
        return sorted(out, key=lambda x: x.replace("/msg/", "/"))

    seen, order = set(), []

    def walk(t):
        for d in deps(t):
            if d not in seen:
                seen.add(d)
                order.append(d)
                walk(d)
    walk(name)
    return [d.replace("/msg/", "/") for d in order]


@pytest.mark.parametrize("msgtype", sorted({t for t in TYPES.values()
                                             if not t.startswith("px4_msgs/")}))
def test_message_definitions_are_the_upstream_files_in_rosbag2_order(msgtype):
    """Each schema text: the upstream .msg file of the type (read here from msg/), then every
    dependency once, in rosbag2's order, as `\\n` + 80 '=' + `\\nMSG: pkg/Type\\n` + its file."""
    from rosbags.typesys import Stores, get_typestore

    from amplan.export import ros

    msg_dir = Path(ros.__file__).parent / "msg" / "ros2-jazzy"

    def upstream(name):
        pkg, typ = name.replace("/msg/", "/").split("/")
        return (msg_dir / pkg / f"{typ}.msg").read_text("utf-8")

    ros.message_definition.cache_clear()          # built here, not taken from an earlier test
    text = ros.message_definition(msgtype)
    blocks = text.split("\n" + "=" * 80 + "\n")
    assert blocks[0] == upstream(msgtype)
    names = [b.split("\n", 1)[0] for b in blocks[1:]]
    assert all(n.startswith("MSG: ") for n in names)
    names = [n[5:] for n in names]
    assert names == _closure_order(get_typestore(Stores.ROS2_JAZZY), msgtype)
    for n, b in zip(names, blocks[1:]):
        assert b == f"MSG: {n}\n" + upstream(n)


def test_msg_text_names_and_releases():
    from amplan.export import ros

    base = Path(ros.__file__).parent / "msg"
    for px4 in ("v1.14", "v1.15", "v1.16"):
        want = (base / "px4_msgs" / f"release-{px4[1:]}" / "TrajectorySetpoint.msg").read_text()
        assert ros.msg_text("px4_msgs/msg/TrajectorySetpoint", px4) == want
        assert ros.px4_msg_text("px4_msgs/msg/TrajectorySetpoint", px4) == want
    assert ros.msg_text("px4_msgs/msg/TrajectorySetpoint") == \
        (base / "px4_msgs" / "release-1.16" / "TrajectorySetpoint.msg").read_text()
    assert ros.px4_msg_text("px4_msgs/msg/OffboardControlMode") == \
        (base / "px4_msgs" / "release-1.16" / "OffboardControlMode.msg").read_text()
    assert ros.msg_text("geometry_msgs/Pose") == ros.msg_text("geometry_msgs/msg/Pose") == \
        (base / "ros2-jazzy" / "geometry_msgs" / "Pose.msg").read_text()
    for bad in ("geometry_msgs", "geometry_msgs/msg/", "a/b/c/d", "geometry msgs/Pose"):
        with pytest.raises(ValueError, match="not a message type name"):
            ros.msg_text(bad)


def test_qos_profile_yaml_is_what_rosbag2_records():
    """rosbag2 (Humble, yaml-cpp's Dump: block style, no trailing newline) for one reliable
    publisher: history UNKNOWN (3), depth 0, reliability RELIABLE (1), durability
    TRANSIENT_LOCAL (1) / VOLATILE (2), RMW_DURATION_INFINITE = 2^63 − 1 ns, liveliness
    AUTOMATIC (1)."""
    import yaml

    from amplan.export import ros

    inf = {"sec": 9223372036, "nsec": 854775807}
    assert (inf["sec"] * 10 ** 9 + inf["nsec"]) == 2 ** 63 - 1
    for latched, durability in ((True, 1), (False, 2)):
        text = ros.qos_profiles_yaml(latched)
        assert not text.endswith("\n") and text.startswith("- history: 3\n")
        assert yaml.safe_load(text) == [{
            "history": 3, "depth": 0, "reliability": 1, "durability": durability,
            "deadline": inf, "lifespan": inf, "liveliness": 1,
            "liveliness_lease_duration": inf, "avoid_ros_namespace_conventions": False}]
        assert yaml.safe_dump(yaml.safe_load(text), sort_keys=False,
                              default_flow_style=False).rstrip("\n") == text
    assert ros.TOPIC_BY_NAME["/robot_description"].qos == ros.qos_profiles_yaml(True)
    assert ros.TOPIC_BY_NAME["/amplan/base_pose"].qos == ros.qos_profiles_yaml(False)
