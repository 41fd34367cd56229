"""verify flies what PX4 is sent (issue 14 item 3): the PX4 setpoints decoded from plan.mcap,
checked against the plan's /amplan/* copies; a clear failure (exit 1, topic, field, time) on any
non-finite value, disagreement or missing sample.

Files are tampered with the mcap library (tests/test_reader_fast.rewrite) and the messages
re-serialized with rosbags from the schema text stored in the file, not amplan's own types.
"""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from amplan.export import InconsistentPlanError, read_mcap, ros
from amplan.rotations import quat_to_matrix
from amplan.verify.run import run_verify
from amplan.verify.setpoints import SetpointError, flown_setpoints

from conftest import ROOT, plan_to_mcap, short_move_mission
from test_reader_fast import rewrite

SP = "/fmu/in/trajectory_setpoint"


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory):
    return plan_to_mcap(tmp_path_factory.mktemp("setpoints"), "plan",
                        short_move_mission("setpoints", 0.5))


def _file_types(path, topic: str):
    """A rosbags typestore of the file's own schema for `topic`, and the type name."""
    from mcap.reader import make_reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    ch = next(c for c in summary.channels.values() if c.topic == topic)
    schema = summary.schemas[ch.schema_id]
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(schema.data.decode(), schema.name))
    return store, schema.name


def _edit_setpoints(src, dst, change):
    """Copy src to dst with change(i, msg) applied to every TrajectorySetpoint message."""
    store, name = _file_types(src, SP)

    def edit(topic, i, data):
        if topic != SP:
            return data
        msg = store.deserialize_cdr(data, name)
        change(i, msg)
        return bytes(store.serialize_cdr(msg, name))

    return rewrite(src, dst, edit)


def _verify_cli(path, tmp_path):
    return subprocess.run([sys.executable, "-m", "amplan.cli", "verify", str(path), "-o",
                           str(tmp_path / "v.json")], capture_output=True, text=True, cwd=ROOT,
                          timeout=600)


def test_flown_setpoints_are_the_px4_ones_in_enu(plan_file):
    _, path = plan_file
    rec = read_mcap(path)
    sp = flown_setpoints(rec)
    f32 = np.float32
    # the reverse of the export's ENU→NED: (x, y, z)_enu = (y, x, −z)_ned, ψ = π/2 − yaw_ned
    np.testing.assert_array_equal(sp.position, np.stack(
        [rec.px4_position[:, 1], rec.px4_position[:, 0], -rec.px4_position[:, 2]], 1).astype(float))
    np.testing.assert_allclose(sp.position, rec.base_position, rtol=2.0 ** -24, atol=1e-12)
    np.testing.assert_allclose(sp.velocity, rec.base_velocity, rtol=2.0 ** -24, atol=1e-12)
    R = quat_to_matrix(rec.base_quat)
    psi = np.arctan2(R[:, 1, 0], R[:, 0, 0])
    assert np.abs(ros.wrap_pi(sp.yaw - psi)).max() <= 2.0 ** -24 * np.pi + 1e-12
    assert sp.position.dtype == np.float64 and rec.px4_position.dtype == f32
    assert SP in sp.flown and "/amplan/joint_setpoint" in sp.flown


def test_nan_trajectory_setpoint_fails_verify(plan_file, tmp_path):
    """Every float of /fmu/in/trajectory_setpoint set to NaN: before, verify followed the
    /amplan/* copies and passed with the same RMS."""
    _, path = plan_file

    def nan(i, msg):
        for f in ("position", "velocity", "acceleration", "jerk"):
            setattr(msg, f, np.full(3, np.nan, dtype=np.float32))
        msg.yaw = msg.yawspeed = float("nan")

    bad = _edit_setpoints(path, tmp_path / "nan.mcap", nan)
    r = _verify_cli(bad, tmp_path)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "v.json").exists()
    assert f"{SP}.position[0]: nan at t = -3.000 s (sample 0, phase lead_in)" in r.stderr
    n = read_mcap(bad).n_samples
    for field in ("velocity", "acceleration", "yaw", "yawspeed"):
        assert f"{SP}.{field}" in r.stderr and f"{n} of {n} samples not finite" in r.stderr
    # a NaN jerk is "not controlled" (what amplan writes); a partly NaN one is not
    assert f"{SP}.jerk" not in r.stderr


def test_a_partly_nan_jerk_fails_verify(plan_file, tmp_path):
    _, path = plan_file

    def half(i, msg):
        msg.jerk = np.array([np.nan, 0.0, 0.0], dtype=np.float32)

    r = _verify_cli(_edit_setpoints(path, tmp_path / "jerk.mcap", half), tmp_path)
    assert r.returncode == 1 and f"{SP}.jerk[0]: nan at t = -3.000 s" in r.stderr, r.stderr


def test_one_perturbed_setpoint_is_a_mismatch(plan_file, tmp_path):
    _, path = plan_file
    rec = read_mcap(path)
    k = int(np.flatnonzero(rec.moving)[5])

    def shift(i, msg):
        if i == k:
            msg.position = msg.position + np.float32([0.01, 0, 0])   # 1 cm north

    bad = _edit_setpoints(path, tmp_path / "moved.mcap", shift)
    with pytest.raises(SetpointError) as e:
        run_verify(bad, None)
    msg = str(e.value)
    assert f"{SP}.position[0] = " in msg and "/amplan/base_pose.pose.position (in NED)[0]" in msg
    assert f"at t = {rec.t[k]:.3f} s (sample {k}, phase move); 1 samples differ" in msg
    assert len(e.value.problems) == 1 and e.value.exit_code == 1
    r = _verify_cli(bad, tmp_path)
    assert r.returncode == 1 and "position[0]" in r.stderr and "Traceback" not in r.stderr


def test_a_velocity_beyond_float32_rounding_is_a_mismatch(plan_file, tmp_path):
    """1 mm/s where the plan hovers: far beyond float32's rounding of 0 (exact), so the PX4
    velocity disagrees with /amplan/base_twist."""
    _, path = plan_file

    def bump(i, msg):
        if i == 3:
            msg.velocity = np.float32([0, 0.001, 0])   # the copy says 0 (lead-in at rest)

    bad = _edit_setpoints(path, tmp_path / "vel.mcap", bump)
    with pytest.raises(SetpointError, match=r"velocity\[1\] = 0.001.* at t = -2.850 s"):
        run_verify(bad, None)


def test_missing_heartbeat_sample_names_topic_and_time(plan_file, tmp_path):
    _, path = plan_file
    rec = read_mcap(path)
    k = rec.n_samples // 2
    bad = rewrite(path, tmp_path / "gap.mcap",
                  lambda topic, i, d: None if (topic, i) == (ros.OFFBOARD_CONTROL_MODE, k) else d)
    with pytest.raises(InconsistentPlanError) as e:
        run_verify(bad, None)
    assert f"{ros.OFFBOARD_CONTROL_MODE} has no message at t = {rec.t[k]:.3f} s" in str(e.value)
    r = _verify_cli(bad, tmp_path)
    assert r.returncode == 1 and "has no message at t = " in r.stderr


def test_a_heartbeat_that_stops_position_control_fails(plan_file, tmp_path):
    _, path = plan_file
    store, name = _file_types(path, ros.OFFBOARD_CONTROL_MODE)

    def edit(topic, i, data):
        if topic != ros.OFFBOARD_CONTROL_MODE or i != 7:
            return data
        msg = store.deserialize_cdr(data, name)
        msg.position = False
        return bytes(store.serialize_cdr(msg, name))

    bad = rewrite(path, tmp_path / "flags.mcap", edit)
    with pytest.raises(SetpointError, match=r"offboard_control_mode.position: false at t = "
                                            r"-2.650 s .*expected true \(1 samples\)"):
        run_verify(bad, None)
