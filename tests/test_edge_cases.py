"""Numerical edge cases, infeasibility diagnostics and hostile input (issue 8).

Each case either plans correctly (finite plan, every margin ≥ 0, the waypoint reached) or fails
with a clear message; an infeasible outcome names the constraint, where/when it is violated, by
how much (in physical units) and a hint.
"""
from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from amplan.plan import ik
from amplan.plan.constraints import NAMES, TOL
from amplan.errors import MissionError
from amplan.export import read_mcap, write_mcap
from amplan.rotations import rotation_to_rpy
from amplan.mission import load_missions, parse_missions
from amplan.plan.planner import plan_mission
from amplan.vehicle.model import VehicleModel
from amplan.yamlio import parse_yaml
from conftest import ROOT, G, model

PLANTS = ROOT / "plants"


def mission(text: str, folder: Path | None = None):
    """Parse a one-mission YAML text (plant paths relative to `folder`, default plants/)."""
    (m,) = parse_missions(parse_yaml(text, str((folder or PLANTS) / "edge.yaml")))
    return m


def plan(text: str, folder: Path | None = None, **kw):
    m = mission(text, folder)
    return m, plan_mission(m, toppra=False, **kw)


def assert_ok(res):
    """Status ok, a finite plan, every dense-sample margin ≥ 0, each waypoint reached."""
    assert res.status == "ok", res.error
    for s in res.segments:
        assert math.isfinite(s.T) and s.T >= 0
        if s.evaluation is not None:
            bad = {n: g for n, g in s.evaluation.margins.items() if not g.value >= -TOL}
            assert not bad, (s.name, bad)
        assert s.end.position_error_m < 1e-6 and s.end.orientation_error_rad < 1e-5
    p = res.plan
    for part in (p.kin, p.inp):
        for name, v in vars(part).items():
            if isinstance(v, np.ndarray) and v.dtype.kind == "f":
                assert np.all(np.isfinite(v)), name
    assert np.all(np.isfinite(p.tool_position)) and np.all(np.isfinite(p.base_jerk))


def vehicle_variant(tmp: Path, name: str, old: str, new: str) -> Path:
    text = (PLANTS / f"{name}.yaml").read_text()
    assert text.count(old) == 1, old
    path = tmp / f"{name}_variant.yaml"
    path.write_text(text.replace(old, new))
    return path


# ---------------------------------------------------------------------------------- zero length

def test_same_waypoint_twice_is_a_zero_duration_segment(tmp_path):
    m, res = plan("""\
name: twice
plant: quad_boom.yaml
start: {base_position: [0, 0, 1.5]}
waypoints:
  - {name: a, position: [1.0, 0.0, 1.5], rpy: [0, 0.3, 0]}
  - {name: again, position: [1.0, 0.0, 1.5], rpy: [0, 0.3, 0]}
  - {name: and_hold, position: [1.0, 0.0, 1.5], rpy: [0, 0.3, 0], hold_s: 1.0}
""")
    assert_ok(res)
    a, again, hold = res.segments
    assert a.T > 0 and again.T == 0.0 and again.path is None and again.binding == "none"
    assert hold.T == 0.0 and hold.hold_s == 1.0
    assert res.plan.t[-1] == pytest.approx(a.T + 1.0, abs=1 / m.rate_hz)
    # the zero-duration segments survive the MCAP round trip
    out = write_mcap(res.plan, VehicleModel(m.vehicle), tmp_path / "plan.mcap", mission=m)
    rec = read_mcap(out)
    assert [s.name for s in rec.segments] == ["a", "again", "and_hold"]
    assert rec.t[rec.in_mission][-1] == pytest.approx(res.plan.t[-1])


def test_tiny_move_is_sampled_inside_even_when_shorter_than_a_control_period():
    """A 3 cm hop at 10 Hz: the control-rate samples are only the two hover ends, where every
    constraint holds; the dense check must look inside (this once planned T = 1 ms and then
    crashed in the flatness map with a free fall)."""
    _, res = plan("""\
name: hop
plant: quad_boom.yaml
rate_hz: 10
start: {tool: {position: [0.0, 0.0, 2.0], rpy: [0, 0.3, 0]}}
waypoints:
  - {name: down, position: [0.0, 0.0, 1.969], rpy: [0, 0.3, 0]}
""")
    assert_ok(res)
    (seg,) = res.segments
    assert seg.T > 0.05
    assert np.all(res.plan.kin.f_t > 0)


# ---------------------------------------------------------------------------------- pure moves

def test_pure_yaw_move_turns_in_place():
    vm = VehicleModel(mission("""\
name: probe
plant: quad_boom.yaml
start: {base_position: [0, 0, 1.5]}
waypoints: [{name: a, position: [1, 0, 1.5], rpy: [0, 0.3, 0]}]
""").vehicle)
    base = np.array([0.0, 0.0, 1.5])
    target = ik.config_from_base(vm, base, math.pi / 2, np.zeros(0))
    rpy = rotation_to_rpy(target.tool_R[None])[0]
    _, res = plan(f"""\
name: yaw
plant: quad_boom.yaml
start: {{base_position: [0, 0, 1.5], yaw: 0.0}}
waypoints:
  - {{name: turn, position: {target.tool_position.tolist()}, rpy: {rpy.tolist()}}}
""")
    assert_ok(res)
    (seg,) = res.segments
    assert seg.end.psi == pytest.approx(math.pi / 2, abs=1e-6)
    np.testing.assert_allclose(seg.end.p_eb, base, atol=1e-6)
    assert seg.T >= (math.pi / 2) / 1.0  # yaw rate limit 1 rad/s (default body_rate z)
    p = res.plan.kin
    # only the base CoM offset (2 cm) moves: the base stays within a few cm, nearly level
    assert np.max(np.linalg.norm(p.p - base, axis=1)) < 0.05
    assert np.max(np.abs(p.rpy[:, :2])) < 0.05
    assert np.all(np.diff(np.unwrap(p.rpy[:, 2])) >= -1e-9)  # monotone yaw


def test_pure_wrist_roll_keeps_tool_position_and_base():
    """am4dof: a roll of the camera about its optical axis (wrist roll) — the IK changes only
    the wrist roll, the base and the tool position stay put."""
    text = """\
name: roll
plant: am4dof_camera.yaml
start: {base_position: [0, 0, 1.5], yaw: 0.0, joints: [0.0, 0.6, -0.3, 0.0]}
waypoints:
  - {name: roll, position: POS, rpy: [0.8, 0.3, 0.0]}
"""
    vm = VehicleModel(mission(text.replace("POS", "[1, 0, 1.5]")).vehicle)
    start = ik.config_from_base(vm, np.array([0.0, 0.0, 1.5]), 0.0, np.array([0.0, 0.6, -0.3, 0.0]))
    _, res = plan(text.replace("POS", str(start.tool_position.tolist())))
    assert_ok(res)
    (seg,) = res.segments
    np.testing.assert_allclose(seg.end.eta, [0.0, 0.6, -0.3, 0.8], atol=1e-6)
    assert seg.T >= 0.8 / 5.5  # wrist roll velocity limit
    k = res.plan.kin
    assert np.max(np.abs(k.p - start.p_eb)) < 1e-6
    assert np.max(np.abs(res.plan.tool_position - start.tool_position)) < 1e-6
    assert np.max(np.abs(k.eta[:, :3] - [0.0, 0.6, -0.3])) < 1e-6


def test_gripper_actuation_is_a_pure_joint_move():
    """Reaching the start pose again with a gripper command: a zero-length move, then the
    actuation segment in which only the finger moves and the base stays put."""
    eta0 = [1.2, 0.3, 0.0, 0.04]  # shoulder + elbow = 1.5 rad: the tool points down at pitch 1.5
    tool = ik.config_from_base(model("am3dof_gripper"), np.array([0.0, 0.0, 1.8]), 0.0,
                               np.array(eta0)).tool_position
    m, res = plan(f"""\
name: grip
plant: am3dof_gripper.yaml
start: {{base_position: [0, 0, 1.8], joints: {eta0}}}
waypoints:
  - {{name: close, position: {tool.tolist()}, rpy: [0, 1.5, 0], gripper: closed, hold_s: 0.5}}
""")
    assert_ok(res)
    reach, actuate = res.segments
    assert reach.T == 0.0 and actuate.name == "close/gripper_closed"
    assert actuate.T >= (0.04 - 0.005) / 0.1  # finger velocity limit 0.1 m/s
    np.testing.assert_allclose(actuate.end.eta[:3], actuate.start.eta[:3], atol=1e-12)
    assert actuate.end.eta[3] == pytest.approx(0.005)
    np.testing.assert_allclose(actuate.end.p_eb, actuate.start.p_eb, atol=1e-12)
    assert actuate.hold_s == 0.5 and res.plan.gripper[-1] == "closed"


# ---------------------------------------------------------------------------------- joint limits

TILT_AT = """\
name: limit
plant: quad_1dof.yaml
start: {base_position: [0, 0, 1.5], joints: [START]}
waypoints:
  - {name: look, position: [0.5, 0.0, 1.3], rpy: [0, PITCH, 0]}
"""


@pytest.mark.parametrize("start,pitch", [(0.0, 1.4), (0.0, -1.2), (1.4, 0.5), (-1.2, 1.4)])
def test_waypoints_and_start_exactly_at_a_joint_limit_plan(start, pitch):
    _, res = plan(TILT_AT.replace("START", str(start)).replace("PITCH", str(pitch)))
    assert_ok(res)
    (seg,) = res.segments
    assert seg.end.eta[0] == pytest.approx(pitch, abs=1e-6)  # bounded least squares: ~1e-7
    assert seg.evaluation.margins["joint_position"].value >= -TOL
    assert np.all(res.plan.kin.eta >= -1.2 - 1e-9) and np.all(res.plan.kin.eta <= 1.4 + 1e-9)


def test_waypoint_beyond_a_joint_limit_is_a_clear_orientation_error():
    _, res = plan(TILT_AT.replace("START", "0.0").replace("PITCH", "1.45"))
    assert res.status == "infeasible" and res.plan is None
    e = res.error
    assert e.constraint == "orientation" and e.waypoint == "look"
    assert "Case 2" in e.detail and re.search(r"remaining error 0\.0500 rad", e.detail), e.detail


def test_start_beyond_a_joint_limit_is_bad_input():
    with pytest.raises(MissionError) as ei:
        mission(TILT_AT.replace("START", "1.4000001").replace("PITCH", "0.5"))
    (p,) = ei.value.problems
    assert p.field == "start.joints[0]" and "[-1.2, 1.4]" in p.expected and p.line == 3


# ---------------------------------------------------------------------------------- long, tilt

def test_very_long_segment_plans_with_a_sensible_duration():
    _, res = plan("""\
name: long
plant: quad_boom.yaml
start: {base_position: [0, 0, 1.5]}
waypoints:
  - {name: far, position: [40.38, 0.0, 1.45], rpy: [0, 0.3, 0]}
""")
    assert_ok(res)
    (seg,) = res.segments
    np.testing.assert_allclose(seg.end.p_eb, [40.0, 0.0, 1.5], atol=1e-6)
    # 40 m at ≤ 1 m/s, from hover to hover: at least 40 s; a smooth polynomial peaks at
    # ~2.5× its mean speed, so about 100 s, and never absurdly slow
    assert 40.0 < seg.T < 150.0
    assert seg.binding == "base_velocity"
    assert np.max(np.abs(res.plan.kin.v[:, 0])) == pytest.approx(1.0, abs=0.02)


def test_near_singular_tilt_limit_with_aggressive_limits_stays_finite():
    _, res = plan("""\
name: aggressive
plant: quad_boom.yaml
limits: {tilt: 1.55, base_velocity: 30, body_rate: 20}
start: {base_position: [0, 0, 1.5]}
waypoints:
  - {name: dash, position: [6.0, 3.0, 2.5], rpy: [0, 0.3, 2.0]}
  - {name: back, position: [0.38, 0.0, 1.45], rpy: [0, 0.3, 0.0]}
""")
    assert_ok(res)
    k = res.plan.kin
    assert np.max(np.abs(k.rpy[:, :2])) < 1.55
    assert np.all(k.f_t > 0)  # never free fall
    # the rotors, not the kinematic limits, bind
    assert {s.binding for s in res.segments} <= {"rotor_thrust", "total_thrust", "body_torque"}


def test_free_fall_and_tilt_beyond_90_degrees_are_rejected_not_nan():
    from amplan.errors import SingularityError
    from amplan.dynamics.flatness import FlatJets, kinematics

    vm = VehicleModel(mission(TILT_AT.replace("START", "0.0").replace("PITCH", "0.5")).vehicle)
    z = np.zeros((1, 5))
    for acc, what in (([0.0, 0.0, -9.80665], "free fall"), ([0.0, 0.0, -20.0], "free fall")):
        a = z.copy()
        a[0, :3] = acc
        with pytest.raises(SingularityError, match=what):
            kinematics(vm, FlatJets(np.zeros(1), z, z, a, z, z))


# ---------------------------------------------------------------------------------- start state

def test_start_that_cannot_hover_is_named_at_the_start(tmp_path):
    weak = vehicle_variant(tmp_path, "am4dof_camera",
                           "limits: {lower: -1.6, upper: 1.6, velocity: 5.5, effort: 6.0}",
                           "limits: {lower: -1.6, upper: 1.6, velocity: 5.5, effort: 0.05}")
    _, res = plan(f"""\
name: weak
plant: {weak}
start: {{base_position: [0, 0, 1.5], joints: [0.0, 0.6, -0.3, 0.0]}}
waypoints: [{{name: reach, position: [1.0, 0.0, 1.5], rpy: [0, 0.2, 0]}}]
""")
    e = res.error
    assert res.status == "infeasible" and e.constraint == "joint_torque"
    assert re.search(r"shoulder_pitch needs \d+\.\d\d N·m at the start hover, limit 0\.05 N·m",
                     e.detail), e.detail


def test_unreachable_start_tool_pose_is_named_start():
    _, res = plan("""\
name: start_pose
plant: quad_boom.yaml
start: {tool: {position: [0, 0, 1.5], rpy: [0.4, 0.3, 0]}}
waypoints: [{name: a, position: [1, 0, 1.5], rpy: [0, 0.3, 0]}]
""")
    assert res.status == "infeasible"
    assert (res.error.waypoint, res.error.constraint) == ("start", "orientation")
    assert "Case 1" in res.error.detail
    assert re.search(r"remaining error 0\.3\d{3} rad", res.error.detail), res.error.detail


def test_start_yaw_far_from_the_waypoint_turns_the_short_way():
    _, res = plan("""\
name: wrap
plant: quad_boom.yaml
start: {base_position: [0, 0, 1.5], yaw: 12.5}
waypoints: [{name: a, position: [1, 0, 1.5], rpy: [0, 0.3, 0]}]
""")
    assert_ok(res)
    (seg,) = res.segments
    assert abs(seg.end.psi - 12.5) <= math.pi + 1e-9
    assert math.remainder(seg.end.psi, 2 * math.pi) == pytest.approx(0.0, abs=1e-6)


# ---------------------------------------------------------------------------------- diagnostics

AMOUNT = re.compile(r"\d+(?:\.\d+)?(?:e[-+]?\d+)? ?(?:N·m|N|m|rad/s|m/s|rad)\b")


def assert_diagnosis(err, constraint: str, where: str, hint: str):
    """An infeasibility names the constraint, where/when, by how much (units) and a hint."""
    assert err.constraint == constraint and (constraint in NAMES or constraint in
                                             ("orientation", "corridor")), str(err)
    assert where in err.detail, f"no {where!r} (where/when) in: {err.detail}"
    assert AMOUNT.search(err.detail), f"no amount with a unit in: {err.detail}"
    assert hint in err.detail, f"no hint {hint!r} in: {err.detail}"
    assert str(err).startswith(f"waypoint '{err.waypoint}': infeasible ({constraint}): ")


def test_static_violation_along_the_path_names_joint_amount_time_and_hint(tmp_path):
    """The 1-DoF tilt joint holds both end configurations but not the horizontal arm between
    them (0.245 N·m > 0.15 N·m): no duration helps."""
    weak = vehicle_variant(tmp_path, "quad_1dof", "effort: 6.0", "effort: 0.15")
    _, res = plan(f"""\
name: sweep
plant: {weak}
start: {{base_position: [0, 0, 1.5], joints: [1.35]}}
waypoints: [{{name: sweep, position: [0.3, 0.0, 1.5], rpy: [0, -1.15, 0]}}]
""")
    assert res.status == "infeasible"
    e = res.error
    assert_diagnosis(e, "joint_torque", "at t = ", "stronger joint")
    assert re.search(r"joint 'tilt' needs 0\.24\d N·m, limit 0\.15 N·m", e.detail), e.detail
    s = float(re.search(r"s = ([\d.]+) of the segment", e.detail).group(1))
    assert 0.2 < s < 0.8  # the horizontal arm is in the middle of the sweep


def test_hover_torque_diagnosis(tmp_path):
    weak = vehicle_variant(tmp_path, "quad_1dof", "effort: 6.0", "effort: 0.15")
    _, res = plan(f"""\
name: level
plant: {weak}
start: {{base_position: [0, 0, 1.5], joints: [1.35]}}
waypoints: [{{name: level, position: [0.4, 0.0, 1.4], rpy: [0, 0.0, 0]}}]
""")
    assert_diagnosis(res.error, "joint_torque", "at hover", "limit 0.15 N·m")
    assert "tilt needs 0.25 N·m" in res.error.detail


def test_rotor_thrust_at_hover_diagnosis(tmp_path):
    weak = vehicle_variant(tmp_path, "quad_boom", "max_thrust: 18.0", "max_thrust: 7.3")
    m, res = plan(f"""\
name: heavy
plant: {weak}
start: {{base_position: [0, 0, 1.5]}}
waypoints: [{{name: a, position: [1, 0, 1.5], rpy: [0, 0.3, 0]}}]
""")
    e = res.error
    assert res.status == "infeasible"
    # by hand: at hover (level, at rest) the rotors hold the weight and put no moment about
    # the CoM: Σ f_i = m g, Σ f_i (x_i − c) × e3 = 0, Σ spin_i f_i = 0 (no yaw moment). The
    # boom's CoM sits 2 cm ahead, so the front rotors carry more than W/4 = 6.86 N.
    desc = m.vehicle
    A = np.array([[1.0] * 4, [r.position[1] - desc.base.com[1] for r in desc.rotors],
                  [r.position[0] - desc.base.com[0] for r in desc.rotors],
                  [r.spin for r in desc.rotors]])
    f = np.linalg.solve(A, [desc.base.mass * G, 0.0, 0.0, 0.0])
    worst = int(np.argmax(f))
    assert f[worst] > 7.3 and f.sum() < 4 * 7.3   # one rotor short, the total enough
    assert_diagnosis(e, "rotor_thrust", "at the start hover", "allowed")
    assert f"rotor {worst + 1} needs {f[worst]:.2f} N" in e.detail, e.detail
    assert "allowed [0, 7.30] N" in e.detail


def test_base_outside_its_box_at_the_waypoint_diagnosis():
    _, res = plan("""\
name: outside
plant: am4dof_camera.yaml
start: {base_position: [0, 0, 1.5], joints: [0.0, 0.6, -0.3, 0.0]}
waypoints:
  - name: a
    position: [1.6, 0.0, 1.3]
    rpy: [0, 0.3, 0]
    corridor: {lo: [-1.0, -1.0, 0.5], hi: [1.55, 1.0, 2.5]}
""")
    e = res.error
    assert_diagnosis(e, "corridor", "at the waypoint (end of the segment)", "set box 1 hi.x to")
    # the whole vehicle at hover: the camera mount's tube (radius 0.025 m) ends at the tool
    # frame, at the waypoint x = 1.6, so it reaches 1.625, 0.075 m beyond 1.55 (the camera's
    # box is 0.025 m deep along x); the base (x = 1.171) with its rotors (0.177 + 0.16 m) fits
    assert "the vehicle's camera_mount reaches 0.075 m beyond corridor box 1 on x" in e.detail, \
        e.detail
    assert "set box 1 hi.x to 1.625" in e.detail


def test_box_too_narrow_for_the_arm_com_diagnosis():
    """1.05 m on y passes the loader (the base with its rotors fits: ≥ 0.705 m) but not the QP's
    margin (twice the vehicle's reach from its CoM)."""
    _, res = plan("""\
name: narrow
plant: am4dof_camera.yaml
start: {base_position: [0, 0, 1.5], joints: [0.0, 0.6, -0.3, 0.0]}
waypoints:
  - name: a
    position: [2.0, 0.0, 1.3]
    rpy: [0, 0.3, 0]
    corridor: {lo: [-1.0, -0.525, 0.5], hi: [3.0, 0.525, 2.5]}
""")
    assert_diagnosis(res.error, "corridor", "box 1", "widen the box by 0.0")
    assert "1.05 m wide on y" in res.error.detail


def test_box_overlap_too_small_for_the_arm_com_diagnosis():
    _, res = plan("""\
name: overlap
plant: am4dof_camera.yaml
start: {base_position: [0, 0, 1.5], joints: [0.0, 0.6, -0.3, 0.0]}
waypoints:
  - name: a
    position: [2.0, 0.0, 1.3]
    rpy: [0, 0.3, 0]
    corridor:
      - {lo: [-1.0, -1.5, 0.5], hi: [1.0, 1.5, 2.5]}
      - {lo: [-0.05, -1.5, 0.5], hi: [3.0, 1.5, 2.5]}
""")
    e = res.error
    assert_diagnosis(e, "corridor", "boxes 1 and 2", "widen the overlap by")
    assert "overlap by 1.05 m on x" in e.detail


def test_unreachable_orientation_diagnosis():
    _, res = plan(TILT_AT.replace("START", "0.0").replace("PITCH", "1.6"))
    assert_diagnosis(res.error, "orientation", "at hover", "realizes")


# ---------------------------------------------------------------------------------- hostile input

def _amplan(*args, cwd):
    return subprocess.run([sys.executable, "-m", "amplan.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("name,folder", [("../../etc/x", "_.._etc_x"), ("/abs", "_abs"),
                                         ("..", None), ("a/../../b", "a_.._.._b"),
                                         ("~root/.ssh", "_root_.ssh")])
def test_mission_names_cannot_escape_the_output_folder(tmp_path, name, folder):
    work = tmp_path / "work"
    work.mkdir()
    (work / "m.yaml").write_text(f"""\
name: {name!r}
plant: {PLANTS / 'quad_boom.yaml'}
rate_hz: 10
start: {{base_position: [0, 0, 1.5]}}
waypoints: [{{name: a, position: [0.6, 0, 1.5], rpy: [0, 0.3, 0]}}]
""")
    r = _amplan("plan", "m.yaml", "-o", "out/inner", "--no-verify", "--no-plots", "--no-toppra",
                cwd=work)
    assert "Traceback" not in r.stderr
    written = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*") if p.is_file())
    assert all(w == "work/m.yaml" or w.startswith("work/out/inner/") for w in written), written
    if folder is None:  # nothing left of the name: bad input, nothing written
        assert r.returncode == 2 and "name: expected" in r.stderr
        assert written == ["work/m.yaml"]
    else:
        assert r.returncode == 0, r.stderr
        assert (work / "out" / "inner" / folder / "plan.mcap").is_file()


def test_python_tags_are_rejected_before_anything_runs(tmp_path):
    canary = tmp_path / "canary"
    text = f"""\
name: !!python/object/apply:os.system ["touch {canary}"]
plant: {PLANTS / 'quad_boom.yaml'}
start: {{base_position: [0, 0, 1.5]}}
waypoints: [{{name: a, position: [0.6, 0, 1.5], rpy: [0, 0.3, 0]}}]
"""
    p = tmp_path / "evil.yaml"
    p.write_text(text)
    r = _amplan("plan", p, "-o", tmp_path / "out", "--no-verify", "--no-plots", cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "tag" in r.stderr and "evil.yaml:1:" in r.stderr
    assert not canary.exists() and not (tmp_path / "out").exists()


def test_vehicle_file_with_python_tags_is_rejected(tmp_path):
    veh = tmp_path / "veh.yaml"
    veh.write_text((PLANTS / "quad_boom.yaml").read_text().replace(
        "name: quad_boom", "name: !!python/name:os.system"))
    with pytest.raises(MissionError, match="tag"):
        load_missions_text(tmp_path, f"""\
name: m
plant: veh.yaml
start: {{base_position: [0, 0, 1.5]}}
waypoints: [{{name: a, position: [0.6, 0, 1.5], rpy: [0, 0.3, 0]}}]
""")


def load_missions_text(folder: Path, text: str):
    p = folder / "m.yaml"
    p.write_text(text)
    return load_missions(p)


def test_every_constraint_violation_is_told_in_physical_units():
    """temporal._violation turns a normalized margin back into the limit's own units."""
    from amplan.plan.constraints import Margin, SegmentConstraints
    from amplan.plan.temporal import _violation

    m, res = plan("""\
name: units
plant: am4dof_camera.yaml
limits: {corridor: {lo: [-2, -2, 0.5], hi: [3, 2, 3]}}
start: {base_position: [0, 0, 1.5], joints: [0.0, 0.6, -0.3, 0.0]}
waypoints: [{name: a, position: [1.5, 0.0, 1.4], rpy: [0, 0.3, 0]}]
""")
    (seg,) = res.segments
    vm = VehicleModel(m.vehicle)
    sc = SegmentConstraints(vm, m.limits, seg.boxes)
    ev = seg.evaluation
    cases = {
        "joint_torque": ("elbow_pitch", r"joint 'elbow_pitch' needs 7\.2 N·m, limit 6 N·m"),
        "joint_velocity": ("wrist_roll", r"joint 'wrist_roll' needs 6\.6 rad/s, limit 5\.5 rad/s"),
        "joint_position": ("shoulder_pitch upper", r"joint 'shoulder_pitch' goes 0\.32 rad beyond "
                                                   r"its upper limit"),
        "body_torque": ("y", r"the base needs 1\.8 N·m about y_b, limit 1\.5 N·m"),
        "body_rate": ("z", r"body rate about z_b 1\.2 rad/s, limit 1 rad/s"),
        "base_velocity": ("x", r"x velocity 1\.2 m/s, limit 1 m/s"),
        "tilt": ("pitch", r"pitch 0\.42 rad, limit 0\.35 rad"),
        "rotor_thrust": ("rotor 3 max", r"rotor 3 needs 21\.6 N, allowed \[0, 18\] N"),
        "total_thrust": ("min", r"total thrust -14\.4 N, allowed \(0, 72\] N"),
        "corridor": ("z lower (forearm)", r"the vehicle.s forearm leaves corridor box 1 by "
                                          r"0\.250 m on z lower"),
    }
    assert set(cases) == set(NAMES)
    for name, (label, want) in cases.items():
        text = _violation(sc, seg.path, ev, name, Margin(-0.2, 3, label))
        assert re.fullmatch(want, text), (name, text)
