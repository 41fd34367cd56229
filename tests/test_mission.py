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


# Each default as README.md documents it (the oracle: the documentation, not the loader's own
# constants): the README line, whitespace-normalized, and the value the mission must then hold.
# (the nearest README.md above this file: mutation runs copy tests/ into mutants/<module>/mutants/)
README = next(d / "README.md" for d in Path(__file__).resolve().parents if (d / "README.md").is_file())
DOCUMENTED_DEFAULTS = [
    ("rate_hz: 20 # > 0 and ≤ 1000; setpoint rate and constraint sampling; default 20",
     lambda m: m.rate_hz, 20.0),
    ("yaw: 0.0 # yaw (rad, default 0),", lambda m: m.start.yaw, 0.0),
    ("corridor: {lo: [x, y, z], hi: [x, y, z]} # optional mission-wide box (m); absent = unbounded",
     lambda m: m.limits.corridor, None),
    ("base_velocity: 1.0 # m/s, > 0, scalar or [vx, vy, vz]; default 1.0",
     lambda m: m.limits.base_velocity.tolist(), [1.0, 1.0, 1.0]),
    ("body_rate: [2.0, 2.0, 1.0] # rad/s, > 0, scalar or 3-vector; default [2, 2, 1]",
     lambda m: m.limits.body_rate.tolist(), [2.0, 2.0, 1.0]),
    ("tilt: 0.35 # rad, |roll|, |pitch| ≤ tilt, in (0, π/2); default 0.35",
     lambda m: m.limits.tilt, 0.35),
    ("mode: optimal # optimal | presolve; default optimal", lambda m: m.planner.mode, "optimal"),
    ("# default 9 (the optimal mode's pieces are degree 9, C⁴)", lambda m: m.planner.order, 9),
    ("hover_derivatives: 4 # integer ≥ 4, ≤ (order − 1) / 2; default 4",
     lambda m: m.planner.hover_derivatives, 4),
    ("kinetic_energy: 0.01 # ≥ 0, s²/m² for position weight 1; default 0.01",
     lambda m: m.planner.objective.kinetic_energy, 0.01),
    ("position: 1.0 # scalar or 3-list; default 1", lambda m: m.planner.weights[:3].tolist(),
     [1.0, 1.0, 1.0]),
    ("yaw: 0.1 # scalar; default 0.1", lambda m: m.planner.weights[3], 0.1),
    ("joints: 0.5 # scalar or k-list; default 0.5", lambda m: m.planner.weights[4:].tolist(),
     [0.5] * 4),
    ("feedforward: full # none | velocity | full; default full",
     lambda m: m.verify.feedforward, "full"),
    ("tool_rms_m: 0.05 # default 0.05, ≤ tool_max_m", lambda m: m.verify.tool_rms_m, 0.05),
    ("tool_max_m: 0.15 # default 0.15", lambda m: m.verify.tool_max_m, 0.15),
    ("base_rms_m: 0.05 # default 0.05, ≤ base_max_m", lambda m: m.verify.base_rms_m, 0.05),
    ("base_max_m: 0.15 # default 0.15", lambda m: m.verify.base_max_m, 0.15),
    ("final_tool_error_m: 0.05 # default 0.05", lambda m: m.verify.final_tool_error_m, 0.05),
    ("`lead_in_s` (default 3 s,", lambda m: m.export.lead_in_s, 3.0),
    ("`tail_s` (default 3 s)", lambda m: m.export.tail_s, 3.0),
    ("`--px4 v1.16` (default;", lambda m: m.export.px4, "v1.16"),
    ("A replayed file cannot know PX4's clock, so both PX4 topics carry **0**",
     lambda m: m.export.px4_timestamp, "zero"),
    ("hold_s: 2.0 # hover time at the waypoint (s), ≥ 0; default 0",
     lambda m: m.waypoints[0].hold_s, 0.0),
    ("# hold; only for a vehicle with a gripper; absent = unchanged",
     lambda m: m.waypoints[0].gripper, None),
    ("# (the whole vehicle stays inside); absent = the mission corridor",
     lambda m: m.waypoints[0].corridor, ()),
]
MINIMAL = """\
name: minimal
plant: ../plants/am4dof_camera.yaml
start:
  base_position: [0, 0, 1.5]
  joints: [0, 0, 0, 0]
waypoints:
  - {name: a, position: [1, 0, 1.5], rpy: [0, 0, 0]}
"""


@pytest.mark.parametrize("doc,got,value", DOCUMENTED_DEFAULTS,
                         ids=[re.sub(r"\W+", "_", d[0])[:40] for d in DOCUMENTED_DEFAULTS])
def test_defaults_are_the_documented_ones(root, doc, got, value):
    """A mission that omits every optional field holds the defaults README.md states."""
    readme = " ".join(README.read_text().split())
    assert doc in readme, f"README no longer says {doc!r}"
    (m,) = load_missions(write(root, MINIMAL))
    assert got(m) == value


def test_defaults_of_an_empty_section_are_those_of_an_absent_one(root):
    """`planner: {}`, `verify: {}` and the like: every field at its default, as without them."""
    (a,) = load_missions(write(root, MINIMAL))
    text = MINIMAL + "limits: {}\nplanner: {weights: {}, objective: {}}\nverify: {}\nexport: {}\n"
    (b,) = load_missions(write(root, text))
    assert b.limits.corridor is None and a.planner.weights.shape == (4 + a.vehicle.k,)
    for doc, got, value in DOCUMENTED_DEFAULTS:
        assert got(b) == got(a) == value, doc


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

# am4dof_camera's base at hover, level (geometry.base_clearance, its oracle by hand): x layout,
# arm 0.25 m, prop radius 0.16 m — at the best yaw the rotor arms are at 45° to the world axes
# and the discs reach 0.25/√2 + 0.16 m on either side; the base box is 0.14 m tall about the
# base origin; less base_clearance's 1 mm a side for its yaw grid.
REACH = np.array([0.25 / math.sqrt(2) + 0.16] * 2 + [0.07]) - 1e-3
WIDE = "[" + ", ".join(f"{2 * r:g}" for r in REACH) + "] m wide on x, y, z"


# the two expected texts of the planner's order checks (several cases each)
HOVER_AT_LEAST_4 = ("an integer ≥ 4 (a hover end needs σ̇ = σ̈ = σ⁽³⁾ = σ⁽⁴⁾ = 0: body rates depend on the jerk, angular accelerations on the snap; the paper's Lemma 1 zeroes only σ̇ and σ̈, which leaves the body rates and torques jumping at the ends)")
ORDER_9_TO_20 = ('an integer in [9, 20] (the hover ends fix 2·(4 + 1) = 10 coefficients: a hover end needs σ̇ = σ̈ = σ⁽³⁾ = σ⁽⁴⁾ = 0: body rates depend on the jerk, angular accelerations on the snap)')


def C(old, new, field, expected, found, line=None, also=()):
    """An edit of BASE and its problem in full: the problem's line is that of `line` (default:
    the first line of `new`); `also`: the fields of the other problems the edit causes."""
    return old, new, field, expected, found, line, also


# The user's contract for bad input: file, line, field, expected and found, every word of it.
CASES = [
    C('rate_hz: 25', 'rate_hz: fast', 'rate_hz', 'a rate in (0, 1000] Hz', "string 'fast'"),
    C('rate_hz: 25', 'rate_hz: 0', 'rate_hz', 'a rate in (0, 1000] Hz', '0'),
    C('rate_hz: 25', 'rate_hz: -3', 'rate_hz', 'a rate in (0, 1000] Hz', '-3'),
    C('rate_hz: 25', 'rate_hz: .inf', 'rate_hz', 'a finite rate in (0, 1000] Hz', 'inf'),
    C('    hold_s: 2.0', '    hodl_s: 2.0', 'waypoints[0].hodl_s',
      "one of the keys ['name', 'position', 'rpy', 'quaternion', 'hold_s', 'gripper', 'corridor'] (did you mean 'hold_s'?)",
      "unknown key 'hodl_s'"),
    C('  tilt: 0.3', '  tlt: 0.3', 'limits.tlt',
      "one of the keys ['corridor', 'base_velocity', 'body_rate', 'tilt'] (did you mean 'tilt'?)",
      "unknown key 'tlt'"),
    C('    position: [1.7, 0.0, 1.5]', '    position: [1.7, .nan, 1.5]',
      'waypoints[0].position[1]', 'a finite number', 'nan'),
    C('    position: [1.7, 0.0, 1.5]', '    position: [1.7, 0.0]', 'waypoints[0].position',
      'a list of 3 items', '2 items'),
    C('    position: [1.7, 0.0, 1.5]', '    position: here', 'waypoints[0].position', 'a list',
      "string 'here'"),
    C('    hold_s: 2.0', '    hold_s: -1', 'waypoints[0].hold_s', 'a number ≥ 0', '-1'),
    C('    hold_s: 2.0', '    hold_s: .inf', 'waypoints[0].hold_s', 'a finite number ≥ 0', 'inf'),
    C('    rpy: [0.0, 0.2, 0.0]', '    rpy: [0.0, 0.2]', 'waypoints[0].rpy', 'a list of 3 items',
      '2 items'),
    C('    rpy: [0.0, 0.2, 0.0]', '    quaternion: [0, 0, 0, 2]', 'waypoints[0].quaternion',
      'a unit quaternion [x, y, z, w] (norm 1 ± 1e-6)', 'norm 2'),
    C('    rpy: [0.0, 0.2, 0.0]', '    quaternion: [0, 0, 0, 0]', 'waypoints[0].quaternion',
      'a unit quaternion [x, y, z, w] (norm 1 ± 1e-6)', 'norm 0'),
    C('    rpy: [0.0, 0.2, 0.0]', '    rpy: [0, 0, 0]\n    quaternion: [0, 0, 0, 1]',
      'waypoints[0].quaternion', 'exactly one of rpy or quaternion', 'both',
      line='quaternion: [0, 0, 0, 1]'),
    C('  joints: [0.0, 0.6, -0.3, 0.0]', '  joints: [0.0, 0.6, -0.3]', 'start.joints',
      "a list of 4 joint values ['shoulder_pitch', 'elbow_pitch', 'wrist_pitch', 'wrist_roll']",
      'a list of 3'),
    C('  joints: [0.0, 0.6, -0.3, 0.0]', '  joints: [0.0, 0.6, -0.3, 3.0]', 'start.joints[3]',
      "joint 'wrist_roll' within its limits [-2.6, 2.6]", '3'),
    C('  joints: [0.0, 0.6, -0.3, 0.0]', '  joints: [-1.7, 0.6, -0.3, 0.0]', 'start.joints[0]',
      "joint 'shoulder_pitch' within its limits [-1.6, 1.6]", '-1.7'),
    C('    hold_s: 2.0', '    gripper: open', 'waypoints[0].gripper',
      "no gripper command (vehicle 'am4dof_camera' has no gripper)", 'gripper: open'),
    C('  corridor: {lo: [-2.0, -3.0, 0.5], hi: [6.0, 3.0, 3.5]}',
      '  corridor: {lo: [-2.0, 3.0, 0.5], hi: [6.0, 3.0, 3.5]}', 'limits.corridor.hi',
      'a box with lo < hi on every axis', 'lo.y = 3 ≥ hi.y = 3'),
    C('  corridor: {lo: [-2.0, -3.0, 0.5], hi: [6.0, 3.0, 3.5]}',
      '  corridor: {lo: [-2.0, -3.0, 0.5], hi: [6.0, 3.0]}', 'limits.corridor.hi',
      'a list of 3 items', '2 items'),
    C('  corridor: {lo: [-2.0, -3.0, 0.5], hi: [6.0, 3.0, 3.5]}',
      '  corridor: {lo: [-2.0, -3.0, 0.5]}', 'limits.corridor.hi', 'this required field',
      'nothing'),
    C('  corridor: {lo: [-2.0, -3.0, 0.5], hi: [6.0, 3.0, 3.5]}',
      '  corridor: {lo: [-2.0, -3.0, 0.5], hi: [6.0, 3.0, 0.6]}', 'limits.corridor',
      f'a corridor at least {WIDE} (the base with its rotors must fit at hover, at its best yaw)',
      'width 0.1 m on z'),
    C('      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}',
      '      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 0.5]}', 'waypoints[1].corridor[1].hi',
      'a box with lo < hi on every axis', 'lo.z = 0.8 ≥ hi.z = 0.5'),
    C('      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}',
      '      - {lo: [2.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}', 'waypoints[1].corridor[1]',
      'a box that overlaps the previous box [0] of the sequence',
      'a gap on x: [-1, 2.2] then [2.5, 5.5]'),
    C('      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}',
      '      - {lo: [1.9, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}', 'waypoints[1].corridor[1]',
      f'an overlap with the previous box [0] at least {WIDE} (the base must pass from one box to the next inside both)',
      'overlap 0.3 m wide on x'),
    C('      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}',
      '      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -2.5, 3.0]}', 'waypoints[1].corridor[1]',
      f'a box (clipped to the mission corridor) at least {WIDE} (the base with its rotors must fit at hover, at its best yaw)',
      'width 0.5 m on y'),
    C('    corridor: {lo: [3.8, -3.0, 0.8], hi: [6.0, 3.0, 3.0]}',
      '    corridor: {lo: [7.0, -3.0, 0.8], hi: [9.0, 3.0, 3.0]}', 'waypoints[2].corridor',
      'a box that intersects the mission corridor limits.corridor ([-2, -3, 0.5] .. [6, 3, 3.5])',
      'no overlap on x (box [7, -3, 0.8] .. [9, 3, 3])'),
    C('    corridor: {lo: [3.8, -3.0, 0.8], hi: [6.0, 3.0, 3.0]}',
      '    corridor: {lo: [5.5, -3.0, 0.8], hi: [9.0, 3.0, 3.0]}', 'waypoints[2].corridor',
      f'a box (clipped to the mission corridor) at least {WIDE} (the base with its rotors must fit at hover, at its best yaw)',
      'width 0.5 m on x'),
    C('    corridor: {lo: [3.8, -3.0, 0.8], hi: [6.0, 3.0, 3.0]}', '    corridor: []',
      'waypoints[2].corridor', 'a list of at least 1 items', '0 items'),
    C('  - name: east', '  - name: west', 'waypoints[2].name',
      'unique waypoint names within the mission', "'west' again (first at waypoints[0])"),
    C('  - name: east', "  - name: ''", 'waypoints[2].name', 'a non-empty string', "string ''"),
    C('  tilt: 0.3', '  tilt: 1.6', 'limits.tilt', 'a tilt angle in (0, π/2) rad', '1.6'),
    C('  tilt: 0.3', '  tilt: 0', 'limits.tilt', 'a tilt angle in (0, π/2) rad', '0'),
    C('  tilt: 0.3', '  tilt: -0.2', 'limits.tilt', 'a tilt angle in (0, π/2) rad', '-0.2'),
    C('  base_velocity: [1.0, 1.0, 0.5]', '  base_velocity: [1.0, 0.0, 0.5]',
      'limits.base_velocity[1]', 'a number > 0', '0.0'),
    C('  base_velocity: [1.0, 1.0, 0.5]', '  base_velocity: [1.0, 1.0]', 'limits.base_velocity',
      'a list of 3 items', '2 items'),
    C('  body_rate: 1.5', '  body_rate: -1', 'limits.body_rate',
      'a number > 0 or a list of 3 numbers > 0 (rad/s)', '-1'),
    C('  body_rate: 1.5', '  body_rate: true', 'limits.body_rate',
      'a number > 0 or a list of 3 numbers > 0 (rad/s)', 'boolean true'),
    C('  hover_derivatives: 4', '  hover_derivatives: 5', 'planner.hover_derivatives',
      'at most (order − 1)/2 = 4 for order 9 (the 2·(h + 1) endpoint conditions must fit the order + 1 coefficients)',
      '5'),
    *[C('  hover_derivatives: 4', f'  hover_derivatives: {h}', 'planner.hover_derivatives',
        HOVER_AT_LEAST_4, h) for h in ('2', '3')],
    *[C('  order: 9', f'  order: {m}', 'planner.order', ORDER_9_TO_20, m)
      for m in ('7', '3', '9.5', '21')],
    C('  mode: presolve', '  mode: optimol', 'planner.mode',
      "one of ['optimal', 'presolve'] (did you mean 'optimal'?)", "string 'optimol'"),
    C('joints: [0.5, 0.5, 0.4, 0.3]}', 'joints: [0.5, 0.5, 0.4]}', 'planner.weights.joints',
      "a number > 0 or a list of 4 numbers > 0 ['shoulder_pitch', 'elbow_pitch', 'wrist_pitch', 'wrist_roll']",
      'a list of 3'),
    C('weights: {position: [1.0, 1.0, 2.0]', 'weights: {position: [1.0, -1.0, 2.0]',
      'planner.weights.position[1]', 'a number > 0', '-1.0'),
    C('yaw: 0.2, joints', 'yaw: 0, joints', 'planner.weights.yaw', 'a number > 0', '0'),
    C('  feedforward: velocity', '  feedforward: ful', 'verify.feedforward',
      "one of ['none', 'velocity', 'full'] (did you mean 'full'?)", "string 'ful'"),
    C('  tool_max_m: 0.2', '  tool_max_m: 0.01', 'verify.tool_rms_m',
      'tool_rms_m ≤ tool_max_m = 0.01', '0.05', line='verify:'),
    C('  tool_max_m: 0.2', '  tool_max_m: -0.2', 'verify.tool_max_m', 'a number > 0', '-0.2'),
    C('  tool_max_m: 0.2', '  tool_maxm: 0.2', 'verify.tool_maxm',
      "one of the keys ['feedforward', 'tool_rms_m', 'tool_max_m', 'base_rms_m', 'base_max_m', 'final_tool_error_m'] (did you mean 'tool_max_m'?)",
      "unknown key 'tool_maxm'"),
    C('plant: ../plants/am4dof_camera.yaml', 'plant: ../plants/nope.yaml', 'plant',
      'a readable, valid vehicle file', 'no such file ({plants}/nope.yaml)'),
    C('plant: ../plants/am4dof_camera.yaml', 'plant: 3', 'plant', 'a vehicle file path (string)',
      '3'),
    C('name: recon test', "name: '...'", 'name',
      'a name with at least one character of [A-Za-z0-9_-] (it names the output folder)',
      "string '...'"),
    C('name: recon test',
      'name: ' + 'n' * 201,
      'name', 'a name of at most 200 characters', '201 characters'),
    C('  tool_max_m: 0.2', '  tool_max_m: 0.2\n  base_max_m: 0.04\n  base_rms_m: 0.05',
      'verify.base_rms_m', 'base_rms_m ≤ base_max_m = 0.04', '0.05', line='base_rms_m: 0.05'),
    C('name: recon test', 'name: 42', 'name', 'a non-empty string', '42'),
    C('name: recon test', 'nmae: recon test', 'nmae',
      "one of the keys ['name', 'plant', 'rate_hz', 'start', 'limits', 'planner', 'verify', 'export', 'waypoints'] (did you mean 'name'?)",
      "unknown key 'nmae'", also=('name',)),
    C('  base_position: [0.0, 0.0, 1.5]', '  base_position: [0.0, 0.0, 0.55]',
      'start.base_position',
      "a base position inside the mission corridor limits.corridor"
      f" shrunk by the base's reach at hover: z in [{0.5 + REACH[2]:g}, {3.5 - REACH[2]:g}]",
      '[0, 0, 0.55]'),
    C('  base_position: [0.0, 0.0, 1.5]', '  base_position: [-1.8, 0.0, 1.5]',
      'start.base_position',
      "a base position inside the mission corridor limits.corridor"
      f" shrunk by the base's reach at hover: x in [{-2 + REACH[0]:g}, {6 - REACH[0]:g}]",
      '[-1.8, 0, 1.5]'),
    C('  base_position: [0.0, 0.0, 1.5]',
      '  base_position: [0.0, 0.0, 1.5]\n  tool: {position: [0, 0, 1]}', 'start.base_position',
      'either base_position/yaw/joints or tool (IK), not both', "both 'base_position' and 'tool'"),
    C('  yaw: 0.1', '  yaw: north', 'start.yaw', 'a number', "string 'north'"),
    C('rate_hz: 25', 'rate_hz: 1000.5', 'rate_hz', 'a rate in (0, 1000] Hz', '1000.5'),
    C('  base_velocity: [1.0, 1.0, 0.5]', '  base_velocity: 0', 'limits.base_velocity',
      'a number > 0 or a list of 3 numbers > 0 (m/s)', '0'),
    C('  base_velocity: [1.0, 1.0, 0.5]', '  base_velocity: fast', 'limits.base_velocity',
      'a number > 0 or a list of 3 numbers > 0 (m/s)', "string 'fast'"),
    C('weights: {position: [1.0, 1.0, 2.0]', 'weights: {position: -1', 'planner.weights.position',
      'a number > 0 or a list of 3 numbers > 0 (dimensionless)', '-1'),
    C('joints: [0.5, 0.5, 0.4, 0.3]}', 'joints: 0}', 'planner.weights.joints',
      'a number > 0 or a list of k numbers > 0 (one per joint)', '0'),
    C('joints: [0.5, 0.5, 0.4, 0.3]}', 'joints: [0.5, 0.5, 0.4, -0.3]}',
      'planner.weights.joints[3]', 'a number > 0', '-0.3'),
    C('  weights: {position', '  objective: {kinetic_energy: -0.01}\n  weights: {position',
      'planner.objective.kinetic_energy', 'a number ≥ 0', '-0.01'),
    C('  weights: {position', '  objective: 3\n  weights: {position', 'planner.objective',
      'a mapping', '3'),
    C('  weights: {position: [1.0, 1.0, 2.0], yaw: 0.2, joints: [0.5, 0.5, 0.4, 0.3]}',
      '  weights: [1, 2]', 'planner.weights', 'a mapping', 'a list of 2'),
    C('  tilt: 0.3', '  tilt: 1.5707963267948966', 'limits.tilt', 'a tilt angle in (0, π/2) rad',
      '1.5707963267948966'),
    C('  corridor: {lo: [-2.0, -3.0, 0.5], hi: [6.0, 3.0, 3.5]}',
      '  corridor: {lo: [7.0, -3.0, 4.0], hi: [6.0, 3.0, 3.5]}', 'limits.corridor.hi',
      'a box with lo < hi on every axis', 'lo.x = 7 ≥ hi.x = 6'),
    C('  corridor: {lo: [-2.0, -3.0, 0.5], hi: [6.0, 3.0, 3.5]}',
      '  corridor: {lo: [-2.0, -3.0, 0.5], hi: [6.0, 3.0, 3.5], mid: 1}', 'limits.corridor.mid',
      "one of the keys ['lo', 'hi']", "unknown key 'mid'"),
    C('  corridor: {lo: [-2.0, -3.0, 0.5], hi: [6.0, 3.0, 3.5]}',
      '  corridor: {lo: [-2.0, -3.0, 0.5], hi: [-1.5, -2.8, 3.5]}', 'limits.corridor',
      f'a corridor at least {WIDE} (the base with its rotors must fit at hover, at its best yaw)',
      'width 0.5 m on x'),
    C('  corridor: {lo: [-2.0, -3.0, 0.5], hi: [6.0, 3.0, 3.5]}', '  corridor: [1, 2]',
      'limits.corridor', 'a mapping', 'a list of 2'),
    C('limits:\n', 'limits: 3\nold_limits:\n', 'limits', 'a mapping', '3'),
    C('planner:\n', 'planner: 3\nold_planner:\n', 'planner', 'a mapping', '3'),
    C('verify:\n', 'verify: 3\nold_verify:\n', 'verify', 'a mapping', '3'),
    C('  tool_max_m: 0.2', '  tool_max_m: 0.2\n  final_tool_error_m: 0',
      'verify.final_tool_error_m', 'a number > 0', '0', line='final_tool_error_m: 0'),
    C('  tool_max_m: 0.2', '  tool_max_m: 0.2\n  base_max_m: .nan', 'verify.base_max_m',
      'a finite number > 0', 'nan', line='base_max_m: .nan'),
    C('start:\n', 'export: {lead_in_s: 3600.5}\nstart:\n', 'export.lead_in_s',
      'a number in [0, 3600]', '3600.5'),
    C('start:\n', 'export: {tail_s: -1}\nstart:\n', 'export.tail_s', 'a number in [0, 3600]',
      '-1'),
    C('start:\n', 'export: {px4: v1.17}\nstart:\n', 'export.px4',
      "one of ['v1.14', 'v1.15', 'v1.16'] (did you mean 'v1.16'?)", "string 'v1.17'"),
    C('start:\n', 'export: {px4_timestamp: now}\nstart:\n', 'export.px4_timestamp',
      "one of ['zero', 'stamp']", "string 'now'"),
    C('start:\n', 'export: {lead: 1}\nstart:\n', 'export.lead',
      "one of the keys ['lead_in_s', 'tail_s', 'px4', 'px4_timestamp'] (did you mean 'lead_in_s'?)",
      "unknown key 'lead'"),
    C('start:\n', 'export: [1]\nstart:\n', 'export', 'a mapping', 'a list of 1'),
    C('  base_position: [0.0, 0.0, 1.5]\n', '', 'start.base_position',
      "this required field (or a start tool pose 'tool')", 'nothing', line='start:'),
    C('  base_position: [0.0, 0.0, 1.5]', '  base_position: [0.0, 0.0]', 'start.base_position',
      'a list of 3 items', '2 items'),
    C('  joints: [0.0, 0.6, -0.3, 0.0]', '  joints: 0.5', 'start.joints',
      "a list of 4 joint values ['shoulder_pitch', 'elbow_pitch', 'wrist_pitch', 'wrist_roll']",
      '0.5'),
    C('  joints: [0.0, 0.6, -0.3, 0.0]', '  joints: [0.0, 0.6, -0.3, x]', 'start.joints[3]',
      'a number', "string 'x'"),
    C('  joints: [0.0, 0.6, -0.3, 0.0]', '  joints: [2.0, 0.6, -0.3, 3.0]', 'start.joints[3]',
      "joint 'wrist_roll' within its limits [-2.6, 2.6]", '3', also=('start.joints[0]',)),
    C('start:\n  base_position: [0.0, 0.0, 1.5]\n  yaw: 0.1\n  joints: [0.0, 0.6, -0.3, 0.0]',
      'start:\n  tool: {position: [0, 0, 1], rpy: [0, 0]}', 'start.tool.rpy', 'a list of 3 items',
      '2 items', line='tool: {position: [0, 0, 1], rpy: [0, 0]}'),
    C('start:\n  base_position: [0.0, 0.0, 1.5]\n  yaw: 0.1\n  joints: [0.0, 0.6, -0.3, 0.0]',
      'start:\n  tool: {position: [0, 1], rpy: [0, 0, 0]}', 'start.tool.position',
      'a list of 3 items', '2 items', line='tool: {position: [0, 1], rpy: [0, 0, 0]}'),
    C('start:\n  base_position: [0.0, 0.0, 1.5]\n  yaw: 0.1\n  joints: [0.0, 0.6, -0.3, 0.0]',
      'start:\n  tool: {rpy: [0, 0, 0]}', 'start.tool.position', 'this required field', 'nothing',
      line='tool: {rpy: [0, 0, 0]}'),
    C('start:\n  base_position: [0.0, 0.0, 1.5]\n  yaw: 0.1\n  joints: [0.0, 0.6, -0.3, 0.0]',
      'start:\n  tool: {position: [0, 0, 1]}', 'start.tool.rpy',
      'a tool orientation: rpy [roll, pitch, yaw] or quaternion [x, y, z, w]', 'nothing',
      line='tool: {position: [0, 0, 1]}'),
    C('start:\n  base_position: [0.0, 0.0, 1.5]\n  yaw: 0.1\n  joints: [0.0, 0.6, -0.3, 0.0]',
      'start:\n  tool: [0, 0, 1]', 'start.tool', 'a mapping', 'a list of 3',
      line='tool: [0, 0, 1]'),
    C('start:\n  base_position: [0.0, 0.0, 1.5]\n  yaw: 0.1\n  joints: [0.0, 0.6, -0.3, 0.0]',
      'start:\n  tool: {position: [0, 0, 1], quaternion: [0, 0, 0, 1], rpy: [0, 0, 0]}',
      'start.tool.quaternion', 'exactly one of rpy or quaternion', 'both',
      line='tool: {position: [0, 0, 1], quaternion: [0, 0, 0, 1], rpy: [0, 0, 0]}'),
    C('start:\n  base_position: [0.0, 0.0, 1.5]\n  yaw: 0.1\n  joints: [0.0, 0.6, -0.3, 0.0]',
      'start:\n  tool: {position: [0, 0, 1], rpy: [0, 0, 0]}\n  joints: [0.0, 0.6, -0.3, 0.0]',
      'start.joints', 'either base_position/yaw/joints or tool (IK), not both',
      "both 'joints' and 'tool'", line='joints: [0.0, 0.6, -0.3, 0.0]'),
    C('start:\n  base_position', 'start: [1]\nold_start:\n  base_position', 'start', 'a mapping',
      'a list of 1'),
    C('  - name: west\n', '  - 3\n  - name: west\n', 'waypoints[0]', 'a mapping', '3'),
    C('      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}', '      - [1, 2]',
      'waypoints[1].corridor[1]', 'a mapping', 'a list of 2'),
    C('      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}',
      '      - {lo: [0.5, -3.0, 3.1], hi: [5.5, -1.2, 3.4]}', 'waypoints[1].corridor[1]',
      'a box that overlaps the previous box [0] of the sequence',
      'a gap on z: [0.8, 3] then [3.1, 3.4]'),
    C('      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}',
      '      - {lo: [0.5, -3.0, 2.9], hi: [5.5, -1.2, 3.5]}', 'waypoints[1].corridor[1]',
      f'an overlap with the previous box [0] at least {WIDE} (the base must pass from one box to the next inside both)',
      'overlap 0.1 m wide on z'),
    C('    corridor: {lo: [3.8, -3.0, 0.8], hi: [6.0, 3.0, 3.0]}',
      '    corridor: {lo: [3.8, 3.0, 0.8], hi: [6.0, 4.0, 3.0]}', 'waypoints[2].corridor',
      'a box that intersects the mission corridor limits.corridor ([-2, -3, 0.5] .. [6, 3, 3.5])',
      'no overlap on y (box [3.8, 3, 0.8] .. [6, 4, 3])'),
    C('    hold_s: 2.0',
      '    hold_s: 2.0\n    corridor: {lo: [1.0, -3.0, 0.8], hi: [2.2, 3.0, 3.0]}',
      'start.base_position',
      "a base position inside the first corridor box of waypoint 'west'"
      f" shrunk by the base's reach at hover: x in [{1 + REACH[0]:g}, {2.2 - REACH[0]:g}]",
      '[0, 0, 1.5]', line='base_position: [0.0, 0.0, 1.5]'),
    C('    rpy: [0.0, 0.2, 3.14]', '    rpy: [0.0, 0.2, 3.14]\n    gripper: shut',
      'waypoints[2].gripper', "one of ['open', 'closed']", "string 'shut'", line='gripper: shut'),
    C('waypoints:\n', 'waypoints: []\nold_waypoints:\n', 'waypoints', 'a list of at least 1 items',
      '0 items'),
    C('waypoints:\n', 'waypoints: 3\nold_waypoints:\n', 'waypoints', 'a list', '3'),
    C('  - name: east', '  - name: 5', 'waypoints[2].name', 'a non-empty string', '5'),
    C('name: recon test', 'name: "a\\tb"', 'name', 'a non-empty string of printable characters',
      "string 'a\\tb' (character U+0009)"),
]


@pytest.mark.parametrize("case", CASES, ids=[f"{i:02d}-" + re.sub(r"\W+", "_", c[2]) for i, c in enumerate(CASES)])
def test_invalid_field(root, case):
    old, new, field, expected, found, line, also = case
    text = edit(BASE, old, new)
    err = errors(root, text)
    mine = [p for p in err.problems if p.field == field]
    assert len(mine) == 1, f"{field}: {err}"
    p = mine[0]
    want = line_of(text, line) if line else BASE[:BASE.index(old)].count("\n") + 1
    found = found.format(plants=root / "plants")
    assert str(p) == f"{root / 'tasks' / 'm.yaml'}:{want}: {field}: expected {expected}, found {found}"
    assert (p.file, p.line, p.expected, p.found) == (str(root / "tasks" / "m.yaml"), want, expected,
                                                     found)
    others = {q.field for q in err.problems if q is not p and not q.field.startswith("old_")}
    assert others == set(also), str(err)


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


_TOP = "a mission (a mapping) or a mapping with a missions: list"


@pytest.mark.parametrize("text,problems", [
    ("- 1\n- 2\n", [(1, "", _TOP, "a list of 2")]),
    ("just a string\n", [(1, "", _TOP, "plain text (13 characters), not YAML data")]),
    ("missions: {}\n", [(1, "missions", "a list", "a mapping with keys []")]),
    ("missions: []\n", [(1, "missions", "a list of at least 1 items", "0 items")]),
    ("missions: [3]\n", [(1, "missions[0]", "a mission (a mapping)", "3")]),
    ("missions: []\nextra: 1\n", [(2, "extra", "one of the keys ['missions', 'defaults']",
                                   "unknown key 'extra'"),
                                  (1, "missions", "a list of at least 1 items", "0 items")]),
    ("defaults: 3\nmissions: []\n", [(1, "defaults", "a mapping of mission fields", "3"),
                                     (2, "missions", "a list of at least 1 items", "0 items")]),
])
def test_bad_top_level(root, text, problems):
    """Every problem of a file that is not a mission, in full (file, line, field, expected,
    found)."""
    err = errors(root, text)
    f = str(root / "tasks" / "m.yaml")
    assert [(p.file, p.line, p.field, p.expected, p.found) for p in err.problems] == \
        [(f, *q) for q in problems]


def test_defaults_in_a_single_mission_file(root):
    """One problem for one fault: not also "unknown key 'defaults'"."""
    err = errors(root, edit(BASE, "rate_hz: 25\n", "rate_hz: 25\ndefaults: {tilt: 0.3}\n"))
    assert [(p.line, p.field, p.expected, p.found) for p in err.problems] == [
        (4, "defaults", "defaults only together with a missions: list",
         "defaults in a single-mission file")]


def _entry(name: str, plant: str = "quad_boom") -> str:
    return (f"  - name: {name}\n    plant: ../plants/{plant}.yaml\n"
            "    start: {base_position: [0, 0, 1.5]}\n"
            "    waypoints: [{name: a, position: [1, 0, 1.5], rpy: [0, 0.3, 0]}]\n")


def test_duplicate_mission_names_in_full(root):
    text = "missions:\n" + _entry("same") + _entry("same") + _entry("sa/me") + _entry("sa_me")
    err = errors(root, text)
    assert [(p.line, p.field, p.expected, p.found) for p in err.problems] == [
        (6, "missions[1].name", "unique mission names within the file",
         "'same' again (first at missions[0])"),
        (14, "missions[3].name", "mission names giving distinct output folders",
         "'sa_me' → outputs/sa_me, as missions[2]")]


def test_a_bad_vehicle_shared_by_missions_is_reported_once(root):
    """Two missions naming one invalid vehicle file: its problems once, at the vehicle file's
    own lines; each mission's `plant` says why."""
    boom = (root / "plants" / "quad_boom.yaml").read_text()
    (root / "plants" / "weak.yaml").write_text(edit(boom, "mass: 2.80", "mass: -2.8"))
    err = errors(root, "missions:\n" + _entry("a", "weak") + _entry("b", "weak"))
    why = "an invalid vehicle file (1 problem(s), listed with their own file:line)"
    assert [(Path(p.file).name, p.line, p.field, p.expected, p.found) for p in err.problems] == [
        ("m.yaml", 3, "missions[0].plant", "a readable, valid vehicle file", why),
        ("weak.yaml", line_of(boom, "mass: 2.80"), "base.mass", "a number > 0", "-2.8"),
        ("m.yaml", 7, "missions[1].plant", "a readable, valid vehicle file", why)]


def test_a_vehicle_file_that_is_not_yaml_is_reported_once(root):
    (root / "plants" / "garbled.yaml").write_text("name: [1, 2\n")
    err = errors(root, "missions:\n" + _entry("a", "garbled") + _entry("b", "garbled"))
    plant = root / "plants" / "garbled.yaml"
    yaml_says = "did not find expected ',' or ']'"
    assert [(p.file, p.line, p.field, p.expected, p.found) for p in err.problems] == [
        (str(root / "tasks" / "m.yaml"), 3, "missions[0].plant", "a readable, valid vehicle file",
         f"{yaml_says} ({plant})"),
        (str(plant), 2, "", "valid YAML", yaml_says),
        (str(root / "tasks" / "m.yaml"), 7, "missions[1].plant", "a readable, valid vehicle file",
         f"{yaml_says} ({plant})")]


def test_checks_without_a_vehicle(root):
    """With an invalid vehicle file the vehicle's size and joint count are unknown: the start is
    checked against the corridor alone (no reach), joint values and weights as plain numbers."""
    text = edit(BASE, "plant: ../plants/am4dof_camera.yaml", "plant: ../plants/nope.yaml")
    plant = ("plant", "a readable, valid vehicle file",
             f"no such file ({root / 'plants' / 'nope.yaml'})")
    bad = edit(text, "joints: [0.0, 0.6, -0.3, 0.0]", "joints: [0.0, x]")
    bad = edit(bad, "joints: [0.5, 0.5, 0.4, 0.3]}", "joints: [0.5, -1]}")
    bad = edit(bad, "hi: [5.5, -1.2, 3.0]}", "hi: [5.5, -2.9, 3.0]}")  # 0.1 m wide: unchecked
    assert [(p.field, p.expected, p.found) for p in errors(root, bad).problems] == [
        plant, ("start.joints[1]", "a number", "string 'x'"),
        ("planner.weights.joints[1]", "a number > 0", "-1")]
    for base, axis in (("[0.0, 0.0, 0.4]", "z in [0.5, 3.5]"), ("[6.1, 0.0, 1.5]", "x in [-2, 6]")):
        bad = edit(text, "  base_position: [0.0, 0.0, 1.5]", f"  base_position: {base}")
        assert [(p.field, p.expected, p.found) for p in errors(root, bad).problems] == [
            plant, ("start.base_position", "a base position inside the mission corridor "
                    f"limits.corridor: {axis}", base.replace(".0", ""))]
    # joint values and weights as lists of any length, a start inside the corridor: only `plant`
    text = edit(edit(edit(BASE, "plant: ../plants/am4dof_camera.yaml", "plant: ../plants/nope.yaml"),
                     "joints: [0.0, 0.6, -0.3, 0.0]", "joints: [0.0]"),
                "joints: [0.5, 0.5, 0.4, 0.3]}", "joints: [0.5]}")
    assert [p.field for p in errors(root, text).problems] == ["plant"]


def test_a_waypoint_box_without_a_mission_corridor(root):
    text = edit(BASE, "  corridor: {lo: [-2.0, -3.0, 0.5], hi: [6.0, 3.0, 3.5]}\n", "")
    (m,) = load_missions(write(root, text))
    assert m.limits.corridor is None
    np.testing.assert_allclose(m.waypoints[2].corridor[0].hi, [6.0, 3.0, 3.0])  # as written
    err = errors(root, edit(text, "hi: [6.0, 3.0, 3.0]}", "hi: [6.0, 3.0, 0.9]}"))
    p = find(err, "waypoints[2].corridor")
    assert (p.expected, p.found) == (f"a box at least {WIDE} (the base with its rotors must fit "
                                     "at hover, at its best yaw)", "width 0.1 m on z")


def test_waypoint_boxes_are_clipped_to_the_mission_corridor(root):
    text = edit(BASE, "- {lo: [-1.0, -3.0, 0.8], hi: [2.2, 1.0, 3.0]}",
                "- {lo: [-9.0, -9.0, 0.8], hi: [2.2, 1.0, 9.0]}")
    (m,) = load_missions(write(root, text))
    box = m.waypoints[1].corridor[0]
    assert box.lo.tolist() == [-2.0, -3.0, 0.8] and box.hi.tolist() == [2.2, 1.0, 3.5]


def test_values_on_the_boundaries_are_accepted(root):
    """Every bound the README states inclusive: joints at their limits, 1000 Hz, order 20 with
    hover_derivatives (20 − 1) // 2 = 9, lead-in and tail 0 s and 3600 s, tilt just below π/2."""
    text = edit(BASE, "joints: [0.0, 0.6, -0.3, 0.0]", "joints: [-1.6, 2.0, -1.8, 2.6]")
    text = edit(text, "rate_hz: 25", "rate_hz: 1000")
    text = edit(text, "  order: 9\n  hover_derivatives: 4", "  order: 20\n  hover_derivatives: 9")
    text = edit(text, "  tilt: 0.3", "  tilt: 1.5707963267948963")
    text = edit(text, "start:\n", "export: {lead_in_s: 0, tail_s: 3600}\nstart:\n")
    (m,) = load_missions(write(root, text))
    assert m.start.joints.tolist() == [-1.6, 2.0, -1.8, 2.6] and m.rate_hz == 1000.0
    assert (m.planner.order, m.planner.hover_derivatives) == (20, 9)
    assert (m.export.lead_in_s, m.export.tail_s) == (0.0, 3600.0)
    assert m.limits.tilt == 1.5707963267948963
    (m,) = load_missions(write(root, edit(text, "lead_in_s: 0, tail_s: 3600",
                                          "lead_in_s: 3600, tail_s: 0, px4: v1.14, "
                                          "px4_timestamp: stamp")))
    assert (m.export.lead_in_s, m.export.tail_s, m.export.px4, m.export.px4_timestamp) == \
        (3600.0, 0.0, "v1.14", "stamp")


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


def test_an_unreadable_mission_file_is_one_problem(tmp_path):
    with pytest.raises(MissionError) as ei:
        load_missions(tmp_path / "missing.yaml")
    (p,) = ei.value.problems
    assert (p.file, p.line, p.field, p.expected, p.found) == (
        str(tmp_path / "missing.yaml"), None, "", "a readable mission file", "no such file")
    assert ei.value.exit_code == 2


def test_a_value_of_another_type_than_its_default_replaces_it(root):
    """defaults are merged key by key only where both sides are mappings: a mission's scalar or
    list replaces a default mapping (and is then checked, at the mission's own line), and a
    mapping replaces a default scalar."""
    text = """\
defaults:
  plant: ../plants/quad_boom.yaml
  limits: {tilt: 0.3}
  start: 3
missions:
  - name: a
    limits: 5
    start: {base_position: [0, 0, 1.5]}
    waypoints: [{name: a, position: [1, 0, 1.5], rpy: [0, 0.3, 0]}]
"""
    err = errors(root, text)
    assert [(p.line, p.field, p.expected, p.found) for p in err.problems] == [
        (7, "missions[0].limits", "a mapping", "5")]
    (m,) = load_missions(write(root, text.replace("    limits: 5\n", "")))
    assert m.limits.tilt == 0.3 and m.start.base_position.tolist() == [0.0, 0.0, 1.5]


def test_boxes_exactly_as_wide_as_the_base_fit(root):
    """"At least as wide": a corridor, a waypoint box and an overlap exactly the base's width
    (geometry.base_clearance's, written to the last digit) are accepted, 1 µm less is not; a
    start exactly the base's reach inside the box is accepted, 1 µm beyond is not."""
    from amplan.vehicle import load_vehicle
    from amplan.vehicle.geometry import base_clearance

    lower, upper, width = (v.tolist() for v in base_clearance(
        load_vehicle(root / "plants" / "am4dof_camera.yaml")))
    hi_x = -2.0 + width[0]
    narrow = edit(BASE, "hi: [6.0, 3.0, 3.5]}", f"hi: [{hi_x!r}, 3.0, 3.5]}}")
    narrow = edit(narrow, "  base_position: [0.0, 0.0, 1.5]",
                  f"  base_position: [{-2.0 + lower[0]!r}, 0.0, 1.5]")
    strip = ("    corridor:\n      - {lo: [-1.0, -3.0, 0.8], hi: [2.2, 1.0, 3.0]}\n"
             "      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}\n")
    narrow = edit(edit(narrow, strip, ""), "    corridor: {lo: [3.8, -3.0, 0.8], hi: [6.0, 3.0, 3.0]}\n",
                  "")
    (m,) = load_missions(write(root, narrow))
    assert m.limits.corridor.hi[0] == hi_x
    p = find(errors(root, edit(narrow, f"hi: [{hi_x!r},", f"hi: [{hi_x - 1e-6!r},")),
             "limits.corridor")
    assert p.found == f"width {hi_x - 1e-6 + 2.0:g} m on x"
    p = find(errors(root, edit(narrow, f"base_position: [{-2.0 + lower[0]!r},",
                               f"base_position: [{-2.0 + lower[0] - 1e-6!r},")), "start.base_position")
    assert p.expected.endswith(f"x in [{-2.0 + lower[0]:g}, {hi_x - upper[0]:g}]")
    # an overlap of two boxes exactly as wide as the base, and one 1 µm narrower
    lo1 = 2.2 - width[0]
    text = edit(BASE, BOX1, f"      - {{lo: [{lo1!r}, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}}")
    (m,) = load_missions(write(root, text))
    assert m.waypoints[1].corridor[1].lo[0] == lo1
    p = find(errors(root, edit(text, f"lo: [{lo1!r},", f"lo: [{lo1 + 1e-6!r},")),
             "waypoints[1].corridor[1]")
    assert p.found == f"overlap {2.2 - lo1 - 1e-6:g} m wide on x"


def test_a_start_between_the_reach_below_and_above(root):
    """Rotors 0.12 m above the base origin: the base reaches farther up than down, so a start
    must keep a different distance from the corridor's floor and its ceiling."""
    from amplan.vehicle import load_vehicle
    from amplan.vehicle.geometry import base_clearance

    boom = (root / "plants" / "quad_boom.yaml").read_text()
    (root / "plants" / "high_rotors.yaml").write_text(
        edit(edit(boom, "  arm_length: 0.25\n", "  arm_length: 0.25\n  height: 0.12\n"),
             "name: quad_boom", "name: high_rotors"))
    lower, upper, _ = (v.tolist() for v in base_clearance(
        load_vehicle(root / "plants" / "high_rotors.yaml")))
    assert upper[2] > lower[2] + 0.05
    for z in (1.0 + lower[2], 2.0 - upper[2]):
        text = f"""\
name: high
plant: ../plants/high_rotors.yaml
limits: {{corridor: {{lo: [-2, -2, 1.0], hi: [3, 2, 2.0]}}}}
start: {{base_position: [0, 0, {z!r}]}}
waypoints: [{{name: a, position: [0.5, 0, 1.5], rpy: [0, 0.3, 0]}}]
"""
        (m,) = load_missions(write(root, text))
        assert m.start.base_position[2] == z
        for dz in (-1e-6, 1e-6):
            if (dz < 0) == (z < 1.5):
                p = find(errors(root, text.replace(f"{z!r}]", f"{z + dz!r}]")),
                         "start.base_position")
                assert p.expected == ("a base position inside the mission corridor "
                                      "limits.corridor shrunk by the base's reach at hover: z in "
                                      f"[{1.0 + lower[2]:g}, {2.0 - upper[2]:g}]")


THREE = ("    corridor:\n      - {lo: [-1.0, -3.0, 0.8], hi: [2.2, 1.0, 3.0]}\n"
         "      - {lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}\n")


@pytest.mark.parametrize("boxes,problems", [
    # a gap between the second and the third box: reported on the third, against the second
    (["{lo: [-1.0, -3.0, 0.8], hi: [2.2, 1.0, 3.0]}", "{lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}",
      "{lo: [0.5, -1.0, 0.8], hi: [5.5, 3.0, 3.0]}"],
     [("waypoints[1].corridor[2]", "a box that overlaps the previous box [1] of the sequence",
       "a gap on y: [-3, -1.2] then [-1, 3]")]),
    # boxes that only touch, on y
    (["{lo: [-1.0, -3.0, 0.8], hi: [2.2, 1.0, 3.0]}", "{lo: [-1.0, 1.0, 0.8], hi: [2.2, 3.0, 3.0]}"],
     [("waypoints[1].corridor[1]", "a box that overlaps the previous box [0] of the sequence",
       "a gap on y: [-3, 1] then [1, 3]")]),
    # a bad first box does not hide a gap further on
    (["{lo: [-1.0, -3.0, 0.8]}", "{lo: [0.5, -3.0, 0.8], hi: [5.5, -1.2, 3.0]}",
      "{lo: [0.5, -1.0, 0.8], hi: [5.5, 3.0, 3.0]}"],
     [("waypoints[1].corridor[0].hi", "this required field", "nothing"),
      ("waypoints[1].corridor[2]", "a box that overlaps the previous box [1] of the sequence",
       "a gap on y: [-3, -1.2] then [-1, 3]")]),
    (["{lo: [0.5, -3.0], hi: [5.5, -1.2, 3.0]}"],
     [("waypoints[1].corridor[0].lo", "a list of 3 items", "2 items")]),
])
def test_box_sequences(root, boxes, problems):
    text = edit(BASE, THREE, "    corridor:\n" + "".join(f"      - {b}\n" for b in boxes))
    err = errors(root, text)
    assert [(p.field, p.expected, p.found) for p in err.problems] == problems


@pytest.mark.parametrize("second,found", [
    ("{lo: [3.0, -3.0, 0.8], hi: [4.0, 3.0, 3.0]}", "a gap on x: [1, 2.2] then [3, 4]"),
    ("{lo: [2.0, -3.0, 0.8], hi: [4.0, 3.0, 3.0]}", "overlap 0.2 m wide on x"),
])
def test_a_first_waypoint_with_a_bad_corridor_adds_no_start_problem(root, second, found):
    """The start is checked against the first waypoint's first box only when its corridor is
    valid: one fault, one message."""
    text = edit(BASE, "    hold_s: 2.0", "    hold_s: 2.0\n    corridor:\n"
                "      - {lo: [1.0, -3.0, 0.8], hi: [2.2, 3.0, 3.0]}\n"
                f"      - {second}")
    err = errors(root, text)
    assert [(p.field, p.found) for p in err.problems] == [("waypoints[0].corridor[1]", found)]
