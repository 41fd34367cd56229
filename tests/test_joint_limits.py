"""Asymmetric joint limits (issue 16, item 6): velocity and effort limits given as pairs
[lower, upper] in YAML joints and, for a URDF arm, as overrides in the vehicle file; planned
against each side, in both backends (test_native covers the columns)."""
from __future__ import annotations

import numpy as np
import pytest

from amplan.errors import InfeasibleError, VehicleError
from amplan.mission import load_missions
from amplan.plan import ik
from amplan.plan.constraints import SegmentConstraints, control_samples
from amplan.plan.planner import check_hover, plan_segment
from amplan.vehicle import VehicleModel
from amplan.vehicle.loader import parse_vehicle
from amplan.yamlio import parse_yaml

from conftest import DATA, ROOT

CAMERA = (ROOT / "plants" / "am4dof_camera.yaml").read_text()
SHOULDER = "limits: {lower: -1.6, upper: 1.6, velocity: 5.5, effort: 6.0}"


def vehicle(text: str, name: str = "v.yaml") -> VehicleModel:
    return VehicleModel(parse_vehicle(parse_yaml(text, name)))


def shoulder(velocity: str = "5.5", effort: str = "6.0") -> VehicleModel:
    assert CAMERA.count(SHOULDER) == 1
    return vehicle(CAMERA.replace(SHOULDER, f"limits: {{lower: -1.6, upper: 1.6, "
                                            f"velocity: {velocity}, effort: {effort}}}"))


def test_pairs_load_and_numbers_stay_symmetric():
    vm = shoulder("[-0.5, 5.5]", "[-2.0, 6.0]")
    j = vm.desc.joints[0]
    assert j.velocity_range == (-0.5, 5.5) and j.effort_range == (-2.0, 6.0)
    assert vm.eta_vel_lo[0] == -0.5 and vm.eta_vel_hi[0] == 5.5 and vm.eta_vel[0] == 0.5
    assert vm.desc.joints[1].velocity_range == (-5.5, 5.5)


@pytest.mark.parametrize("value, found", [("[0.5, 5.5]", "[0.5, 5.5]"), ("[-1, 0]", "[-1, 0]"),
                                          ("[5.5]", "1 items"), ("-1", "-1")])
def test_bad_pairs_are_bad_input(value, found):
    with pytest.raises(VehicleError) as ei:
        shoulder(velocity=value)
    (p,) = [p for p in ei.value.problems if p.field.startswith("arm.joints[0].limits.velocity")]
    assert ("lower < 0 < upper" in p.expected or "a list of 2 items" in p.expected), str(p)
    assert found in p.found, str(p)


def test_a_urdf_arm_takes_pairs_from_the_vehicle_file(tmp_path):
    text = (DATA / "hexa_3dof_urdf.yaml").read_text().replace(
        "arm: {urdf: hexa_3dof_arm.urdf}",
        "arm:\n  urdf: " + str(DATA / "hexa_3dof_arm.urdf") + "\n  limits:\n"
        "    joint1: {velocity: [-1.0, 4.0], effort: [-2.0, 6.0]}\n    joint3: {upper: 1.5}")
    vm = vehicle(text)
    j1, j2, j3 = vm.desc.joints
    assert j1.velocity_range == (-1.0, 4.0) and j1.effort_range == (-2.0, 6.0)
    assert j2.velocity_range == (-4.0, 4.0) and j3.upper == 1.5 and j3.lower == -2.0
    with pytest.raises(VehicleError, match=r"arm\.limits\.joint4: expected one of the keys "
                                           r"\['joint1', 'joint2', 'joint3'\]"):
        vehicle(text.replace("joint3: {upper", "joint4: {upper"))
    with pytest.raises(VehicleError, match=r"arm\.limits: expected limits overrides only with "
                                           r"a URDF arm"):
        vehicle(CAMERA.replace("arm:\n  joints:", "arm:\n  limits: {}\n  joints:"))


def _shoulder_move(vm, eta0: float, eta1: float):
    """A segment that turns only the shoulder from eta0 to eta1 (the base stays, the CoM moves)."""
    m = load_missions(ROOT / "tasks" / "recon_4dof.yaml")[0]
    a = ik.config_from_base(vm, np.array([0.0, 0.0, 1.5]), 0.0, np.array([eta0, 0.6, -0.3, 0.0]))
    b = ik.config_from_base(vm, np.array([0.0, 0.0, 1.5]), 0.0, np.array([eta1, 0.6, -0.3, 0.0]))
    seg = plan_segment(vm, m, 0, "turn", a, b, (), 0.0, None, "optimal", 0.0, toppra=False)
    return m, seg


def test_each_side_of_a_velocity_pair_binds_its_own_direction():
    """Turning the shoulder down (η̇ < 0) with velocity [−0.5, 5.5]: bound by the joint velocity,
    never below −0.5 rad/s (10× the control rate); with [−5.5, 0.5] the same move is not
    limited by that joint and is faster; [−0.5, 0.5] takes as long as the first."""
    slow_vm = shoulder("[-0.5, 5.5]")
    m, slow = _shoulder_move(slow_vm, 0.4, -0.4)
    _, fast = _shoulder_move(shoulder("[-5.5, 0.5]"), 0.4, -0.4)
    _, sym = _shoulder_move(shoulder("0.5"), 0.4, -0.4)
    assert slow.binding == "joint_velocity" and slow.evaluation.margins["joint_velocity"].detail \
        == "shoulder_pitch"
    assert fast.T < 0.8 * slow.T and fast.binding != "joint_velocity"
    assert sym.T == pytest.approx(slow.T, abs=2e-3)
    s = control_samples(slow.T, m.rate_hz, 10)
    kin = SegmentConstraints(slow_vm, m.limits, None, backend="numpy").evaluate(
        slow.path, slow.T, s, False).kin
    assert kin.deta[:, 0].min() >= -0.5 - 1e-9 and kin.deta[:, 0].min() < -0.45


def test_an_effort_pair_is_checked_at_hover():
    """The shoulder holds the arm with −1.06 N·m at η = [0, 0.6, −0.3, 0] (a negative torque): an
    effort range [−0.5, 6.0] cannot, [−6.0, 0.5] can."""
    eta = np.array([0.0, 0.6, -0.3, 0.0])
    weak = shoulder(effort="[-0.5, 6.0]")
    cfg = ik.config_from_base(weak, np.array([0.0, 0.0, 1.5]), 0.0, eta)
    with pytest.raises(InfeasibleError, match=r"shoulder_pitch needs -1\.06 N·m at hover, "
                                              r"limits \[-0\.50, 6\.00\] N·m"):
        check_hover(weak, cfg, "w")
    ok = shoulder(effort="[-6.0, 0.5]")
    check_hover(ok, ik.config_from_base(ok, np.array([0.0, 0.0, 1.5]), 0.0, eta), "w")
