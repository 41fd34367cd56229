"""Mission files: parsing, defaults, every validation with its field path and line."""
from __future__ import annotations

import hashlib
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from amplan.errors import InputError, MissionError
from amplan.mission import load_missions, parse_missions, quat_from_rpy, safe_name
from amplan.rotations import rpy_matrix
from amplan.yamlio import parse_yaml

ROOT = Path(__file__).resolve().parents[1]

BASE = """\
name: recon test
plant: ../plants/am4dof_camera.yaml
rate_hz: 25
start:
  base_position: [0.0, 0.0, 1.5]
  yaw: 0.1
  joints: [0.0, 0.6, -0.3, 0.0]
limits:
  corridor: {lo: [-2.0, -3.0, 0.5], hi: [6.0, 3.0, 3.5]}
  base_velocity: [1.0, 1.0, 0.5]
  body_rate: 1.5
  tilt: 0.3
planner:
  mode: presolve
  order: 9
  hover_derivatives: 4
  weights: {position: [1.0, 1.0, 2.0], yaw: 0.2, joints: [0.5, 0.5, 0.4, 0.3]}
verify:
  feedforward: velocity
  tool_max_m: 0.2
waypoints:
  - name: west
    position: [1.7, 0.0, 1.5]
    rpy: [0.0, 0.2, 0.0]
    hold_s: 2.0
  - name: south
    position: [3.0, -1.5, 1.5]
    quaternion: [0.0, 0.0, 0.7071067811865476, 0.7071067811865476]
    corridor:
      - {lo: [-1.0, -3.0, 0.8], hi: [2.2, 1.0, 3.0]}
      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}
  - name: east
    position: [4.5, 0.0, 1.5]
    rpy: [0.0, 0.2, 3.14]
    corridor: {lo: [3.8, -3.0, 0.8], hi: [6.0, 3.0, 3.0]}
"""

GRIPPER = """\
name: pick
plant: ../plants/am3dof_gripper.yaml
start:
  base_position: [0.0, 0.0, 1.8]
  joints: [1.2, 0.3, 0.0, 0.04]
waypoints:
  - name: approach
    position: [2.0, 0.0, 1.5]
    rpy: [0.0, 1.57, 0.0]
    gripper: open
  - name: pick
    position: [2.0, 0.0, 1.25]
    rpy: [0.0, 1.57, 0.0]
    hold_s: 1.0
    gripper: closed
"""


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("missions")
    shutil.copytree(ROOT / "plants", d / "plants")
    (d / "tasks").mkdir()
    return d


def write(root: Path, text: str, name: str = "m.yaml") -> Path:
    p = root / "tasks" / name
    p.write_text(text)
    return p


def line_of(text: str, snippet: str) -> int:
    for i, ln in enumerate(text.splitlines(), 1):
        if snippet in ln:
            return i
    raise AssertionError(f"{snippet!r} not in text")


def edit(text: str, old: str, new: str) -> str:
    assert text.count(old) == 1, old
    return text.replace(old, new)


def errors(root: Path, text: str) -> MissionError:
    with pytest.raises(MissionError) as ei:
        load_missions(write(root, text))
    assert ei.value.exit_code == 2
    assert ei.value.problems
    return ei.value


def find(err: MissionError, field: str):
    hits = [p for p in err.problems if p.field == field]
    assert hits, f"no problem on {field!r}; got:\n{err}"
    return hits[0]


# ---------------------------------------------------------------------------------- valid files

def test_valid_mission_values(root):
    path = write(root, BASE)
    (m,) = load_missions(path)
    assert m.name == "recon test" and m.safe_name == "recon_test"
    assert m.file == str(path) and m.line == 1
    assert m.text == BASE.encode() and m.sha256 == hashlib.sha256(BASE.encode()).hexdigest()
    assert Path(m.plant_path).resolve() == (root / "plants" / "am4dof_camera.yaml").resolve()
    assert m.vehicle.name == "am4dof_camera" and m.vehicle.k == 4
    assert m.rate_hz == 25.0
    s = m.start
    np.testing.assert_allclose(s.base_position, [0, 0, 1.5])
    assert s.yaw == pytest.approx(0.1)
    np.testing.assert_allclose(s.joints, [0.0, 0.6, -0.3, 0.0])
    assert s.tool_position is None and s.tool_quat is None
    np.testing.assert_allclose(m.limits.corridor.lo, [-2, -3, 0.5])
    np.testing.assert_allclose(m.limits.corridor.hi, [6, 3, 3.5])
    np.testing.assert_allclose(m.limits.base_velocity, [1, 1, 0.5])
    np.testing.assert_allclose(m.limits.body_rate, [1.5, 1.5, 1.5])
    assert m.limits.tilt == pytest.approx(0.3)
    assert (m.planner.mode, m.planner.order, m.planner.hover_derivatives) == ("presolve", 9, 4)
    np.testing.assert_allclose(m.planner.weights, [1, 1, 2, 0.2, 0.5, 0.5, 0.4, 0.3])
    assert m.verify.feedforward == "velocity" and m.verify.tool_max_m == 0.2
    assert m.verify.tool_rms_m == 0.05  # default kept

    w0, w1, w2 = m.waypoints
    assert [w.name for w in m.waypoints] == ["west", "south", "east"]
    assert w0.line == line_of(BASE, "name: west") and w2.line == line_of(BASE, "name: east")
    np.testing.assert_allclose(w0.position, [1.7, 0, 1.5])
    R = rpy_matrix([0, 0.2, 0])
    x, y, z, w = w0.quat
    Rq = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                   [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                   [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    np.testing.assert_allclose(Rq, R, atol=1e-12)
    assert w0.hold_s == 2.0 and w0.corridor == () and w0.gripper is None
    np.testing.assert_allclose(w1.quat, [0, 0, math.sqrt(0.5), math.sqrt(0.5)])
    assert w1.hold_s == 0.0 and len(w1.corridor) == 2
    # boxes are stored clipped to the mission corridor
    np.testing.assert_allclose(w1.corridor[0].lo, [-1.0, -3.0, 0.8])
    np.testing.assert_allclose(w1.corridor[1].hi, [5.5, -1.2, 3.0])
    assert len(w2.corridor) == 1  # a single box mapping is a one-box sequence
    np.testing.assert_allclose(w2.corridor[0].hi, [6.0, 3.0, 3.0])


def test_defaults(root):
    text = """\
name: minimal
plant: ../plants/am4dof_camera.yaml
start:
  base_position: [0, 0, 1.5]
  joints: [0, 0, 0, 0]
waypoints:
  - {name: a, position: [1, 0, 1.5], rpy: [0, 0, 0]}
"""
    (m,) = load_missions(write(root, text))
    assert m.rate_hz == 20.0 and m.start.yaw == 0.0
    assert m.limits.corridor is None
    np.testing.assert_allclose(m.limits.base_velocity, [1, 1, 1])
    np.testing.assert_allclose(m.limits.body_rate, [2, 2, 1])
    assert m.limits.tilt == 0.35
    assert (m.planner.mode, m.planner.order, m.planner.hover_derivatives) == ("optimal", 9, 4)
    np.testing.assert_allclose(m.planner.weights, [1, 1, 1, 0.1, 0.5, 0.5, 0.5, 0.5])
    assert m.planner.weights.shape == (4 + m.vehicle.k,)
    d = type(m.verify)()
    assert m.verify == d


def test_start_tool_pose_and_no_joints(root):
    text = """\
name: boom
plant: ../plants/quad_boom.yaml
start:
  tool: {position: [0.4, 0, 1.5], rpy: [0, 0.3, 0]}
waypoints:
  - {name: a, position: [1, 0, 1.5], rpy: [0, 0.3, 0]}
"""
    (m,) = load_missions(write(root, text))
    assert m.vehicle.k == 0 and m.planner.weights.shape == (4,)
    assert m.start.base_position is None and m.start.joints is None and m.start.yaw is None
    np.testing.assert_allclose(m.start.tool_position, [0.4, 0, 1.5])
    np.testing.assert_allclose(m.start.tool_quat, quat_from_rpy([0, 0.3, 0]))
    # k = 0: joints may be omitted in form (a)
    text2 = text.replace("  tool: {position: [0.4, 0, 1.5], rpy: [0, 0.3, 0]}",
                         "  base_position: [0, 0, 1.5]")
    (m2,) = load_missions(write(root, text2))
    assert m2.start.joints.shape == (0,)


def test_gripper_vehicle(root):
    (m,) = load_missions(write(root, GRIPPER))
    assert m.vehicle.gripper is not None
    assert [w.gripper for w in m.waypoints] == ["open", "closed"]
    err = errors(root, edit(GRIPPER, "gripper: closed", "gripper: shut"))
    p = find(err, "waypoints[1].gripper")
    assert p.line == line_of(GRIPPER, "gripper: closed") and "closed" in p.expected


def test_missions_list_and_defaults(root):
    text = """\
defaults:
  plant: ../plants/am4dof_camera.yaml
  rate_hz: 10
  limits: {tilt: 0.25, base_velocity: 2.0}
  start: {base_position: [0, 0, 1.5], joints: [0, 0, 0, 0]}
missions:
  - name: one
    waypoints:
      - {name: a, position: [1, 0, 1.5], rpy: [0, 0, 0]}
  - name: two
    rate_hz: 40
    limits: {tilt: 0.5}
    plant: ../plants/quad_1dof.yaml
    start: {base_position: [0, 0, 2.0], joints: [0.5]}
    waypoints:
      - {name: a, position: [1, 0, 1.5], rpy: [0, 0.5, 0]}
      - {name: b, position: [2, 0, 1.5], rpy: [0, 0.5, 0]}
"""
    one, two = load_missions(write(root, text))
    assert (one.name, two.name) == ("one", "two")
    assert one.rate_hz == 10 and two.rate_hz == 40
    assert one.limits.tilt == 0.25 and two.limits.tilt == 0.5
    np.testing.assert_allclose(two.limits.base_velocity, [2, 2, 2])  # merged key by key
    assert one.vehicle.k == 4 and two.vehicle.k == 1
    np.testing.assert_allclose(two.start.joints, [0.5])
    assert one.line == line_of(text, "- name: one") and two.line == line_of(text, "- name: two")
    assert len(two.waypoints) == 2

    # a bad value in defaults is reported once, at its own line, under defaults
    bad = edit(text, "limits: {tilt: 0.25, base_velocity: 2.0}", "limits: {tilt: 0.25, base_velocity: -2.0}")
    err = errors(root, bad)
    hits = [p for p in err.problems if p.field == "defaults.limits.base_velocity"]
    assert len(hits) == 1 and hits[0].line == line_of(bad, "base_velocity: -2.0")
    # a bad value inside a list entry is reported under missions[i]
    bad = edit(text, "rate_hz: 40", "rate_hz: -40")
    assert find(errors(root, bad), "missions[1].rate_hz").line == line_of(bad, "rate_hz: -40")


def test_duplicate_mission_names(root):
    text = """\
missions:
  - name: same
    plant: ../plants/quad_boom.yaml
    start: {base_position: [0, 0, 1.5]}
    waypoints: [{name: a, position: [1, 0, 1.5], rpy: [0, 0.3, 0]}]
  - name: same
    plant: ../plants/quad_boom.yaml
    start: {base_position: [0, 0, 1.5]}
    waypoints: [{name: a, position: [1, 0, 1.5], rpy: [0, 0.3, 0]}]
  - name: sa/me
    plant: ../plants/quad_boom.yaml
    start: {base_position: [0, 0, 1.5]}
    waypoints: [{name: a, position: [1, 0, 1.5], rpy: [0, 0.3, 0]}]
  - name: sa_me
    plant: ../plants/quad_boom.yaml
    start: {base_position: [0, 0, 1.5]}
    waypoints: [{name: a, position: [1, 0, 1.5], rpy: [0, 0.3, 0]}]
"""
    err = errors(root, text)
    p = find(err, "missions[1].name")
    assert p.line == 6 and "unique mission names" in p.expected
    p = find(err, "missions[3].name")
    assert p.line == 14 and "distinct output folders" in p.expected


@pytest.mark.parametrize("task", sorted((ROOT / "tasks").glob("*.yaml")), ids=lambda p: p.stem)
def test_shipped_tasks_load(task):
    missions = load_missions(task)
    assert missions and all(m.waypoints for m in missions)
    for m in missions:
        assert m.safe_name == m.name


def test_shipped_tasks_present():
    names = {p.stem for p in (ROOT / "tasks").glob("*.yaml")}
    assert {"recon_4dof", "pick_place_3dof", "case1_boom", "case2_tilt"} <= names
    (recon,) = load_missions(ROOT / "tasks" / "recon_4dof.yaml")
    assert len(recon.waypoints) >= 4 and any(len(w.corridor) >= 2 for w in recon.waypoints)
    (pick,) = load_missions(ROOT / "tasks" / "pick_place_3dof.yaml")
    assert {"open", "closed"} <= {w.gripper for w in pick.waypoints}


# ---------------------------------------------------------------------------------- invalid cases

# (old text, new text, field path, text in `expected`/`found` or None[, line snippet]): the
# problem's line is the edited line unless a snippet names another one.
CASES = [
    ("rate_hz: 25", "rate_hz: fast", "rate_hz", "rate"),
    ("rate_hz: 25", "rate_hz: 0", "rate_hz", "rate"),
    ("rate_hz: 25", "rate_hz: -3", "rate_hz", "rate"),
    ("rate_hz: 25", "rate_hz: .inf", "rate_hz", None),
    ("    hold_s: 2.0", "    hodl_s: 2.0", "waypoints[0].hodl_s", "did you mean 'hold_s'"),
    ("  tilt: 0.3", "  tlt: 0.3", "limits.tlt", "did you mean 'tilt'"),
    ("    position: [1.7, 0.0, 1.5]", "    position: [1.7, .nan, 1.5]", "waypoints[0].position[1]",
     "finite"),
    ("    position: [1.7, 0.0, 1.5]", "    position: [1.7, 0.0]", "waypoints[0].position", "3"),
    ("    position: [1.7, 0.0, 1.5]", "    position: here", "waypoints[0].position", None),
    ("    hold_s: 2.0", "    hold_s: -1", "waypoints[0].hold_s", "≥ 0"),
    ("    hold_s: 2.0", "    hold_s: .inf", "waypoints[0].hold_s", "finite"),
    ("    rpy: [0.0, 0.2, 0.0]", "    rpy: [0.0, 0.2]", "waypoints[0].rpy", "3"),
    ("    rpy: [0.0, 0.2, 0.0]", "    quaternion: [0, 0, 0, 2]", "waypoints[0].quaternion", "unit"),
    ("    rpy: [0.0, 0.2, 0.0]", "    quaternion: [0, 0, 0, 0]", "waypoints[0].quaternion", "unit"),
    ("    rpy: [0.0, 0.2, 0.0]", "    rpy: [0, 0, 0]\n    quaternion: [0, 0, 0, 1]",
     "waypoints[0].quaternion", "exactly one"),
    ("  joints: [0.0, 0.6, -0.3, 0.0]", "  joints: [0.0, 0.6, -0.3]", "start.joints", "4 joint"),
    ("  joints: [0.0, 0.6, -0.3, 0.0]", "  joints: [0.0, 0.6, -0.3, 3.0]", "start.joints[3]",
     "wrist_roll"),
    ("  joints: [0.0, 0.6, -0.3, 0.0]", "  joints: [-1.7, 0.6, -0.3, 0.0]", "start.joints[0]",
     "[-1.6, 1.6]"),
    ("    hold_s: 2.0", "    gripper: open", "waypoints[0].gripper", "no gripper"),
    ("  corridor: {lo: [-2.0, -3.0, 0.5], hi: [6.0, 3.0, 3.5]}",
     "  corridor: {lo: [-2.0, 3.0, 0.5], hi: [6.0, 3.0, 3.5]}", "limits.corridor.hi", "lo < hi"),
    ("  corridor: {lo: [-2.0, -3.0, 0.5], hi: [6.0, 3.0, 3.5]}",
     "  corridor: {lo: [-2.0, -3.0, 0.5], hi: [6.0, 3.0]}", "limits.corridor.hi", "3"),
    ("  corridor: {lo: [-2.0, -3.0, 0.5], hi: [6.0, 3.0, 3.5]}",
     "  corridor: {lo: [-2.0, -3.0, 0.5]}", "limits.corridor.hi", "required"),
    ("  corridor: {lo: [-2.0, -3.0, 0.5], hi: [6.0, 3.0, 3.5]}",
     "  corridor: {lo: [-2.0, -3.0, 0.5], hi: [6.0, 3.0, 0.6]}", "limits.corridor",
     "must fit at hover"),
    ("      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}",
     "      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 0.5]}", "waypoints[1].corridor[1].hi", "lo < hi"),
    ("      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}",
     "      - {lo: [2.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}", "waypoints[1].corridor[1]", "overlaps"),
    ("      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}",
     "      - {lo: [1.9, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}", "waypoints[1].corridor[1]",
     "overlap with the previous box"),
    ("      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}",
     "      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -2.5, 3.0]}", "waypoints[1].corridor[1]",
     "must fit at hover"),
    ("    corridor: {lo: [3.8, -3.0, 0.8], hi: [6.0, 3.0, 3.0]}",
     "    corridor: {lo: [7.0, -3.0, 0.8], hi: [9.0, 3.0, 3.0]}", "waypoints[2].corridor",
     "intersects the mission corridor"),
    ("    corridor: {lo: [3.8, -3.0, 0.8], hi: [6.0, 3.0, 3.0]}",
     "    corridor: {lo: [5.5, -3.0, 0.8], hi: [9.0, 3.0, 3.0]}", "waypoints[2].corridor",
     "clipped to the mission corridor"),
    ("    corridor: {lo: [3.8, -3.0, 0.8], hi: [6.0, 3.0, 3.0]}", "    corridor: []",
     "waypoints[2].corridor", "at least 1"),
    ("  - name: east", "  - name: west", "waypoints[2].name", "unique waypoint names"),
    ("  - name: east", "  - name: ''", "waypoints[2].name", "non-empty"),
    ("  tilt: 0.3", "  tilt: 1.6", "limits.tilt", "(0, π/2)"),
    ("  tilt: 0.3", "  tilt: 0", "limits.tilt", "(0, π/2)"),
    ("  tilt: 0.3", "  tilt: -0.2", "limits.tilt", "(0, π/2)"),
    ("  base_velocity: [1.0, 1.0, 0.5]", "  base_velocity: [1.0, 0.0, 0.5]",
     "limits.base_velocity[1]", "> 0"),
    ("  base_velocity: [1.0, 1.0, 0.5]", "  base_velocity: [1.0, 1.0]", "limits.base_velocity", "3"),
    ("  body_rate: 1.5", "  body_rate: -1", "limits.body_rate", "> 0"),
    ("  body_rate: 1.5", "  body_rate: true", "limits.body_rate", None),
    ("  hover_derivatives: 4", "  hover_derivatives: 5", "planner.hover_derivatives",
     "(order − 1)/2 = 4"),
    ("  hover_derivatives: 4", "  hover_derivatives: 2", "planner.hover_derivatives",
     "σ⁽³⁾ = σ⁽⁴⁾ = 0"),
    ("  hover_derivatives: 4", "  hover_derivatives: 3", "planner.hover_derivatives",
     "Lemma 1"),
    ("  order: 9", "  order: 7", "planner.order", "[9, 20]"),
    ("  order: 9", "  order: 3", "planner.order", "integer"),
    ("  order: 9", "  order: 9.5", "planner.order", "integer"),
    ("  order: 9", "  order: 21", "planner.order", None),
    ("  mode: presolve", "  mode: optimol", "planner.mode", "did you mean 'optimal'"),
    ("joints: [0.5, 0.5, 0.4, 0.3]}", "joints: [0.5, 0.5, 0.4]}", "planner.weights.joints", "4"),
    ("weights: {position: [1.0, 1.0, 2.0]", "weights: {position: [1.0, -1.0, 2.0]",
     "planner.weights.position[1]", "> 0"),
    ("yaw: 0.2, joints", "yaw: 0, joints", "planner.weights.yaw", "> 0"),
    ("  feedforward: velocity", "  feedforward: ful", "verify.feedforward", "did you mean 'full'"),
    ("  tool_max_m: 0.2", "  tool_max_m: 0.01", "verify.tool_rms_m", "≤ tool_max_m", "verify:"),
    ("  tool_max_m: 0.2", "  tool_max_m: -0.2", "verify.tool_max_m", "> 0"),
    ("  tool_max_m: 0.2", "  tool_maxm: 0.2", "verify.tool_maxm", "did you mean 'tool_max_m'"),
    ("plant: ../plants/am4dof_camera.yaml", "plant: ../plants/nope.yaml", "plant", "readable"),
    ("plant: ../plants/am4dof_camera.yaml", "plant: 3", "plant", "path"),
    ("name: recon test", "name: '...'", "name", "at least one character"),
    ("name: recon test", "name: " + "n" * 201, "name", "at most 200 characters"),
    ("  tool_max_m: 0.2", "  tool_max_m: 0.2\n  base_max_m: 0.04\n  base_rms_m: 0.05",
     "verify.base_rms_m", "≤ base_max_m = 0.04", "base_rms_m: 0.05"),
    ("name: recon test", "name: 42", "name", "string"),
    ("name: recon test", "nmae: recon test", "nmae", "did you mean 'name'"),
    ("  base_position: [0.0, 0.0, 1.5]", "  base_position: [0.0, 0.0, 0.55]", "start.base_position",
     "mission corridor"),
    ("  base_position: [0.0, 0.0, 1.5]", "  base_position: [-1.8, 0.0, 1.5]", "start.base_position",
     "the base's reach at hover"),
    ("  base_position: [0.0, 0.0, 1.5]", "  base_position: [0.0, 0.0, 1.5]\n  tool: {position: [0, 0, 1]}",
     "start.base_position", "not both"),
    ("  yaw: 0.1", "  yaw: north", "start.yaw", "number"),
]


@pytest.mark.parametrize("case", CASES, ids=[f"{i:02d}-" + re.sub(r"\W+", "_", c[2]) for i, c in enumerate(CASES)])
def test_invalid_field(root, case):
    old, new, field, expect = case[:4]
    text = edit(BASE, old, new)
    err = errors(root, text)
    p = find(err, field)
    if len(case) > 4:
        assert p.line == line_of(text, case[4])
    else:
        first = BASE[:BASE.index(old)].count("\n") + 1
        assert first <= p.line < first + len(new.splitlines())
    assert p.file.endswith("m.yaml")
    if expect:
        assert expect in p.expected + " " + p.found, str(p)
    assert str(p).startswith(f"{p.file}:{p.line}: {field}: expected ")


def test_missing_required_fields(root):
    for old, field in [("name: recon test\n", "name"), ("plant: ../plants/am4dof_camera.yaml\n", "plant"),
                       ("  - name: east\n    position: [4.5, 0.0, 1.5]\n", "waypoints[2].name")]:
        new = "" if field != "waypoints[2].name" else "  - position: [4.5, 0.0, 1.5]\n"
        err = errors(root, edit(BASE, old, new))
        p = find(err, field)
        assert "required" in p.expected and p.found == "nothing"
    # start and waypoints
    text = BASE[:BASE.index("start:")] + BASE[BASE.index("limits:"):BASE.index("waypoints:")]
    err = errors(root, text)
    assert {"start", "waypoints"} <= {p.field for p in err.problems}
    # start joints missing on a vehicle with joints; tool orientation missing
    err = errors(root, edit(BASE, "  joints: [0.0, 0.6, -0.3, 0.0]\n", ""))
    assert "required" in find(err, "start.joints").expected
    err = errors(root, edit(BASE, "    rpy: [0.0, 0.2, 0.0]\n", ""))
    assert "orientation" in find(err, "waypoints[0].rpy").expected
    err = errors(root, edit(BASE, "    corridor: {lo: [3.8, -3.0, 0.8], hi: [6.0, 3.0, 3.0]}",
                            "    corridor: {hi: [6.0, 3.0, 3.0]}"))
    assert "required" in find(err, "waypoints[2].corridor.lo").expected


def test_every_joint_outside_its_limits_is_reported(root):
    err = errors(root, edit(BASE, "  joints: [0.0, 0.6, -0.3, 0.0]", "  joints: [2.0, 0.6, -1.9, 9.0]"))
    assert {"start.joints[0]", "start.joints[2]", "start.joints[3]"} <= {p.field for p in err.problems}
    assert "start.joints[1]" not in {p.field for p in err.problems}


def test_start_outside_first_box(root):
    # the first segment starts at the start base: it must be inside its first corridor box
    text = edit(BASE, "    hold_s: 2.0", "    hold_s: 2.0\n    corridor: {lo: [1.0, -3.0, 0.8], hi: [2.2, 3.0, 3.0]}")
    p = find(errors(root, text), "start.base_position")
    assert "first corridor box of waypoint 'west'" in p.expected
    assert p.line == line_of(text, "base_position")


def test_invalid_vehicle_is_reported_with_its_own_lines(root):
    bad = (root / "plants" / "am4dof_camera.yaml").read_text().replace("mass: 2.70", "mass: -2.70")
    (root / "plants" / "broken.yaml").write_text(bad)
    text = edit(BASE, "plant: ../plants/am4dof_camera.yaml", "plant: ../plants/broken.yaml")
    err = errors(root, text)
    p = find(err, "plant")
    assert p.line == 2 and "valid vehicle file" in p.expected
    vp = find(err, "base.mass")
    assert vp.file.endswith("broken.yaml") and vp.line == line_of(bad, "mass: -2.70")
    # vehicle-dependent checks are skipped, the others still run
    err = errors(root, edit(text, "rate_hz: 25", "rate_hz: 0"))
    assert {"plant", "base.mass", "rate_hz"} <= {p.field for p in err.problems}


def test_many_problems_at_once(root):
    text = BASE
    for old, new in [("rate_hz: 25", "rate_hz: 0"), ("  tilt: 0.3", "  tilt: 2"),
                     ("  mode: presolve", "  mode: fast"),
                     ("  joints: [0.0, 0.6, -0.3, 0.0]", "  joints: [0.0, 0.6]"),
                     ("    rpy: [0.0, 0.2, 0.0]", "    rpy: [0.0, 0.2]"),
                     ("  - name: east", "  - name: west")]:
        text = edit(text, old, new)
    err = errors(root, text)
    fields = [p.field for p in err.problems]
    assert {"rate_hz", "limits.tilt", "planner.mode", "start.joints", "waypoints[0].rpy",
            "waypoints[2].name"} <= set(fields)
    assert len(fields) == len(set(fields))
    msg = str(err)
    assert msg.count("\n") == len(err.problems) - 1 and "m.yaml:3: rate_hz: expected" in msg


@pytest.mark.parametrize("text,field", [
    ("- 1\n- 2\n", ""),
    ("just a string\n", ""),
    ("missions: {}\n", "missions"),
    ("missions: []\n", "missions"),
    ("missions: [3]\n", "missions[0]"),
    ("missions: []\nextra: 1\n", "extra"),
    ("defaults: 3\nmissions: []\n", "defaults"),
])
def test_bad_top_level(root, text, field):
    err = errors(root, text)
    assert field in {p.field for p in err.problems}


def test_unreadable_and_malformed_files(root, tmp_path):
    with pytest.raises(MissionError, match="no such file"):
        load_missions(tmp_path / "missing.yaml")
    with pytest.raises(MissionError, match="directory"):
        load_missions(tmp_path)
    p = write(root, "name: x\nwaypoints: [1, 2\n", "broken.yaml")
    with pytest.raises(MissionError) as ei:
        load_missions(p)
    assert ei.value.problems[0].line is not None
    with pytest.raises(MissionError, match="tag"):
        load_missions(write(root, "name: !!python/object:os.system x\n", "tag.yaml"))
    with pytest.raises(MissionError, match="empty"):
        load_missions(write(root, "", "empty.yaml"))
    assert issubclass(MissionError, InputError) and issubclass(MissionError, ValueError)


# ---------------------------------------------------------------------------------- helpers

def test_name_of_200_characters_is_accepted(root):
    """The limit is inclusive: 200 characters load (and name the output folder as they are)."""
    (m,) = load_missions(write(root, edit(BASE, "name: recon test", "name: " + "n" * 200)))
    assert m.name == m.safe_name == "n" * 200


def test_rms_equal_to_max_is_accepted(root):
    text = edit(BASE, "  tool_max_m: 0.2", "  tool_max_m: 0.2\n  base_max_m: 0.05\n  base_rms_m: 0.05")
    (m,) = load_missions(write(root, text))
    assert m.verify.base_rms_m == m.verify.base_max_m == 0.05


@given(st.text(max_size=30) | st.from_regex(r"\.{0,3}[A-Za-z0-9._ /\\é-]{0,12}", fullmatch=True))
@settings(max_examples=100, deadline=None)
def test_safe_name_property(name):
    s = safe_name(name)
    assert all(ch.isascii() and (ch.isalnum() or ch in "._-") for ch in s)
    assert not s.startswith(".") and s not in (".", "..")
    # position by position: the name without its leading dots, each unsafe character → '_'
    rest = name.lstrip(".")
    assert len(s) == len(rest)
    for got, ch in zip(s, rest):
        assert got == (ch if ch.isascii() and (ch.isalnum() or ch in "._-") else "_"), (name, s)


@given(st.tuples(*[st.floats(-4, 4)] * 3))
@settings(max_examples=50, deadline=None)
def test_quat_from_rpy_matches_matrix(rpy):
    x, y, z, w = quat_from_rpy(rpy)
    Rq = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                   [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                   [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    np.testing.assert_allclose(Rq, rpy_matrix(rpy), atol=1e-12)


# ---------------------------------------------------------------------------------- property test

def _not_number():
    return st.one_of(st.text(max_size=5).filter(lambda s: s.strip() != ""), st.booleans(),
                     st.none(), st.lists(st.integers(), max_size=2))


_BAD_FLOAT = st.sampled_from([float("nan"), float("inf"), float("-inf")])
_NONPOS = st.one_of(st.floats(max_value=0, allow_nan=False), _BAD_FLOAT, _not_number())


def _bad_vec(n):
    return st.one_of(
        st.lists(st.floats(-5, 5), min_size=0, max_size=6).filter(lambda v: len(v) != n),
        st.lists(st.floats(-5, 5), min_size=n, max_size=n).flatmap(
            lambda v: st.tuples(st.integers(0, n - 1), _BAD_FLOAT).map(
                lambda iv: [iv[1] if i == iv[0] else x for i, x in enumerate(v)])),
        _not_number().filter(lambda x: not isinstance(x, list)))


def _bad_box():
    return st.one_of(
        st.tuples(st.floats(-5, 5), st.floats(0, 3), st.integers(0, 2)).map(
            lambda t: {"lo": [0.0, 0.0, 0.0], "hi": [t[0] if i == t[2] else 5.0 for i in range(3)]}
            if t[0] <= 0 else {"lo": [0, 0, 0], "hi": [5 if i != t[2] else -t[1] for i in range(3)]}),
        st.just({"lo": [0, 0, 0]}),
        st.just({"lo": [0, 0, 0], "hi": [1, 1, 1], "mid": 0}),
        _not_number().filter(lambda x: x is not None))


_JOINT_LIMITS = [(-1.6, 1.6), (-2.0, 2.0), (-1.8, 1.8), (-2.6, 2.6)]

EDITS = {
    ("name",): st.one_of(st.integers(), st.sampled_from(["", "  ", "...", "."]), st.none()),
    ("plant",): st.one_of(st.integers(), st.sampled_from(["", "../plants/none.yaml", "."])),
    ("rate_hz",): st.one_of(_NONPOS, st.floats(min_value=1000.5, allow_nan=False)),
    ("start", "yaw"): st.one_of(_BAD_FLOAT, _not_number()),
    ("start", "base_position"): _bad_vec(3),
    ("start", "joints"): _bad_vec(4),
    ("start", "joints", 1): st.floats(2.01, 10).map(lambda x: x * (1 if x > 6 else -1)),
    ("limits", "tilt"): st.one_of(st.floats(max_value=0, allow_nan=False),
                                  st.floats(min_value=math.pi / 2, allow_nan=False), _BAD_FLOAT),
    ("limits", "base_velocity"): _NONPOS,
    ("limits", "body_rate"): st.one_of(_NONPOS, st.lists(st.floats(0.1, 3), min_size=4, max_size=5)),
    ("limits", "corridor"): _bad_box(),
    ("planner", "mode"): st.text(max_size=8).filter(lambda s: s not in ("optimal", "presolve")),
    ("planner", "order"): st.one_of(st.integers(max_value=8), st.integers(min_value=21),
                                    st.floats(9.1, 19.9), _not_number()),
    ("planner", "hover_derivatives"): st.one_of(st.integers(max_value=3), st.integers(min_value=5),
                                                _not_number()),
    ("planner", "weights", "yaw"): _NONPOS,
    ("planner", "weights", "joints"): st.one_of(_NONPOS, st.lists(st.floats(0.1, 1), min_size=1,
                                                                  max_size=3)),
    ("verify", "feedforward"): st.text(max_size=8).filter(lambda s: s not in ("none", "velocity", "full")),
    ("verify", "base_max_m"): _NONPOS,
    ("waypoints",): st.one_of(st.just([]), _not_number().filter(lambda x: x != [])),
    ("waypoints", 0, "position"): _bad_vec(3),
    ("waypoints", 1, "quaternion"): st.one_of(
        _bad_vec(4), st.lists(st.floats(-2, 2), min_size=4, max_size=4).filter(
            lambda q: abs(math.sqrt(sum(x * x for x in q)) - 1) > 1e-3)),
    ("waypoints", 2, "rpy"): _bad_vec(3),
    ("waypoints", 0, "hold_s"): st.one_of(st.floats(max_value=-1e-9, allow_nan=False), _BAD_FLOAT,
                                          _not_number()),
    ("waypoints", 1, "gripper"): st.one_of(st.sampled_from(["open", "closed"]), st.text(max_size=6)),
    ("waypoints", 2, "name"): st.sampled_from(["west", "south", "", 3]),
    ("waypoints", 2, "corridor"): _bad_box(),
    ("waypoints", 1, "corridor", 1): _bad_box(),
}


def _set(data, path, value):
    d = data
    for p in path[:-1]:
        d = d[p]
    d[path[-1]] = value


def _fmt(path) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def _unknown_keys():
    from amplan.mission import loader as L
    levels = {(): L.MISSION_KEYS, ("limits",): L.LIMIT_KEYS, ("planner",): L.PLANNER_KEYS,
              ("verify",): L.VERIFY_KEYS, ("start",): L.START_KEYS,
              ("waypoints", 0): L.WAYPOINT_KEYS, ("planner", "weights"): L.WEIGHT_KEYS}
    return st.sampled_from(sorted(levels, key=str)).flatmap(
        lambda where: st.from_regex(r"[a-z][a-z_]{0,10}", fullmatch=True)
        .filter(lambda k: k not in levels[where]).map(lambda k: (where + (k,), 1)))


_EDITS = st.one_of(
    st.sampled_from(sorted(EDITS, key=str)).flatmap(lambda p: EDITS[p].map(lambda v: (p, v))),
    _unknown_keys())


@given(_EDITS)
@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_random_invalid_edit_is_reported_on_its_field(root, edit_):
    path, value = edit_
    data = yaml.safe_load(BASE)
    _set(data, path, value)
    text = yaml.safe_dump(data, sort_keys=False, allow_unicode=True)
    doc = parse_yaml(text, str(root / "tasks" / "prop.yaml"))
    with pytest.raises(MissionError) as ei:
        parse_missions(doc)
    want = _fmt(path)
    fields = [p.field for p in ei.value.problems]
    assert any(f == want or f.startswith(want + ".") or f.startswith(want + "[") for f in fields), \
        f"edit {want} = {value!r}: problems\n{ei.value}"


BOX1 = "      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}"
EAST_BOX = "    corridor: {lo: [3.8, -3.0, 0.8], hi: [6.0, 3.0, 3.0]}"
WEST_RPY = "    rpy: [0.0, 0.2, 0.0]\n    hold_s: 2.0"
TEXTS = [
    # a gap between consecutive boxes, and boxes that only touch (no volume to pass through)
    (BOX1, "      - {lo: [2.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}", "waypoints[1].corridor[1]",
     "a box that overlaps the previous box [0] of the sequence",
     "a gap on x: [-1, 2.2] then [2.5, 5.5]"),
    (BOX1, "      - {lo: [2.2, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}", "waypoints[1].corridor[1]",
     "a box that overlaps the previous box [0] of the sequence",
     "a gap on x: [-1, 2.2] then [2.2, 5.5]"),
    (EAST_BOX, "    corridor: {lo: [7.0, -3.0, 0.8], hi: [9.0, 3.0, 3.0]}", "waypoints[2].corridor",
     "a box that intersects the mission corridor limits.corridor ([-2, -3, 0.5] .. [6, 3, 3.5])",
     "no overlap on x (box [7, -3, 0.8] .. [9, 3, 3])"),
    (EAST_BOX, "    corridor: {lo: [-1.0, -3.0, 3.5], hi: [6.0, 3.0, 4.0]}", "waypoints[2].corridor",
     "a box that intersects the mission corridor limits.corridor ([-2, -3, 0.5] .. [6, 3, 3.5])",
     "no overlap on z (box [-1, -3, 3.5] .. [6, 3, 4])"),
    (BOX1, "      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 0.5]}", "waypoints[1].corridor[1].hi",
     "a box with lo < hi on every axis", None),
    (WEST_RPY, WEST_RPY + "\n    quaternion: [0, 0, 0, 1]", "waypoints[0].quaternion",
     "exactly one of rpy or quaternion", "both"),
    (WEST_RPY, "    hold_s: 2.0", "waypoints[0].rpy",
     "a tool orientation: rpy [roll, pitch, yaw] or quaternion [x, y, z, w]", "nothing"),
    ("  base_position: [0.0, 0.0, 1.5]", "  base_position: [0.0, 0.0, 1.5]\n"
     "  tool: {position: [0, 0, 1]}", "start.base_position",
     "either base_position/yaw/joints or tool (IK), not both", "both 'base_position' and 'tool'"),
    ("  base_position: [0.0, 0.0, 1.5]\n  yaw: 0.1", "  yaw: 0.1\n  tool: {position: [0, 0, 1]}",
     "start.yaw", "either base_position/yaw/joints or tool (IK), not both",
     "both 'yaw' and 'tool'"),
]


@pytest.mark.parametrize("case", TEXTS, ids=[f"{i:02d}-" + re.sub(r"\W+", "_", c[2])
                                            for i, c in enumerate(TEXTS)])
def test_problem_texts(root, case):
    """The words of a problem are the contract users read: expected and found in full."""
    old, new, field, expected, found = case
    p = find(errors(root, edit(BASE, old, new)), field)
    assert p.expected == expected
    if found is not None:
        assert p.found == found


def test_safe_name_examples():
    """Folder names: letters (either case), digits, '.', '_' and '-' kept, anything else '_',
    no leading dot (no hidden folder); a trailing dot stays."""
    assert safe_name("Recon 4DOF/east") == "Recon_4DOF_east"
    assert safe_name("..hidden.v2.") == "hidden.v2."
    assert safe_name("a-b_c.D") == "a-b_c.D"
