"""Bad input that used to get through (issue 14): each case exits 2 with a clear message naming
the file and field, no traceback, nothing planned or written; and the misleading results
(the hidden duration cap, IK seeding, "corridor" without a corridor). Real CLI (subprocess),
real planner, real plan files rewritten with the mcap library."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, plan_to_mcap, short_move_mission
from mcap_rewrite import rewrite_mcap

PLANT = ROOT / "plants"
HOP = f"""\
name: hop
plant: {PLANT / 'quad_1dof.yaml'}
rate_hz: 20
start:
  base_position: [0.0, 0.0, 1.5]
  yaw: 0.0
  joints: [0.0]
waypoints:
  - {{name: a, position: [0.5, 0.0, 1.5], rpy: [0, 0.3, 0]}}
"""
RAW_CONTROL = re.compile("[\x00-\x08\x0b-\x1f\x7f\u200e\u200f\u202a-\u202e\u2066-\u2069]")


def amplan(*args, cwd=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "amplan.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def bad_input(r, *needles):
    """Exit 2, no traceback, every needle in stderr."""
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr + r.stdout, r.stderr
    for n in needles:
        assert n in r.stderr, (n, r.stderr)


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("plan")
    return plan_to_mcap(d, "m", short_move_mission("bad input", 0.0))[1]


def _urdf_vehicle(tmp: Path, old: str, new: str) -> Path:
    text = (ROOT / "tests" / "data" / "am4dof_arm.urdf").read_text()
    assert old in text
    (tmp / "am4dof_arm.urdf").write_text(text.replace(old, new, 1))
    (tmp / "v.yaml").write_text((ROOT / "tests" / "data" / "am4dof_urdf.yaml").read_text())
    return tmp / "v.yaml"


# ---------------------------------------------------------------------------------- files

@pytest.mark.parametrize("old,new,needle", [
    ('<inertia ixx="3e-4"', '<inertia ixx="-3e-4"', "inertial.inertia: expected a positive-definite"),
    ('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>', "axis.xyz: expected a non-zero axis"),
])
def test_urdf_with_negative_inertia_or_zero_axis(tmp_path, old, new, needle):
    """Was: a traceback in `amplan vehicle` (negative inertia), NaN in its JSON and
    "infeasible (corridor) … margin +nan" in `plan` (zero axis)."""
    v = _urdf_vehicle(tmp_path, old, new)
    bad_input(amplan("vehicle", v), "am4dof_arm.urdf:", needle)
    (tmp_path / "m.yaml").write_text(HOP.replace(str(PLANT / "quad_1dof.yaml"), str(v))
                                     .replace("joints: [0.0]", "joints: [0.0, 0.6, -0.3, 0.0]"))
    bad_input(amplan("plan", tmp_path / "m.yaml", "-o", tmp_path / "out"), needle)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("start", ["-1", str(2 ** 63), str(2 ** 31 * 10 ** 9)])
def test_start_time_outside_ros_time(tmp_path, start):
    """Was: planned, then a traceback, and an empty mission folder."""
    (tmp_path / "m.yaml").write_text(HOP)
    r = amplan("plan", tmp_path / "m.yaml", "-o", tmp_path / "out", f"--start-time={start}")
    bad_input(r, "--start-time: expected an integer in [0, 2147483647999999999]")
    assert not (tmp_path / "out").exists()


def test_fifos_and_devices_are_refused_at_once(tmp_path, plan_file):
    """Was: a FIFO given as mission, plant, plan or FMU hung forever."""
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    (tmp_path / "m.yaml").write_text(HOP.replace(str(PLANT / "quad_1dof.yaml"), str(fifo)))
    for args, needle in ((("check", fifo), "found a FIFO"),
                         (("plan", tmp_path / "m.yaml", "-o", tmp_path / "o"), "found a FIFO"),
                         (("check", "/dev/zero"), "found a character device"),
                         (("inspect", fifo), "found a FIFO"), (("verify", fifo), "found a FIFO"),
                         (("verify", plan_file, "--plant", fifo), "found a FIFO")):
        bad_input(amplan(*args, timeout=60), needle)
    assert not (tmp_path / "o").exists()


def test_a_folder_without_missions(tmp_path):
    (tmp_path / "empty").mkdir()
    bad_input(amplan("plan", tmp_path / "empty", "-o", tmp_path / "out"),
              "empty: expected a folder of mission files (*.yaml), found none")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("key,value,needle", [
    ("rate_hz", "abc", "rate_hz: expected a finite number > 0, found 'abc'"),
    ("rate_hz", "nan", "rate_hz: expected a finite number > 0"),
    ("segments", "[1, 2]", "segments[0]: expected an object, found int"),
    ("segments", "{not json", "segments: expected JSON"),
    ("segments", '[{"index": "0", "name": 3, "t_start": 0, "t_move_end": -1, "t_end": 1}]',
     "segments[0].index: expected an integer"),
    ("start_time_ns", "-5", "start_time_ns: expected an integer in [0,"),
])
def test_malformed_amplan_metadata_in_inspect_and_verify(tmp_path, plan_file, key, value, needle):
    """Was: a traceback in `inspect` and `verify`."""
    from mcap.reader import make_reader

    with open(plan_file, "rb") as f:
        md = next(m for m in make_reader(f).iter_metadata() if m.name == "amplan").metadata
    bad = rewrite_mcap(plan_file, tmp_path / "bad.mcap", metadata={"amplan": {**md, key: value}})
    for cmd in ("inspect", "verify"):
        bad_input(amplan(cmd, bad), "bad 'amplan' metadata record", needle)
    assert not (tmp_path / "verify.json").exists()


def test_verify_arguments(tmp_path, plan_file):
    """Was: exit 1 (a plant failure) for --plant <garbage> and --mass-scale nan."""
    (tmp_path / "g.fmu").write_text("garbage\n")
    bad_input(amplan("verify", plan_file, "--plant", tmp_path / "g.fmu"),
              "--plant: expected an FMU (a zip archive with modelDescription.xml)")
    for opt in ("--mass-scale", "--inertia-scale"):
        for v in ("nan", "inf", "-1"):
            bad_input(amplan("verify", plan_file, opt, v), f"{opt}: expected a finite number > 0")


# ---------------------------------------------------------------------------------- YAML values

@pytest.mark.parametrize("text,needle", [
    ("rate_hz: 1:20", "rate_hz: expected a rate in (0, 1000] Hz, found string '1:20'"),
    ("rate_hz: 010", "found string '010'"), ("rate_hz: 0x14", "found string '0x14'"),
    ("rate_hz: 2_0", "found string '2_0'"),
])
def test_only_plain_numbers(tmp_path, text, needle):
    """Was: `rate_hz: 1:20` read as 80 (YAML 1.1 sexagesimal), 010 as 8 (octal)."""
    (tmp_path / "m.yaml").write_text(HOP.replace("rate_hz: 20", text))
    bad_input(amplan("check", tmp_path / "m.yaml"), needle)


def test_plain_numbers_every_yaml_reader_takes():
    from amplan.yamlio import parse_yaml

    for text, value in (("1e-4", 1e-4), ("1.0E+4", 1e4), ("-3", -3), ("+0.5", 0.5), (".5", 0.5),
                        ("2.", 2.0), ("10", 10)):
        got = parse_yaml(f"a: {text}\n", "x.yaml").data["a"]
        assert got == value and type(got) is type(value), (text, got)
    assert np.isnan(parse_yaml("a: .nan\n", "x").data["a"])


def test_a_failed_plant_reference_reports_only_the_plant(tmp_path):
    """Was: a spurious "start.joints: expected this required field" beside the plant error."""
    (tmp_path / "m.yaml").write_text(HOP.replace(str(PLANT / "quad_1dof.yaml"), "nosuch.yaml")
                                     .replace("  joints: [0.0]\n", ""))
    r = amplan("check", tmp_path / "m.yaml")
    bad_input(r, "plant: expected a readable, valid vehicle file, found no such file")
    assert "joints" not in r.stderr


def test_a_text_file_as_plant_is_not_echoed(tmp_path):
    secret = tmp_path / "passwd"
    secret.write_text("root:x:0:0:root:/root:/bin/bash\ndaemon:x:1:1::/usr/sbin:/bin/false\n")
    (tmp_path / "m.yaml").write_text(HOP.replace(str(PLANT / "quad_1dof.yaml"), str(secret)))
    r = amplan("check", tmp_path / "m.yaml")
    bad_input(r, "expected a mapping, found plain text (", "not YAML data")
    assert "root:" not in r.stderr and "daemon" not in r.stderr


def test_a_huge_mass_prints_a_short_number(tmp_path):
    """Was: "rotor 1 needs 16344…(300 digits).00 N"."""
    (tmp_path / "v.yaml").write_text((PLANT / "quad_1dof.yaml").read_text()
                                     .replace("mass: 2.90", "mass: 1e300"))
    (tmp_path / "m.yaml").write_text(HOP.replace(str(PLANT / "quad_1dof.yaml"), "v.yaml"))
    r = amplan("plan", tmp_path / "m.yaml", "-o", tmp_path / "out", "--no-verify", "--no-plots",
               "--no-toppra")
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert "needs 1.634e+300 N" in r.stderr and not re.search(r"\d{20}", r.stderr + r.stdout)


# ---------------------------------------------------------------------------------- terminal

def test_control_and_bidi_characters_in_names(tmp_path, plan_file):
    """Names with ESC sequences or bidirectional overrides are refused in YAML (naming the
    character), and shown escaped when they come from a plan file's metadata."""
    for name in ('"red\\e[31m"', '"evil\\u202etxt"', '"bell\\a"'):
        (tmp_path / "m.yaml").write_text(HOP.replace("name: hop", f"name: {name}"))
        r = amplan("check", tmp_path / "m.yaml")
        bad_input(r, "name: expected a non-empty string of printable characters")
        assert not RAW_CONTROL.search(r.stderr), r.stderr
    from mcap.reader import make_reader

    with open(plan_file, "rb") as f:
        md = next(m for m in make_reader(f).iter_metadata() if m.name == "amplan").metadata
    evil = {**md, "mission_name": "x\x1b[2J\u202eabc", "vehicle_name": "v\x07\nfake: line"}
    bad = rewrite_mcap(plan_file, tmp_path / "evil.mcap", metadata={"amplan": evil})
    r = amplan("inspect", bad)
    assert r.returncode == 0, r.stderr
    assert not RAW_CONTROL.search(r.stdout) and "\\x1b[2J\\u202eabc" in r.stdout
    assert "v\\x07\\x0afake: line" in r.stdout and "\nfake: line" not in r.stdout


# ---------------------------------------------------------------------------------- --junit

def test_junit_on_an_unwritable_path_is_refused_before_planning(tmp_path):
    (tmp_path / "m.yaml").write_text(HOP)
    (tmp_path / "file").write_text("")
    for target, needle in ((tmp_path / "file" / "j.xml", "expected a file in a folder, found a file"),
                           (tmp_path, "is a directory"),
                           (Path("/proc/amplan-junit.xml"), "expected a writable folder")):
        r = amplan("plan", tmp_path / "m.yaml", "-o", tmp_path / "out", "--junit", target)
        bad_input(r, "--junit")
        assert needle in r.stderr
        assert not (tmp_path / "out").exists()


def test_junit_failing_after_planning_still_prints_the_table(tmp_path, monkeypatch):
    """The folder checked before planning can change while the batch runs (the write is real;
    the folder is replaced by a file between the check and the write): the final table is
    printed and the exit code is 2."""
    from click.testing import CliRunner

    import amplan.batch as batch
    from amplan.cli import main

    (tmp_path / "m.yaml").write_text(HOP)
    (tmp_path / "rep").mkdir()
    real = batch.run_batch

    def run_then_remove(*a, **kw):
        res = real(*a, **kw)
        (tmp_path / "rep").rmdir()
        (tmp_path / "rep").write_text("")  # now a file: the report cannot go there
        return res

    monkeypatch.setattr(batch, "run_batch", run_then_remove)
    r = CliRunner().invoke(main, ["plan", str(tmp_path / "m.yaml"), "-o", str(tmp_path / "out"),
                                  "--no-verify", "--no-plots", "--no-toppra", "-j", "1",
                                  "--junit", str(tmp_path / "rep" / "j.xml")])
    assert r.exit_code == 2, r.output
    assert "--junit: cannot write the report" in r.output and "1 missions, 0 failed" in r.output


# ---------------------------------------------------------------------------------- misleading

LONG = f"""\
name: long
plant: {PLANT / 'quad_1dof.yaml'}
rate_hz: 5
start:
  base_position: [0.0, 0.0, 1.5]
  yaw: 0.0
  joints: [0.0]
limits:
  base_velocity: 1.0
waypoints:
  - {{name: far, position: [DIST, 0.0, 1.5], rpy: [0, 0.3, 0]}}
"""


def _plan(tmp: Path, text: str):
    from amplan.mission import load_missions
    from amplan.plan.planner import plan_mission

    (tmp / "m.yaml").write_text(text)
    return plan_mission(load_missions(tmp / "m.yaml")[0], toppra=False)


def test_a_long_slow_move_is_planned_not_capped_at_600_s(tmp_path):
    """Was: "violated even at T = 600 s … slowing down does not help" for 1 km at 1 m/s. The
    bound: the move cannot take less than distance / v_max = 1000 s."""
    res = _plan(tmp_path, LONG.replace("DIST", "1000.0"))
    assert res.status == "ok", res.error
    seg = res.segments[0]
    assert seg.T > 1000.0 and seg.binding == "base_velocity"
    v = np.abs(res.plan.kin.v[:, 0]).max()
    assert v <= 1.0 + 1e-6


def test_a_move_beyond_the_sample_budget_names_the_cap_not_a_corridor(tmp_path):
    """Was: a 10,000 km move without a corridor reported as "corridor" infeasible (the
    'unbounded' box was ±10 km). Now the velocity limit binds at the slowest duration considered,
    and the message says what that cap is and how to get past it."""
    res = _plan(tmp_path, LONG.replace("DIST", "1.0e7"))
    assert res.status == "infeasible"
    e = res.error
    assert e.constraint == "base_velocity", str(e)
    assert "samples at 5 Hz" in e.detail and "split the move with intermediate waypoints" \
        in e.detail and "slowing down does not help" not in e.detail


def test_ik_retries_other_seeds_after_a_large_roll():
    """Was: after a waypoint with roll 2.59 rad, rpy [0, 1.5707, 0] "unreachable … remaining
    error 0.0000 rad", though it is reachable on its own. The previous configuration here is
    the solution of that roll waypoint (from a fuzzed start)."""
    from amplan.plan import ik
    from amplan.rotations import quat_from_rpy

    from conftest import model, tool_pose

    vm = model("am4dof_camera")
    pos = np.array([1.0, 0.0, 1.5])
    first = ik.solve(vm, "roll", pos, quat_from_rpy([2.59, -0.924, 1.374]), 2.565,
                     np.array([-0.273, 0.938, 0.76, 2.247]))
    assert abs(first.eta[3] - 2.59) < 1e-6
    target = quat_from_rpy([0.0, 1.5707, 0.0])
    cfg = ik.solve(vm, "pitch", pos, target, first.psi, first.eta)
    R_bt, _ = tool_pose(vm.desc, cfg.eta)  # independent forward kinematics (conftest)
    from scipy.spatial.transform import Rotation

    R = ik.rz(cfg.psi) @ R_bt
    err = (Rotation.from_matrix(R).inv() * Rotation.from_quat(target)).magnitude()
    assert err <= 1e-6 and np.all(cfg.eta >= vm.eta_lower) and np.all(cfg.eta <= vm.eta_upper)


def test_an_unreachable_pose_reports_its_best_residual_honestly():
    from amplan.plan import ik

    from conftest import model

    e = ik._unreachable(model("quad_1dof"), "w", 3.2e-5, 29)
    assert "best remaining error 3.20e-05 rad" in str(e) and "over 29 seeds" in str(e)
    assert "0.0000" not in str(e)
