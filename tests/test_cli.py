"""The command line through subprocess: exit codes (0 ok, 1 infeasible, 2 bad input), messages,
summary.json on disk, `amplan check` and `amplan vehicle`. Real planner, no mocks."""
from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest

from conftest import ROOT, write_weak_shoulder_mission

PLANT = ROOT / "plants"

# one short move of the Case 2 hexarotor (pitch joint) inside a corridor
TILT = f"""\
name: tilt/short hop
plant: {PLANT / 'quad_1dof.yaml'}
rate_hz: 20
start:
  base_position: [0.0, 0.0, 1.5]
  yaw: 0.0
  joints: [0.0]
limits:
  corridor: {{lo: [-2.0, -2.0, 0.8], hi: [3.0, 3.0, 3.0]}}
waypoints:
  - name: look_down
    position: [1.2, 0.4, 1.5]
    rpy: [0.0, 0.6, 0.3]
    hold_s: 0.5
"""



def amplan(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "amplan.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def write(tmp, name, text):
    p = tmp / name
    p.write_text(text)
    return p


def weak_shoulder(tmp):
    """A vehicle whose shoulder cannot hold the arm at hover (0.05 N·m), and a mission for it."""
    return write_weak_shoulder_mission(tmp)


def no_traceback(r):
    assert "Traceback" not in r.stderr and "Traceback" not in r.stdout, r.stderr


def without_timing(d):
    for s in d["segments"]:
        s.pop("timing_ms")
    return d


def test_module_entry_point_and_help():
    r = amplan("--help")
    assert r.returncode == 0, r.stderr
    for cmd in ("plan", "check", "vehicle"):
        assert re.search(rf"^\s+{cmd}\b", r.stdout, re.M), r.stdout
    r = amplan("--version")
    assert r.returncode == 0 and re.search(r"\d+\.\d+", r.stdout)


def test_plan_writes_summary_and_exits_0(tmp_path):
    mission = write(tmp_path, "tilt.yaml", TILT)
    out = tmp_path / "out"
    r = amplan("plan", mission, "-o", out, "--no-verify", "--no-plots")
    assert r.returncode == 0, r.stderr
    no_traceback(r)
    out_text = r.stdout + r.stderr  # the console format is not a contract: names and status only
    assert "tilt/short hop" in out_text and re.search(r"\bok\b", out_text)
    path = out / "tilt_short_hop" / "summary.json"  # the sanitized mission name
    d = json.loads(path.read_text())
    assert d["schema"] == "amplan.summary/1" and d["mission"] == "tilt/short hop"
    assert d["status"] == "ok" and d["mode"] == "optimal" and d["planner"] == "flatness"
    (seg,) = d["segments"]
    assert seg["name"] == "look_down"
    assert d["total_duration_s"] == pytest.approx(seg["duration_s"] + 0.5, abs=2e-3)
    assert 0 < seg["toppra_duration_s"] <= seg["duration_s"] + 5e-3
    assert seg["duration_s"] <= seg["presolve_duration_s"]
    assert all(v is not None and v >= 0 for v in seg["margins"].values()), seg["margins"]
    assert seg["margins"][seg["binding_constraint"]] < 0.01
    assert seg["tool_error"]["position_m"] <= 1e-6 and seg["tool_error"]["orientation_rad"] <= 1e-6
    assert set(seg["timing_ms"]) == {"ik", "spatial", "temporal", "optimizer", "toppra", "total"}
    # a second run (fresh process) writes the same summary, timings aside
    out2 = tmp_path / "out2"
    r2 = amplan("plan", mission, "-o", out2, "--no-verify", "--no-plots")
    assert r2.returncode == 0, r2.stderr
    d2 = json.loads((out2 / "tilt_short_hop" / "summary.json").read_text())
    assert without_timing(d2) == without_timing(d)


def test_plan_console_is_free_of_third_party_warnings(tmp_path):
    """pick_place's gripper-only segments make TOPPRA retry numerically on the presolve path (it
    logs each retry as a warning): a plain run shows amplan's lines only; -vv shows TOPPRA's
    too."""
    mission = ROOT / "tasks" / "pick_place_3dof.yaml"
    pre = ("--mode", "presolve")
    r = amplan("plan", mission, "-o", tmp_path / "out", "--no-verify", "--no-plots", *pre)
    assert r.returncode == 0, r.stderr
    assert "toppra" not in r.stderr.lower() and "reduced from" not in r.stderr, r.stderr
    r = amplan("plan", mission, "-o", tmp_path / "out1", "--no-verify", "--no-plots")
    assert r.returncode == 0, r.stderr
    assert "toppra" not in r.stderr.lower() and "reduced from" not in r.stderr, r.stderr
    r = amplan("-vv", "plan", mission, "-o", tmp_path / "out2", "--no-verify", "--no-plots", *pre)
    assert r.returncode == 0, r.stderr
    assert "toppra" in r.stderr


def test_plan_mode_and_no_toppra_options(tmp_path):
    mission = write(tmp_path, "tilt.yaml", TILT)
    r = amplan("plan", mission, "-o", tmp_path / "out", "--mode", "presolve", "--no-toppra", "--no-verify", "--no-plots")
    assert r.returncode == 0, r.stderr
    d = json.loads((tmp_path / "out" / "tilt_short_hop" / "summary.json").read_text())
    assert d["mode"] == "presolve"
    (seg,) = d["segments"]
    assert seg["toppra_duration_s"] is None
    assert seg["duration_s"] == seg["presolve_duration_s"]


def test_hover_torque_infeasible_mission_exits_1_naming_joint_torque(tmp_path):
    mission = weak_shoulder(tmp_path)
    out = tmp_path / "out"
    r = amplan("plan", mission, "-o", out, "--no-verify", "--no-plots")
    assert r.returncode == 1, (r.stdout, r.stderr)
    no_traceback(r)
    assert "joint_torque" in r.stderr and "'reach'" in r.stderr and "shoulder_pitch" in r.stderr
    d = json.loads((out / "weak_shoulder" / "summary.json").read_text())
    assert d["status"] == "infeasible"
    assert d["infeasible"]["constraint"] == "joint_torque" and d["infeasible"]["waypoint"] == "reach"


def test_one_infeasible_mission_among_several_exits_1_and_plans_the_others(tmp_path):
    ok = write(tmp_path, "tilt.yaml", TILT)
    weak = weak_shoulder(tmp_path)
    out = tmp_path / "out"
    r = amplan("plan", weak, ok, "-o", out, "--no-verify", "--no-plots", "--no-toppra")
    assert r.returncode == 1, r.stderr
    assert json.loads((out / "tilt_short_hop" / "summary.json").read_text())["status"] == "ok"
    assert json.loads((out / "weak_shoulder" / "summary.json").read_text())["status"] == "infeasible"


PROBLEM = re.compile(r"^(?:error: )?(?P<file>.+?):(?P<line>\d+): (?P<field>[\w.\[\]]+): "
                     r"expected .+, found .+$")


def test_bad_fields_exit_2_one_line_per_problem_and_no_output(tmp_path):
    text = TILT.replace("rate_hz: 20", "rate_hz: -5").replace(
        "position: [1.2, 0.4, 1.5]", "position: [1.2, 0.4]").replace(
        "hold_s: 0.5", "hold_s: soon")
    mission = write(tmp_path, "bad.yaml", text)
    lines = text.splitlines()
    expect = {"rate_hz": lines.index("rate_hz: -5") + 1,
              "waypoints[0].position": lines.index("    position: [1.2, 0.4]") + 1,
              "waypoints[0].hold_s": lines.index("    hold_s: soon") + 1}
    good = write(tmp_path, "good.yaml", TILT.replace("tilt/short hop", "other"))
    out = tmp_path / "out"
    r = amplan("plan", good, mission, "-o", out, "--no-verify", "--no-plots")
    assert r.returncode == 2, (r.stdout, r.stderr)
    no_traceback(r)
    got = {}
    for line in r.stderr.strip().splitlines():
        m = PROBLEM.match(line)
        assert m, f"not 'file:line: field: expected …, found …': {line!r}"
        assert m["file"].endswith("bad.yaml")
        got[m["field"]] = int(m["line"])
    assert got == expect, r.stderr
    assert "found -5" in r.stderr and "soon" in r.stderr
    assert not out.exists()  # nothing planned, not even the valid mission


@pytest.mark.parametrize("args, needle", [
    (["plan", "{tmp}/missing.yaml"], "missing.yaml"),
    (["plan", "{tmp}/broken.yaml"], "broken.yaml"),
    (["plan"], "Missing argument"),
    (["plan", "{tmp}/ok.yaml", "--mode", "fastest"], "fastest"),
    (["check", "{tmp}/broken.yaml"], "broken.yaml"),
    (["vehicle", "{tmp}/missing.yaml"], "missing.yaml"),
])
def test_bad_input_exits_2_without_traceback(tmp_path, args, needle):
    write(tmp_path, "broken.yaml", "name: [unclosed\nplant: x\n")
    write(tmp_path, "ok.yaml", TILT)
    out = tmp_path / "out"
    r = amplan(*[a.format(tmp=tmp_path) for a in args], *(["-o", out] if args[0] == "plan" and len(args) > 1 else []))
    assert r.returncode == 2, (r.stdout, r.stderr)
    no_traceback(r)
    assert needle in r.stderr
    assert not out.exists()


def test_check_prints_the_ik_of_every_waypoint(tmp_path):
    r = amplan("check", ROOT / "tasks" / "recon_4dof.yaml")
    assert r.returncode == 0, r.stderr
    no_traceback(r)
    assert "Case 3" in r.stdout
    names = ["west_face", "south_face", "east_face", "north_face", "home"]
    rows = [ln for ln in r.stdout.splitlines() if ln.strip().split(" ")[0] in names]
    assert [ln.split()[0] for ln in rows] == names
    for ln in rows:
        m = re.search(r"joints \[([^\]]*)\].*base \[([^\]]*)\].*tool error ([0-9.e+-]+) m / ([0-9.e+-]+) rad", ln)
        assert m, ln
        assert len(m[1].split(",")) == 4 and len(m[2].split(",")) == 3
        assert float(m[3]) <= 1e-6 and float(m[4]) <= 1e-6


def test_check_reports_an_unreachable_orientation_with_exit_1(tmp_path):
    mission = write(tmp_path, "boom.yaml", f"""\
name: boom roll
plant: {PLANT / 'quad_boom.yaml'}
start:
  base_position: [0.0, 0.0, 1.5]
waypoints:
  - name: level_view
    position: [1.0, 0.0, 1.5]
    rpy: [0.0, 0.3, 0.0]
  - name: rolled_view
    position: [2.0, 0.0, 1.5]
    rpy: [0.4, 0.3, 0.0]
""")
    r = amplan("check", mission)
    assert r.returncode == 1, (r.stdout, r.stderr)
    no_traceback(r)
    assert "level_view" in r.stdout  # the reachable waypoint is still printed
    assert "'rolled_view'" in r.stderr and "Case 1" in r.stderr
    m = re.search(r"remaining error ([0-9.]+) rad", r.stderr)
    assert m and 0.35 < float(m[1]) < 0.4  # yaw trades a little of the 0.4 rad roll, not all
    # planning the same mission fails the same way
    r = amplan("plan", mission, "-o", tmp_path / "out", "--no-verify", "--no-plots", "--no-toppra")
    assert r.returncode == 1 and "orientation" in r.stderr and "'rolled_view'" in r.stderr


def test_vehicle_prints_mass_properties():
    r = amplan("vehicle", PLANT / "quad_1dof.yaml")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["mass_kg"] == pytest.approx(3.15)
    assert d["hover_thrust_N"] == pytest.approx(3.15 * 9.80665)
    assert sum(d["rotor_thrust_N"]) == pytest.approx(3.15 * 9.80665)
