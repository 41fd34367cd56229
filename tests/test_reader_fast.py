"""read_mcap's fast paths (struct/numpy record scan, bulk CDR decoding) against the reference.

The reference is the reader as it was: the mcap library's StreamReader scan and mcap-ros2-support
decoding one message at a time (`reader._read_generic`). On real plan files, of every shipped
mission and of the synthetic export plans, the fast reader must give the same PlanRecording to
the bit, having read every topic in bulk; on files rewritten with mcap's own writer so that one
topic no longer has a single layout (or is wrong), it must fall back for that topic only and still
agree with the reference, errors included.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from amplan.errors import ExportError
from amplan.export import read_mcap, reader, write_mcap
from synthetic_plan import synthetic_plan, vehicle_model

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = sorted(p.stem for p in (ROOT / "tasks").glob("*.yaml"))
SYNTHETIC = {"synthetic_camera": ("plants/am4dof_camera.yaml", True),
             "synthetic_gripper": ("plants/am3dof_gripper.yaml", True),
             "synthetic_kinematic": ("plants/am4dof_camera.yaml", False)}
START_NS = 1_700_000_000_123_456_789
BASE_POSE, JOINTS, TWIST, TOOL = ("/amplan/base_pose", "/amplan/joint_setpoint",
                                  "/amplan/base_twist", "/amplan/tool_pose")


@pytest.fixture(scope="module")
def plans(tmp_path_factory) -> dict[str, Path]:
    """name → plan.mcap, for every shipped mission (planned here) and the synthetic plans."""
    from amplan.mission import load_missions
    from amplan.plan.planner import plan_mission
    from amplan.vehicle.model import VehicleModel

    d = tmp_path_factory.mktemp("plans")
    out = {}
    for name in MISSIONS:
        m = load_missions(ROOT / "tasks" / f"{name}.yaml")[0]
        res = plan_mission(m)
        assert res.status == "ok", (name, res.status)
        out[name] = write_mcap(res.plan, VehicleModel(m.vehicle), d / f"{name}.mcap",
                               start_time_ns=START_NS, mission=m)
    for name, (vehicle, ff) in SYNTHETIC.items():
        out[name] = write_mcap(synthetic_plan(vehicle, feedforward=ff), vehicle_model(vehicle),
                               d / f"{name}.mcap", start_time_ns=START_NS)
    return out


def assert_same_recording(a, b) -> None:
    """Every field equal; arrays with the same dtype, shape and bytes (objects by value)."""
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        _assert_same(f.name, x, y)


def _assert_same(name: str, x, y) -> None:
    class f:   # noqa: N801 – the messages below name the field
        pass
    f.name = name
    if True:
        if name == "info":
            assert vars(x) == vars(y)
        elif isinstance(x, dict) and any(isinstance(v, np.ndarray) for v in x.values()):
            assert isinstance(y, dict) and list(x) == list(y), name
            for k in x:
                _assert_same(f"{name}.{k}", x[k], y[k])
        elif isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            assert isinstance(x, np.ndarray) and isinstance(y, np.ndarray), f.name
            assert (x.dtype, x.shape) == (y.dtype, y.shape), f.name
            # the same bytes (NaN is data: the PX4 jerk is NaN, not controlled)
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), f.name
            if x.dtype == object:
                assert x.tolist() == y.tolist(), f.name
            else:
                assert x.tobytes() == y.tobytes(), f.name
            assert x.flags.c_contiguous and x.flags.writeable, f.name
        else:
            assert x == y, f.name


def read_traced(path: Path):
    trace: dict[str, str] = {}
    return reader._read_bulk(Path(path), trace), trace


# ---------------------------------------------------------------------------------- real files

@pytest.mark.parametrize("name", MISSIONS + list(SYNTHETIC))
def test_bulk_reader_equals_the_generic_decoder(plans, name):
    rec, trace = read_traced(plans[name])
    ref = reader._read_generic(plans[name])
    assert_same_recording(rec, ref)
    # every decoded topic was read in bulk (no silent fallback on amplan's own files)
    assert set(trace.values()) == {"bulk"}, trace
    expected = {*reader._PER_SAMPLE, "/robot_description", "/amplan/markers"} - {"/tf"}
    if ref.has_feedforward:
        expected |= set(reader._FEEDFORWARD)
    assert set(trace) == expected
    assert read_mcap(plans[name]).n_samples == ref.n_samples


def test_recordings_carry_what_the_missions_need(plans):
    """The comparison above is not vacuous: real joints, gripper commands, feedforward."""
    recon = read_mcap(plans["recon_4dof"])
    assert recon.joint_position.shape == (recon.n_samples, 4) and recon.has_feedforward
    assert recon.rotor_thrust.shape[1] == 4 and recon.marker_count > 0 and recon.urdf
    pick = read_mcap(plans["pick_place_3dof"])
    assert set(pick.gripper) >= {"open", "closed"}
    boom = read_mcap(plans["case1_boom"])
    assert boom.joint_position.shape == (boom.n_samples, 0) and boom.joint_names == ()
    kin = read_mcap(plans["synthetic_kinematic"])
    assert kin.joint_effort is None and kin.rotor_thrust is None


@pytest.mark.parametrize("name", ["recon_4dof", "pick_place_3dof", "synthetic_kinematic"])
def test_fast_scan_equals_the_library_scan(plans, name):
    path = plans[name]
    reader._scan_fast(path.read_bytes())   # takes these files (raises where it would defer)
    fast, fast_info = reader._scan(path)
    ref, ref_info = reader._scan(path, fast=False)
    assert vars(fast_info) == vars(ref_info)
    assert fast.header == ref.header and fast.statistics == ref.statistics
    assert fast.schemas == ref.schemas and fast.channels == ref.channels
    assert list(fast.channels) == list(ref.channels)
    assert fast.metadata == ref.metadata and fast.attachments == ref.attachments
    assert (fast.chunk_count, fast.compressions) == (ref.chunk_count, ref.compressions)
    assert fast.chunk_count >= 1 and fast.compressions == {""}
    assert sorted(fast.messages) == sorted(ref.messages)
    for cid, ms in fast.messages.items():
        r = ref.messages[cid]
        for a in ("log_time", "publish_time", "sequence", "size"):
            assert np.array_equal(getattr(ms, a), getattr(r, a)), (cid, a)
        assert ms.records() == r.records(), cid


def test_bulk_layout_of_nested_sequences_matches_mcap_ros2(plans):
    """/tf (TFMessage: a sequence of stamped transforms with strings), which read_mcap does not
    decode, as columns vs mcap-ros2-support's objects."""
    from mcap_ros2.decoder import DecoderFactory

    s, _ = reader._scan(plans["recon_4dof"])
    cid = next(c for c, ch in s.channels.items() if ch.topic == "/tf")
    table = reader._bulk(s, cid)
    ch = s.channels[cid]
    dec = DecoderFactory().decoder_for(ch.message_encoding, s.schemas[ch.schema_id])
    msgs = [dec(d) for _, _, d in sorted(s.messages[cid].records(), key=lambda r: r[:2])]
    n = table.lay.seqlen["transforms"]
    assert n == len(msgs[0].transforms) >= 2 and table.n == len(msgs)
    for i in range(n):
        p = f"transforms[{i}]"
        tf = [m.transforms[i] for m in msgs]
        assert table.strings(f"{p}.child_frame_id") == [t.child_frame_id for t in tf]
        assert table.strings(f"{p}.header.frame_id") == [t.header.frame_id for t in tf]
        assert table.stamp_ns(f"{p}.header").tolist() == [reader._stamp(t.header) for t in tf]
        assert table.vec(f"{p}.transform.translation").tolist() == \
            [reader._xyz(t.transform.translation) for t in tf]
        assert table.quat(f"{p}.transform.rotation").tolist() == \
            [reader._xyz(t.transform.rotation) + [t.transform.rotation.w] for t in tf]


# ---------------------------------------------------------------------------------- crafted files

def rewrite(src: Path, dst: Path, edit=None, compression: str = "none") -> Path:
    """Copy src to dst with mcap's writer (schemas, channels, messages in file order, metadata,
    attachments); edit(topic, index on the topic, payload) → new payload, or None to drop."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    with open(src, "rb") as f:
        r = make_reader(f)
        header, summary = r.get_header(), r.get_summary()
        msgs = list(r.iter_messages(log_time_order=False))
        metadata = list(r.iter_metadata())
        attachments = list(r.iter_attachments())
    with open(dst, "wb") as f:
        w = Writer(f, chunk_size=768 * 1024, compression=CompressionType[compression.upper()],
                   enable_crcs=True, enable_data_crcs=True)
        w.start(profile=header.profile, library=header.library)
        schema_ids = {sid: w.register_schema(s.name, s.encoding, s.data)
                      for sid, s in sorted(summary.schemas.items())}
        channel_ids = {cid: w.register_channel(c.topic, c.message_encoding,
                                               schema_ids[c.schema_id], c.metadata)
                       for cid, c in sorted(summary.channels.items())}
        for a in attachments:
            w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        for m in metadata:
            w.add_metadata(m.name, m.metadata)
        seen: dict[str, int] = {}
        for _, ch, m in msgs:
            i = seen[ch.topic] = seen.get(ch.topic, -1) + 1
            data = edit(ch.topic, i, m.data) if edit is not None else m.data
            if data is not None:
                w.add_message(channel_ids[ch.id], m.log_time, data, m.publish_time, m.sequence)
        w.finish()
    return dst


def without_path(rec) -> dict:
    return {f.name: getattr(rec, f.name) for f in dataclasses.fields(rec)
            if f.name not in ("path", "info")}


def assert_same_plan(a, b) -> None:
    """Equal recordings apart from the file they were read from."""
    for k, x in without_path(a).items():
        y = getattr(b, k)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), k
        elif isinstance(x, dict) and any(isinstance(v, np.ndarray) for v in x.values()):
            assert list(x) == list(y) and all(np.array_equal(x[j], y[j]) for j in x), k
        else:
            assert x == y, k


def test_rewritten_copy_reads_in_bulk(plans, tmp_path):
    copy = rewrite(plans["pick_place_3dof"], tmp_path / "copy.mcap")
    rec, trace = read_traced(copy)
    assert set(trace.values()) == {"bulk"}
    assert_same_recording(rec, reader._read_generic(copy))
    assert_same_plan(rec, read_mcap(plans["pick_place_3dof"]))


@pytest.mark.parametrize("topic", [BASE_POSE, JOINTS, "/fmu/in/trajectory_setpoint",
                                   "/amplan/rotor_thrust", "/fmu/in/offboard_control_mode"])
def test_one_message_of_another_length_falls_back_for_that_topic(plans, tmp_path, topic):
    """Trailing bytes after a message (the CDR decoder ignores them) change its length only:
    that topic is decoded message by message, the others still in bulk, same recording."""
    src = plans["recon_4dof"]
    bad = rewrite(src, tmp_path / "longer.mcap",
                  lambda t, i, d: d + b"\0" * 8 if (t, i) == (topic, 10) else d)
    rec, trace = read_traced(bad)
    assert trace.pop(topic) == "decoder"
    assert set(trace.values()) == {"bulk"}
    assert_same_recording(rec, reader._read_generic(bad))
    assert_same_plan(rec, read_mcap(src))


def test_one_longer_frame_id_falls_back_and_fails_like_the_reference(plans, tmp_path):
    """A JointState whose frame_id is one byte longer: same message length (the byte comes out
    of the alignment padding before the name count) but another string length prefix, so not
    the bulk layout: fallback, and the reference's error message."""
    def edit(topic, i, d):
        if (topic, i) == (JOINTS, 7):
            assert d[12:28] == b"\x0a\0\0\0base_link\0\0\0"
            return d[:12] + b"\x0b\0\0\0base_linkX\0\0" + d[28:]
        return d

    bad = rewrite(plans["recon_4dof"], tmp_path / "frame.mcap", edit)
    with pytest.raises(ExportError) as ref:
        reader._read_generic(bad)
    with pytest.raises(ExportError) as fast:
        read_mcap(bad)
    assert str(fast.value) == str(ref.value)
    assert "/amplan/joint_setpoint message 7 (t = -2.650 s) has header ('base_linkX'" \
        in str(fast.value)


@pytest.mark.parametrize("case", ["frame", "stamp", "dropped", "json"])
def test_wrong_messages_of_the_same_length_fail_like_the_reference(plans, tmp_path, case):
    """Same layout, wrong content: the bulk checks send the topic to the reference decoder,
    which raises the reference error."""
    def edit(topic, i, d):
        if case == "frame" and (topic, i) == (TWIST, 3):
            return d.replace(b"world\0", b"worle\0", 1)
        if case == "stamp" and (topic, i) == (TOOL, 5):
            return d[:8] + (int.from_bytes(d[8:12], "little") + 1).to_bytes(4, "little") + d[12:]
        if case == "dropped" and (topic, i) == (TOOL, 5):
            return None
        if case == "json" and (topic, i) == ("/amplan/segment", 2):
            return d.replace(b'"index"', b"'index'", 1)
        return d

    bad = rewrite(plans["recon_4dof"], tmp_path / f"{case}.mcap", edit)
    with pytest.raises(ExportError) as ref:
        reader._read_generic(bad)
    with pytest.raises(ExportError) as fast:
        read_mcap(bad)
    assert str(fast.value) == str(ref.value)
    assert "inconsistent plan file" in str(fast.value) or "is not JSON" in str(fast.value)


def test_compressed_chunks_go_through_the_library_scan(plans, tmp_path):
    """The fast scan reads uncompressed chunks only (what write_mcap writes); zstd chunks are
    left to the library, and the messages are still decoded in bulk."""
    pytest.importorskip("zstandard")
    z = rewrite(plans["case2_tilt"], tmp_path / "zstd.mcap", compression="zstd")
    with pytest.raises(reader._Fallback, match="compressed"):
        reader._scan_fast(z.read_bytes())
    rec, trace = read_traced(z)
    assert rec.info.compressions == ("zstd",) and set(trace.values()) == {"bulk"}
    assert_same_recording(rec, reader._read_generic(z))
    assert_same_plan(rec, read_mcap(plans["case2_tilt"]))


@pytest.mark.parametrize("where", ["chunk", "summary"])
def test_corruption_is_reported_by_the_library_scan(plans, tmp_path, where):
    """A flipped byte makes the fast scan defer to the library, whose error is the one raised."""
    data = bytearray(plans["case1_boom"].read_bytes())
    off = len(data) // 3 if where == "chunk" else len(data) - 200
    data[off] ^= 0x40
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(Exception):
        reader._scan_fast(bytes(data))
    with pytest.raises(ExportError) as ref:
        reader._read_generic(bad)
    with pytest.raises(ExportError) as fast:
        read_mcap(bad)
    assert str(fast.value) == str(ref.value) and "corrupted MCAP file" in str(fast.value)
