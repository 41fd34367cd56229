"""plan.mcap framed for PX4 offboard and rosbag2 (issue 15): lead-in and tail, PX4's timestamp
rule, px4_msgs layouts of the PX4 releases, rosbag2's metadata record, upstream schema texts,
the URDF's geometry, the export options of the mission and the command line.

Oracles: rosbags' AnyReader and typestores built from the shipped upstream .msg texts (not
amplan's), PX4's uXRCE-DDS timestamp rule and commander's freshness check written out here,
rosbag2's YAML decoding rules (yaml.hpp, qos.cpp of the jazzy branch) read with PyYAML, urdfdom
(through Pinocchio) for the URDF.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import subprocess
import sys
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import yaml

from amplan.errors import ExportError, MissionError, VehicleError
from amplan.export import mcap_info, read_mcap, ros, write_mcap
from amplan.mission.types import ExportOptions
from synthetic_plan import synthetic_plan, vehicle_model

ROOT = Path(__file__).resolve().parents[1]
CAMERA = "plants/am4dof_camera.yaml"
START_NS = 1_700_000_000_123_456_789
MSG = resources.files("amplan.export") / "msg"


def _write(tmp: Path, options=ExportOptions(), name="plan.mcap", **plan_kw) -> tuple:
    plan = synthetic_plan(CAMERA, **plan_kw)
    path = write_mcap(plan, vehicle_model(CAMERA), tmp / name, start_time_ns=START_NS,
                      options=options)
    return plan, path


def _read_any(path: Path) -> dict:
    from rosbags.highlevel import AnyReader

    out: dict = {}
    with AnyReader([path]) as reader:
        for conn, ts, raw in reader.messages():
            out.setdefault(conn.topic, []).append((ts, reader.deserialize(raw, conn.msgtype)))
    return out


# ------------------------------------------------------------------------ 1. lead-in and tail

def test_lead_in_hovers_at_the_start_with_the_heartbeat(tmp_path):
    plan, path = _write(tmp_path)   # defaults: 3 s lead-in, 3 s tail, 20 Hz
    msgs = _read_any(path)
    n_lead = 60
    ts = [t for t, _ in msgs["/fmu/in/offboard_control_mode"]]
    assert ts[0] == START_NS and np.all(np.diff(ts) == 50_000_000)   # 20 Hz from the first message
    sp = [m for _, m in msgs["/fmu/in/trajectory_setpoint"]]
    start = np.float32([plan.kin.p[0][1], plan.kin.p[0][0], -plan.kin.p[0][2]])
    for m in sp[:n_lead]:
        np.testing.assert_array_equal(m.position, start)
        assert not np.any(m.velocity) and not np.any(m.acceleration) and np.isnan(m.jerk).all()
        assert m.yawspeed == 0
    assert [m.position.tolist() for m in sp[n_lead:n_lead + 3]] == \
        [np.float32(ros.enu_to_ned(p)).tolist() for p in plan.kin.p[:3]]
    seg = [json.loads(m.data) for _, m in msgs["/amplan/segment"]]
    assert [d["phase"] for d in seg[:n_lead]] == ["lead_in"] * n_lead
    assert seg[0]["t"] == -3.0 and seg[n_lead]["t"] == 0.0 and seg[n_lead]["phase"] == "move"
    joints = [m for _, m in msgs["/amplan/joint_setpoint"]]
    assert all(np.array_equal(m.position, plan.kin.eta[0]) and not np.any(m.velocity)
               for m in joints[:n_lead])
    md = mcap_info(path).metadata["amplan"]
    assert md["mission_start_ns"] == str(START_NS + 3_000_000_000)
    assert (md["mission_start_s"], md["lead_in_s"]) == ("3.0", "3.0")
    # summary.json keeps mission time: the segment table is the plan's own
    rows = json.loads(md["segments"])
    assert [r["t_start"] for r in rows] == [s.t_start for s in plan.segments]


def test_tail_holds_the_final_pose_and_samples_the_hold_to_its_end(tmp_path):
    """A plan whose last sample (7.00 s) is 20 ms before the end of its final hold (7.02 s):
    the tail samples the hold to its end and then holds for tail_s."""
    plan, path = _write(tmp_path, ExportOptions(lead_in_s=0.0, tail_s=0.0), hold_s=(1.0, 0.52))
    t_end = plan.segments[-1].t_end
    assert plan.t[-1] < t_end - 0.01
    rec = read_mcap(path)
    assert rec.t[-1] >= t_end - 1e-9 and rec.n_samples == plan.t.shape[0] + 1
    assert rec.phase[-1] == "tail"
    plan, path = _write(tmp_path, ExportOptions(lead_in_s=0.5, tail_s=2.0), "tail.mcap",
                        hold_s=(1.0, 0.52))
    rec = read_mcap(path)
    tail = rec.phase == "tail"
    assert rec.t[-1] == pytest.approx(7.05 + 2.0 - 0.05 + 0.05, abs=1e-9)   # ≥ 7.02 + 2 s
    assert rec.t[-1] >= t_end + 2.0 and float(rec.metadata["tail_s"]) == pytest.approx(
        rec.t[-1] - t_end)
    np.testing.assert_array_equal(rec.base_position[tail], np.tile(plan.kin.p[-1], (tail.sum(), 1)))
    np.testing.assert_array_equal(rec.base_velocity[tail], 0.0)
    np.testing.assert_array_equal(rec.joint_position[tail], np.tile(plan.kin.eta[-1],
                                                                    (tail.sum(), 1)))
    assert rec.thrust[tail].tolist() == [plan.inp.f_t[-1]] * int(tail.sum())   # hover thrust
    assert rec.px4_offboard["position"][tail].all()            # the heartbeat goes on
    assert (rec.phase == "lead_in").sum() == 10 and rec.t[0] == pytest.approx(-0.5)


def test_lead_in_and_tail_are_rounded_up_to_whole_periods(tmp_path):
    plan, path = _write(tmp_path, ExportOptions(lead_in_s=0.01, tail_s=0.0))
    rec = read_mcap(path)
    assert (rec.phase == "lead_in").sum() == 1 and rec.lead_in_s == 0.05
    assert rec.n_samples == plan.t.shape[0] + 1   # the synthetic plan ends at its mission end


def test_bad_export_options_are_rejected_before_writing(tmp_path):
    plan = synthetic_plan(CAMERA)
    for opts, pattern in ((ExportOptions(lead_in_s=float("nan")), r"options.lead_in_s"),
                          (ExportOptions(tail_s=4000.0), r"options.tail_s: expected a time in "
                                                         r"\[0, 3600\] s, found 4000.0"),
                          (ExportOptions(px4="v1.13"), r"options.px4: expected one of"),
                          (ExportOptions(px4_timestamp="boot"), r"options.px4_timestamp")):
        with pytest.raises(ExportError, match=pattern):
            write_mcap(plan, vehicle_model(CAMERA), tmp_path / "plan.mcap", options=opts)
    assert list(tmp_path.iterdir()) == []


def test_inspect_says_where_the_mission_starts(tmp_path):
    _, path = _write(tmp_path)
    r = subprocess.run([sys.executable, "-m", "amplan.export.cli", str(path)], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert ("the mission starts 3.000 s into the file and ends at 10.000 s (lead-in 3.000 s of "
            "hover at the start pose, tail 3.000 s of hold at the final pose)") in r.stdout
    assert "segments (mission time; file time = mission time + 3.000 s):" in r.stdout


# ------------------------------------------------------------------------ 2. PX4's timestamp

U64 = np.uint64


def px4_decode(ts: np.ndarray, offset_us: int, now_us: np.ndarray) -> np.ndarray:
    """PX4 uxrce_dds_client's deserializer (msg/templates/ucdr): 0 → now; else
    min(ts − time offset, now) in uint64 arithmetic."""
    ts = np.asarray(ts).astype(U64)
    shifted = ts - U64(offset_us % 2 ** 64)   # wraps like C's uint64_t
    return np.where(ts == 0, now_us, np.minimum(shifted, now_us))


def fresh(stamp_us: np.ndarray, now_us: np.ndarray, com_of_loss_t: float = 1.0) -> np.ndarray:
    """commander's offboard check: now < timestamp + COM_OF_LOSS_T."""
    return now_us < stamp_us + U64(int(com_of_loss_t * 1e6))


def _arrivals(rec, boot_s: float) -> np.ndarray:
    """PX4's clock (µs since boot) as each sample arrives when played from boot_s on."""
    return (U64(int(boot_s * 1e6)) + ((rec.stamp_ns - rec.stamp_ns[0]) // 1000).astype(U64))


@pytest.mark.parametrize("synct_offset_us", [0, 1_700_000_000_000_000 - 60_000_000])
def test_px4_accepts_every_heartbeat_of_the_file(tmp_path, synct_offset_us):
    """UXRCE_DDS_SYNCT=0 (offset 0) and time sync on (agent clock − PX4 clock): with timestamp 0
    every OffboardControlMode sample passes PX4's freshness check."""
    _, path = _write(tmp_path)
    rec = read_mcap(path)
    ocm = rec.px4_offboard["timestamp"]
    assert not ocm.any() and not rec.px4_timestamp_us.any()
    now = _arrivals(rec, 60.0)
    assert fresh(px4_decode(ocm, synct_offset_us, now), now).all()


def test_mission_time_stamps_fail_the_freshness_check_without_time_sync(tmp_path):
    """What the file held before (stamps since the start time in µs), with UXRCE_DDS_SYNCT=0 and
    a PX4 that booted a minute earlier: almost no heartbeat is fresh, offboard never engages.
    The 'stamp' option writes those stamps for a sender whose clock PX4 is synced to."""
    plan = synthetic_plan(CAMERA)
    path = write_mcap(plan, vehicle_model(CAMERA), tmp_path / "plan.mcap", start_time_ns=0,
                      options=ExportOptions(px4_timestamp="stamp"))
    rec = read_mcap(path)
    ocm = rec.px4_offboard["timestamp"]
    np.testing.assert_array_equal(ocm, rec.stamp_ns // 1000)
    now = _arrivals(rec, 60.0)
    ok = fresh(px4_decode(ocm, 0, now), now)
    assert ok.sum() <= 1, ok.sum()
    # a sender that stamps with its own clock (what px4_timestamp: stamp is for): time sync maps
    # it onto PX4's clock and every sample is fresh
    sender_now_us = (rec.stamp_ns // 1000).astype(U64)
    offset = int(sender_now_us[0]) - int(now[0])
    assert fresh(px4_decode(sender_now_us, offset, now), now).all()


# ------------------------------------------------------------------------ 3. PX4 releases

def _blob_id(data: bytes) -> str:
    return hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()


def test_shipped_message_texts_are_the_upstream_files():
    """msg/SOURCES.txt names the repository, branch, commit and git blob of every shipped .msg;
    each file's bytes hash to that blob."""
    rows = [line.split() for line in (MSG / "SOURCES.txt").read_text().splitlines()
            if line and not line.startswith("#")]
    assert len(rows) == 6 + 28
    for rel, repo, branch, commit, blob in rows:
        assert re.fullmatch(r"[0-9a-f]{40}", commit) and repo.count("/") == 1, rel
        assert _blob_id(MSG.joinpath(*rel.split("/")).read_bytes()) == blob, rel
    shipped = sorted(str(p.relative_to(Path(str(MSG)))) for p in Path(str(MSG)).rglob("*.msg"))
    assert shipped == sorted(r[0] for r in rows)


@pytest.mark.parametrize("px4, flags", [
    ("v1.14", ["position", "velocity", "acceleration", "attitude", "body_rate", "actuator"]),
    ("v1.15", ["position", "velocity", "acceleration", "attitude", "body_rate",
               "thrust_and_torque", "direct_actuator"]),
    ("v1.16", ["position", "velocity", "acceleration", "attitude", "body_rate",
               "thrust_and_torque", "direct_actuator"])])
def test_each_px4_layout_decodes_with_its_upstream_definition(tmp_path, px4, flags):
    from mcap.reader import make_reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    plan, path = _write(tmp_path, ExportOptions(px4=px4))
    release = "release-" + px4[1:]
    store = get_typestore(Stores.EMPTY)
    texts = {}
    for t in ("OffboardControlMode", "TrajectorySetpoint"):
        texts[t] = MSG.joinpath("px4_msgs", release, f"{t}.msg").read_text()
        store.register(get_types_from_msg(texts[t], f"px4_msgs/msg/{t}"))
    with open(path, "rb") as f:
        r = make_reader(f)
        schemas = {s.name: s.data.decode() for s in r.get_summary().schemas.values()}
        raw = {}
        for _, ch, m in r.iter_messages(topics=["/fmu/in/offboard_control_mode",
                                                "/fmu/in/trajectory_setpoint"]):
            raw.setdefault(ch.topic, []).append(m.data)
    for t in texts:   # the schema is the upstream text of that release, verbatim
        assert schemas[f"px4_msgs/msg/{t}"] == texts[t]
    ocm = [store.deserialize_cdr(d, "px4_msgs/msg/OffboardControlMode")
           for d in raw["/fmu/in/offboard_control_mode"]]
    assert [f.name for f in dataclasses.fields(ocm[0]) if f.name not in ("timestamp",)
            and not f.name.isupper() and not f.name.startswith("__")] == flags
    assert all((m.position, m.velocity, m.acceleration) == (True, True, True) and not any(
        getattr(m, f) for f in flags[3:]) for m in ocm)
    assert {len(d) for d in raw["/fmu/in/offboard_control_mode"]} == {4 + 8 + len(flags)}
    sp = [store.deserialize_cdr(d, "px4_msgs/msg/TrajectorySetpoint")
          for d in raw["/fmu/in/trajectory_setpoint"]]
    np.testing.assert_array_equal(sp[-1].position, np.float32(ros.enu_to_ned(plan.kin.p[-1])))
    md = mcap_info(path).metadata["amplan"]
    assert md["px4_version"] == px4 and md["px4_msgs"].startswith(f"PX4/px4_msgs release/{px4[1:]}")
    assert "v1.14" in md["px4_supported"] and "not v1.13" in md["px4_supported"]
    assert read_mcap(path).px4_offboard.keys() >= set(flags)


# ------------------------------------------------------------------------ 4. rosbag2 on Jazzy

def _jazzy_qos(node: dict) -> tuple:
    """rosbag2_storage qos.cpp convert<rclcpp::QoS>::decode: an integer history means the
    version ≤ 8 form (integer enums), else rmw's enum names."""
    names = {"history": {1: "keep_last", 2: "keep_all", 3: "unknown"},
             "reliability": {1: "reliable", 2: "best_effort"},
             "durability": {1: "transient_local", 2: "volatile"},
             "liveliness": {1: "automatic", 3: "manual_by_topic"}}
    as_int = isinstance(node["history"], int)
    return tuple(names[k][node[k]] if as_int else node[k] for k in names) + (
        node["depth"], node["deadline"], node["lifespan"], node["liveliness_lease_duration"],
        node["avoid_ros_namespace_conventions"])


def test_rosbag2_record_is_what_the_jazzy_mcap_plugin_writes(tmp_path):
    from mcap.reader import make_reader

    _, path = _write(tmp_path)
    with open(path, "rb") as f:
        r = make_reader(f)
        summary = r.get_summary()
        records = [m for m in r.iter_metadata() if m.name == "rosbag2"]
    assert len(records) == 1 and list(records[0].metadata) == ["serialized_metadata"]
    bag = yaml.safe_load(records[0].metadata["serialized_metadata"])
    # the keys convert<BagMetadata>::decode reads for version 9, in encode's order
    assert list(bag) == ["version", "storage_identifier", "duration", "starting_time",
                         "message_count", "topics_with_message_count", "compression_format",
                         "compression_mode", "relative_file_paths", "files", "custom_data",
                         "ros_distro"]
    st = summary.statistics
    assert (bag["version"], bag["storage_identifier"], bag["ros_distro"]) == (9, "mcap", "jazzy")
    assert bag["starting_time"] == {"nanoseconds_since_epoch": st.message_start_time}
    assert bag["duration"] == {"nanoseconds": st.message_end_time - st.message_start_time}
    assert bag["message_count"] == st.message_count
    assert bag["relative_file_paths"] == ["plan.mcap"] and bag["files"][0]["message_count"] == \
        st.message_count and bag["compression_format"] == "" and bag["custom_data"] is None
    channels = {c.topic: c for c in summary.channels.values()}
    topics = bag["topics_with_message_count"]
    assert [t["topic_metadata"]["name"] for t in topics] == list(channels)
    for t in topics:
        tm = t["topic_metadata"]
        ch = channels[tm["name"]]
        assert tm["type"] == summary.schemas[ch.schema_id].name
        assert tm["serialization_format"] == "cdr" and tm["type_description_hash"] == ""
        assert t["message_count"] == st.channel_message_counts[ch.id]
        # the channel's integer form (Humble) and the record's names (Jazzy): the same profile
        channel_qos = yaml.safe_load(ch.metadata["offered_qos_profiles"])
        assert [_jazzy_qos(q) for q in channel_qos] == [_jazzy_qos(q)
                                                        for q in tm["offered_qos_profiles"]]


def test_schema_texts_are_rosbag2s_full_texts_of_the_upstream_jazzy_files(tmp_path):
    """Main file, then each dependency once, depth-first in sorted order (rosbag2_cpp's
    LocalMessageDefinitionSource); comments and defaults intact."""
    from mcap.reader import make_reader

    _, path = _write(tmp_path)
    with open(path, "rb") as f:
        schemas = {s.name: s.data.decode() for s in make_reader(f).get_summary().schemas.values()}
    sep = "\n" + "=" * 80 + "\nMSG: "

    def upstream(name: str) -> str:
        pkg, _, typ = name.replace("/msg/", "/").partition("/")
        folder = ("px4_msgs", "release-1.16") if pkg == "px4_msgs" else ("ros2-jazzy", pkg)
        return MSG.joinpath(*folder, f"{typ}.msg").read_text()

    for name, text in schemas.items():
        blocks = text.split(sep)
        assert blocks[0] == upstream(name), name
        deps = []
        for b in blocks[1:]:
            dep, body = b.split("\n", 1)
            assert body == upstream(dep), (name, dep)
            deps.append(dep)
        assert len(deps) == len(set(deps)), name
    pose = schemas["geometry_msgs/msg/PoseStamped"]
    assert [b.split("\n", 1)[0] for b in pose.split(sep)[1:]] == \
        ["geometry_msgs/Pose", "geometry_msgs/Point", "geometry_msgs/Quaternion",
         "std_msgs/Header", "builtin_interfaces/Time"]
    assert "float64 w 1\n" in pose and "# A representation of pose in free space" in pose
    assert "int32 ARROW_STRIP=12" in schemas["visualization_msgs/msg/MarkerArray"]   # Jazzy's


# ------------------------------------------------------------------------ 5. the arm in Foxglove

@pytest.mark.parametrize("vehicle", ["am4dof_camera", "am3dof_gripper", "quad_1dof",
                                     "quad_boom"])
def test_every_link_has_a_visual_and_a_collision(vehicle):
    """urdfdom (the ROS URDF parser, through Pinocchio) reads the URDF; every link, the base
    and the tool have at least one visual and one collision geometry."""
    import pinocchio as pin

    from amplan.vehicle.loader import load_vehicle
    from amplan.vehicle.urdf import vehicle_urdf

    urdf = vehicle_urdf(load_vehicle(ROOT / "plants" / f"{vehicle}.yaml"))
    model = pin.buildModelFromXML(urdf)
    links = {f.name for f in model.frames if f.type == pin.FrameType.BODY}
    assert {"base_link", "tool"} <= links
    for kind in (pin.GeometryType.VISUAL, pin.GeometryType.COLLISION):
        geom = pin.buildGeomFromUrdfString(model, urdf, kind)
        drawn = {model.frames[g.parentFrame].name for g in geom.geometryObjects}
        assert drawn == links, (kind, links - drawn)
    # and urdfdom's own checker (cmeel-urdfdom, pinned, ships it beside Pinocchio's libraries)
    prefix = Path(pin.__file__).parents[4]
    r = subprocess.run([str(prefix / "bin" / "check_urdf"), "/dev/stdin"], input=urdf,
                       capture_output=True, text=True, timeout=60,
                       env={"LD_LIBRARY_PATH": str(prefix / "lib")})
    assert r.returncode == 0 and "Successfully Parsed XML" in r.stdout, r.stdout + r.stderr


def test_vehicle_size_fields_shape_the_geometry(tmp_path):
    import pinocchio as pin

    from amplan.vehicle.loader import load_vehicle
    from amplan.vehicle.urdf import vehicle_urdf

    text = (ROOT / CAMERA).read_text()
    for old, new in (("size: [0.22, 0.22, 0.14]", "size: [0.3, 0.2, 0.1]"),
                     ("link: {name: forearm, radius: 0.03,", "link: {name: forearm, radius: 0.03,"),
                     ("size: [0.025, 0.09, 0.025]", "size: [0.03, 0.12, 0.03]"),
                     ("prop_radius: 0.16", "prop_radius: 0.16")):
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    (tmp_path / "v.yaml").write_text(text)
    urdf = vehicle_urdf(load_vehicle(tmp_path / "v.yaml"))
    model = pin.buildModelFromXML(urdf)
    geom = pin.buildGeomFromUrdfString(model, urdf, pin.GeometryType.VISUAL)
    by_frame: dict = {}
    for g in geom.geometryObjects:
        by_frame.setdefault(model.frames[g.parentFrame].name, []).append(g.geometry)
    boxes = [np.asarray(s.halfSide) * 2 for s in by_frame["base_link"] if hasattr(s, "halfSide")]
    np.testing.assert_allclose(boxes[0], [0.3, 0.2, 0.1])
    assert max(s.radius for s in by_frame["base_link"] if type(s).__name__ == "Cylinder") == 0.16
    tube = [s for s in by_frame["forearm"] if type(s).__name__ == "Cylinder"][0]
    assert tube.radius == 0.03 and tube.halfLength * 2 == pytest.approx(0.15)  # to the wrist
    np.testing.assert_allclose(np.asarray(by_frame["tool"][0].halfSide) * 2, [0.03, 0.12, 0.03])
    (tmp_path / "bad.yaml").write_text(text.replace("radius: 0.03", "radius: -1"))
    with pytest.raises(VehicleError, match=r"arm.joints\[1\].link.radius: expected a number > 0"):
        load_vehicle(tmp_path / "bad.yaml")


def test_the_readme_picture_is_rendered_from_the_urdf(tmp_path):
    """report.urdf_view draws exactly the URDF's visual geometry, headless."""
    from amplan.report.urdf_view import placed_faces, render
    from amplan.vehicle.loader import load_vehicle
    from amplan.vehicle.urdf import vehicle_urdf

    desc = load_vehicle(ROOT / CAMERA)
    urdf = vehicle_urdf(desc)
    n_visuals = urdf.count("<visual ")
    faces = placed_faces(urdf, {"shoulder_pitch": 0.5})
    colors = {c for _, c in faces}
    assert len(colors) == 5 and len(faces) > 6 * n_visuals   # every visual drawn
    png = render(urdf, {"shoulder_pitch": 0.5}, tmp_path / "v.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and (ROOT / "docs" /
                                                             "robot_description.png").exists()


def test_the_picture_reads_no_uninitialized_memory(tmp_path, monkeypatch):
    """The flaky failure of the test above ("Axis limits cannot be NaN or Inf", overflow
    warnings, only in full-suite runs): matplotlib 3.11 pads polygons of different vertex counts
    (box faces 4, cylinder caps 24) into an `np.empty` array and autoscales and projects the
    padding (matplotlib issue #32272). Uninitialized memory is made deterministic here: every
    float array `np.empty` returns is filled with 1e308 while the picture is drawn, with
    overflow an error. Before the fix this raised FloatingPointError in the projection. The
    padding is masked, so the picture (depth sort included) is the one matplotlib draws for the
    ragged list with its padding initialized (NaN), pixel for pixel."""
    from amplan.report.urdf_view import placed_faces, render, uniform_polygons
    from amplan.vehicle.loader import load_vehicle
    from amplan.vehicle.urdf import vehicle_urdf

    urdf = vehicle_urdf(load_vehicle(ROOT / CAMERA))
    faces = [f for f, _ in placed_faces(urdf, {"shoulder_pitch": 0.5})]
    assert len({len(f) for f in faces}) > 1           # ragged: the case that needs padding
    drawn = uniform_polygons(faces)                   # each polygon, its padding masked
    assert np.isfinite(drawn.data).all()
    for f, d, m in zip(faces, drawn.data, drawn.mask):
        assert np.array_equal(d[:len(f)], f) and not m[:len(f)].any() and m[len(f):].all()
    empty = np.empty

    def poisoned(*args, **kwargs):
        out = empty(*args, **kwargs)
        if out.dtype.kind == "f":
            out.fill(1e308)
        return out

    monkeypatch.setattr(np, "empty", poisoned)
    with np.errstate(over="raise", invalid="raise"):
        png = render(urdf, {"shoulder_pitch": 0.5}, tmp_path / "v.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    # the reference: matplotlib given the ragged list, its padding NaN instead of uninitialized
    import amplan.report.urdf_view as view
    import matplotlib.image as mpimg

    def nan_filled(*args, **kwargs):
        out = empty(*args, **kwargs)
        if out.dtype.kind == "f":
            out.fill(np.nan)
        return out

    monkeypatch.setattr(np, "empty", nan_filled)
    monkeypatch.setattr(view, "uniform_polygons", lambda polygons: polygons)
    with np.errstate(all="ignore"):
        ref = render(urdf, {"shoulder_pitch": 0.5}, tmp_path / "ref.png")
    monkeypatch.setattr(np, "empty", empty)
    assert np.array_equal(mpimg.imread(png), mpimg.imread(ref))


# ------------------------------------------------------------------------ the options

def test_mission_export_section(tmp_path):
    from amplan.mission import load_missions

    base = (ROOT / "tasks" / "case1_boom.yaml").read_text().replace(
        "plant: ../plants/", f"plant: {ROOT}/plants/")
    (tmp_path / "m.yaml").write_text(base + "export: {lead_in_s: 5, tail_s: 0, px4: v1.14, "
                                            "px4_timestamp: stamp}\n")
    m = load_missions(tmp_path / "m.yaml")[0]
    assert m.export == ExportOptions(5.0, 0.0, "v1.14", "stamp")
    (tmp_path / "bad.yaml").write_text(base + "export: {lead_in_s: -1, px4: 1.14, tail: 2}\n")
    with pytest.raises(MissionError) as e:
        load_missions(tmp_path / "bad.yaml")
    msg = str(e.value)
    assert re.search(r"bad.yaml:\d+: export.lead_in_s: expected a number in \[0, 3600\], "
                     r"found -1", msg), msg
    assert "export.px4: expected one of ['v1.14', 'v1.15', 'v1.16']" in msg
    assert "export.tail" in msg


def test_cli_options_override_the_mission_and_start_time_now(tmp_path):
    import time

    before = time.time_ns()
    r = subprocess.run([sys.executable, "-m", "amplan.cli", "plan", "tasks/case1_boom.yaml",
                        "-o", str(tmp_path), "--no-verify", "--no-plots", "--no-toppra",
                        "--lead-in", "1.5", "--tail", "0", "--px4", "v1.14",
                        "--start-time", "now"], cwd=ROOT, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    md = mcap_info(next(tmp_path.glob("*/plan.mcap"))).metadata["amplan"]
    assert (md["lead_in_s"], md["px4_version"]) == ("1.5", "v1.14")
    assert before <= int(md["start_time_ns"]) <= time.time_ns()
    for bad, what in ((["--start-time", "soon"], "--start-time: expected 'now' or an integer"),
                      (["--start-time", "-5"], "--start-time: expected an integer in [0, "),
                      (["--lead-in", "nan"], "--lead-in: expected a time in [0, 3600] s")):
        r = subprocess.run([sys.executable, "-m", "amplan.cli", "plan", "tasks/case1_boom.yaml",
                            "-o", str(tmp_path / "x"), *bad], cwd=ROOT, capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 2 and what in r.stderr and "Traceback" not in r.stderr
        assert not (tmp_path / "x").exists()
