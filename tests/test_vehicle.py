"""Vehicle descriptions, the Pinocchio model built from them, validation messages, URDF in/out."""
from __future__ import annotations

import hashlib
import itertools
import logging
import math
import re

import numpy as np
import pinocchio as pin
import pytest
import yaml

from amplan.errors import InputError, VehicleError
from amplan.vehicle import VehicleModel, load_vehicle
from amplan.vehicle.loader import parse_vehicle
from amplan.vehicle.urdf import vehicle_urdf
from amplan.yamlio import parse_yaml

from conftest import DATA, G, PLANTS, ROOT, com_offset, model, tool_pose

GRIPPER = (ROOT / "plants" / "am3dof_gripper.yaml").read_text()


def raw(name):
    return yaml.safe_load((ROOT / "plants" / f"{name}.yaml").read_text())


def parse_text(text: str, name: str = "v.yaml"):
    return parse_vehicle(parse_yaml(text, name))


def random_q(vm, rng):
    q = pin.randomConfiguration(vm.model, np.r_[-np.ones(7), vm.eta_lower],
                                np.r_[np.ones(7), vm.eta_upper])
    return q, rng.normal(size=vm.model.nv), rng.normal(size=vm.model.nv)


# ------------------------------------------------------------------ shipped vehicles
@pytest.mark.parametrize("name", PLANTS)
def test_shipped_vehicle_mass_properties(name):
    r = raw(name)
    vm = model(name)
    d = vm.desc
    links = [j["link"]["mass"] for j in (r.get("arm") or {}).get("joints", [])]
    m = r["base"]["mass"] + sum(links)
    assert d.total_mass == pytest.approx(m, rel=1e-15)
    assert vm.m_t == pytest.approx(m, rel=1e-15)
    assert vm.hover_thrust == pytest.approx(m * G, rel=1e-15)
    assert d.k == len(links) and d.n_rotors == r["rotors"]["count"]
    # c(η) and the tool pose against the independent forward kinematics
    rng = np.random.default_rng(1)
    for _ in range(20):
        eta = rng.uniform(vm.eta_lower, vm.eta_upper)
        np.testing.assert_allclose(vm.com_offset(eta), com_offset(d, eta), atol=1e-15)
        R, p = vm.tool_in_body(eta)
        R0, p0 = tool_pose(d, eta)
        np.testing.assert_allclose(R, R0, atol=1e-15)
        np.testing.assert_allclose(p, p0, atol=1e-15)


def test_shipped_masses_are_the_documented_ones():
    assert {n: round(model(n).m_t, 12) for n in PLANTS} == {
        "am3dof_gripper": 3.2, "am4dof_camera": 3.2, "hex_2dof_camera": 4.05, "quad_1dof": 3.15,
        "quad_boom": 2.8}


@pytest.mark.parametrize("name", PLANTS)
def test_rotor_layout_and_allocation(name):
    vm = model(name)
    r = raw(name)["rotors"]
    n = r["count"]
    pos = np.array([x.position for x in vm.desc.rotors])
    spin = np.array([x.spin for x in vm.desc.rotors])
    np.testing.assert_allclose(np.linalg.norm(pos[:, :2], axis=1), r["arm_length"], rtol=1e-15)
    angles = np.sort(np.mod(np.arctan2(pos[:, 1], pos[:, 0]), 2 * np.pi))
    start = np.pi / n if r.get("layout", "x") == "x" else 0.0
    np.testing.assert_allclose(angles, start + 2 * np.pi * np.arange(n) / n, atol=1e-12)
    assert spin.sum() == 0 and all(spin[i] != spin[(i + 1) % n] for i in range(n))

    D = vm.allocation
    assert D.shape == (4, n)
    assert np.linalg.matrix_rank(D) == 4
    np.testing.assert_allclose(D @ vm.allocation_pinv, np.eye(4), atol=1e-12)
    P = vm.allocation_pinv @ D
    np.testing.assert_allclose(P, P.T, atol=1e-12)
    # D f against the physics written out: Σ r_i × f_i e3, and a CCW rotor's CW reaction torque
    rng = np.random.default_rng(2)
    for _ in range(5):
        f = rng.uniform(0, 15, n)
        tau = sum(np.cross(pos[i], [0, 0, f[i]]) for i in range(n))
        tau = tau + np.array([0, 0, -vm.desc.moment_ratio * (spin * f).sum()])
        np.testing.assert_allclose(D @ f, np.r_[f.sum(), tau], atol=1e-12)
    assert (spin[np.array([x.spin for x in vm.desc.rotors]) > 0] == 1).all()
    first = r.get("first_spin", "ccw")
    assert spin[0] == (1 if first == "ccw" else -1)


@pytest.mark.parametrize("layout", ["x", "plus"])
@pytest.mark.parametrize("count", [4, 6, 8])
def test_generated_rotor_layouts(count, layout):
    text = GRIPPER.replace("count: 4", f"count: {count}\n  height: 0.05").replace(
        "layout: x", f"layout: {layout}").replace("time_constant: 0.03", "first_spin: cw")
    d = parse_text(text)
    pos = np.array([r.position for r in d.rotors])
    # rotor i at angle (i + ½)·2π/n for x (arms straddle the x axis), i·2π/n for plus
    a = 2 * np.pi * (np.arange(count) + (0.5 if layout == "x" else 0.0)) / count
    np.testing.assert_allclose(pos, np.column_stack([0.25 * np.cos(a), 0.25 * np.sin(a),
                                                     np.full(count, 0.05)]), atol=1e-15)
    assert [r.spin for r in d.rotors] == [-1, 1] * (count // 2)
    assert d.rotor_time_constant == 0.02  # the default


def _realizable(vm, w) -> bool:
    """Independent oracle: an LP (HiGHS) for some f in [0, f_max] with D f = w."""
    from scipy.optimize import linprog

    n = len(vm.f_max)
    r = linprog(np.zeros(n), A_eq=vm.allocation, b_eq=w, bounds=list(zip(np.zeros(n), vm.f_max)),
                method="highs")
    return r.status == 0


@pytest.mark.parametrize("name", PLANTS)
def test_tightened_thrust_bounds_are_tight_and_sufficient(name):
    """Lemma 2's interval: every torque of the box realizable inside it (an LP per corner),
    some corner not just outside; on a quadrotor it is the paper's D⁺ = D⁻¹ interval."""
    vm = model(name)
    lo, hi = vm.thrust_bounds_tightened
    assert 0 <= lo < vm.hover_thrust < hi <= vm.f_max.sum()
    tmax = vm.desc.body_torque_max
    corners = [np.array(s) * tmax for s in itertools.product([-1, 1], repeat=3)]
    for ft in np.linspace(lo, hi, 5):
        assert all(_realizable(vm, np.r_[ft, t]) for t in corners), ft
    assert not all(_realizable(vm, np.r_[lo * (1 - 1e-4), t]) for t in corners)
    assert not all(_realizable(vm, np.r_[hi * (1 + 1e-4), t]) for t in corners)
    if vm.desc.n_rotors == 4:  # the paper's formula: f_i = a_i f_t + b_iᵀτ, f = D⁻¹w
        P = np.linalg.inv(vm.allocation)
        shift = np.abs(P[:, 1:]) @ tmax
        assert lo == pytest.approx(np.max(shift / P[:, 0]), rel=1e-12)
        assert hi == pytest.approx(np.min((vm.f_max - shift) / P[:, 0]), rel=1e-12)


def max_abs_com(vm, rng):
    """max over the joint box of |c_i(η)| per axis: random samples, corners, then a bounded local
    maximisation from the best samples (the independent forward kinematics throughout)."""
    from scipy.optimize import minimize

    if not vm.k:
        return np.abs(com_offset(vm.desc, np.zeros(0)))
    lo, hi = vm.eta_lower, vm.eta_upper
    eta = np.vstack([rng.uniform(lo, hi, size=(1500, vm.k)),
                     np.array(list(itertools.product(*zip(lo, hi))))])
    c = np.abs(vm.arm_jets(eta, 0 * eta, 0 * eta).c)
    best = c.max(axis=0)
    for i in range(3):
        for e0 in eta[np.argsort(c[:, i])[-3:]]:
            r = minimize(lambda e: -abs(com_offset(vm.desc, e)[i]), e0, method="L-BFGS-B",
                         bounds=list(zip(lo, hi)))
            best[i] = max(best[i], -r.fun)
    return best


@pytest.mark.parametrize("name", PLANTS)
def test_d_com_bounds_the_com_offset(name):
    """Paper §III-B: d_CoM is the maximum |CoM shift| per axis over all arm configurations; the
    corridor constraint is only conservative if d_com is an upper bound."""
    vm = model(name)
    d = vm.d_com
    assert d.shape == (3,) and (d >= 0).all()
    assert d[0] > 0 and d[2] > 0  # every shipped vehicle's CoM sits off B in x and z
    cmax = max_abs_com(vm, np.random.default_rng(3))
    assert (d >= cmax - 1e-12).all(), (d, cmax)
    assert (d <= 1.05 * cmax + 1e-12).all(), (d, cmax)


def test_default_body_torque_max_is_the_rotor_capacity():
    text = GRIPPER.replace("body_torque_max: [1.5, 1.5, 0.15]\n", "")
    d = parse_text(text)
    arm = 0.25 * np.sqrt(0.5)  # x layout: |x| = |y| = L/√2
    np.testing.assert_allclose(d.body_torque_max, [2 * 18 * arm, 2 * 18 * arm, 0.016 * 2 * 18],
                               rtol=1e-12)


def test_load_vehicle_names_the_file_on_disk(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text(GRIPPER.replace("mass: 2.75", "mass: -2.75"))
    with pytest.raises(VehicleError) as ei:
        load_vehicle(p)
    (prob,) = ei.value.problems
    assert prob.file == str(p) and prob.line == 8 and prob.field == "base.mass"
    assert str(ei.value) == f"{p}:8: base.mass: expected a number > 0, found -2.75"
    assert ei.value.exit_code == 2 and isinstance(ei.value, ValueError)


# ------------------------------------------------------------------ validation messages
J0 = "      link: {name: upper_arm, radius: 0.03, mass: 0.16, com: [0.07, 0, 0], inertia: [5.0e-5, 2.8e-4, 2.8e-4]}"
BAD = [
    # id, old text, new text, field, expected, found (in full), line marker (default: new text)
    ("negative mass", "mass: 2.75", "mass: -1", "base.mass", 'a number > 0', '-1', None),
    ("zero mass", "mass: 2.75", "mass: 0", "base.mass", 'a number > 0', '0', None),
    ("negative link mass", J0, J0.replace("mass: 0.16", "mass: -0.16"),
     "arm.joints[0].link.mass", 'a number > 0', '-0.16', None),
    ("non-PD inertia", "inertia: [0.030, 0.030, 0.052]", "inertia: [0.030, -0.030, 0.052]",
     "base.inertia", 'a positive-definite inertia', 'eigenvalues [-0.03, 0.03, 0.052]', None),
    ("non-PD products of inertia", "inertia: [0.030, 0.030, 0.052]",
     "inertia: [0.030, 0.030, 0.052, 0.04, 0, 0]", "base.inertia", 'a positive-definite inertia',
     'eigenvalues [-0.01, 0.052, 0.07]', None),
    ("triangle inequality", "inertia: [0.030, 0.030, 0.052]", "inertia: [0.010, 0.010, 0.052]",
     "base.inertia", 'principal moments satisfying the triangle inequality (I1 + I2 ≥ I3)', '0.01 + 0.01 < 0.052', None),
    ("lower > upper", "lower: -0.5, upper: 2.0", "lower: 2.0, upper: -0.5",
     "arm.joints[0].limits", 'lower < upper', 'lower 2 ≥ upper -0.5', None),
    ("lower = upper", "lower: -2.2, upper: 2.2", "lower: 1.0, upper: 1.0",
     "arm.joints[1].limits", 'lower < upper', 'lower 1 ≥ upper 1', None),
    ("unknown rotor key", "time_constant: 0.03", "time_constant: 0.03\n  firts_spin: ccw",
     "rotors.firts_spin", "one of the keys ['layout', 'count', 'arm_length', 'height', 'max_thrust', 'moment_ratio', 'time_constant', 'first_spin', 'positions', 'prop_radius'] (did you mean 'first_spin'?)", "unknown key 'firts_spin'", "firts_spin"),
    ("unknown top key", "d_am: [0.50, 0.50, 0.49]", "d_am: [0.50, 0.50, 0.49]\ngripers: {}",
     "gripers", "one of the keys ['name', 'description', 'base', 'rotors', 'body_torque_max', 'arm', 'tool', 'gripper', 'd_am'] (did you mean 'gripper'?)", "unknown key 'gripers'", "gripers"),
    ("unknown joint key", "      origin: {xyz: [0.14, 0.0, 0.0]}\n      limits: {lower: -2.2",
     "      origin: {xyz: [0.14, 0.0, 0.0]}\n      limit: 1\n      limits: {lower: -2.2",
     "arm.joints[1].limit", "one of the keys ['name', 'type', 'axis', 'origin', 'limits', 'link'] (did you mean 'limits'?)", "unknown key 'limit'", "limit: 1"),
    ("odd rotor count", "count: 4", "count: 5", "rotors.count", 'an even integer ≥ 4 (quad, hexa, octo)', '5', None),
    ("too few rotors", "count: 4", "count: 2", "rotors.count", 'an even integer ≥ 4 (quad, hexa, octo)', '2', None),
    ("float rotor count", "count: 4", "count: 4.0", "rotors.count", 'an even integer ≥ 4 (quad, hexa, octo)', '4.0', None),
    ("odd explicit rotors", "layout: x\n  count: 4\n  arm_length: 0.25",
     "layout: explicit\n  positions:\n    - {position: [0.2, 0.2, 0], spin: ccw}\n"
     "    - {position: [-0.2, 0.2, 0], spin: cw}\n    - {position: [-0.2, -0.2, 0], spin: ccw}\n"
     "    - {position: [0.2, -0.2, 0], spin: cw}\n    - {position: [0.3, 0, 0], spin: cw}",
     "rotors.positions", 'an even number of rotors (n ≥ 2 pairs)', '5 rotors', "positions:"),
    ("unpaired spins", "layout: x\n  count: 4\n  arm_length: 0.25",
     "layout: explicit\n  positions:\n    - {position: [0.2, 0.2, 0], spin: ccw}\n"
     "    - {position: [-0.2, 0.2, 0], spin: ccw}\n    - {position: [-0.2, -0.2, 0], spin: ccw}\n"
     "    - {position: [0.2, -0.2, 0], spin: cw}",
     "rotors.positions", 'as many ccw as cw rotors (pairs)', '3 ccw, 1 cw', "positions:"),
    ("mass as string", "mass: 2.75", "mass: heavy", "base.mass", 'a number > 0',
     "string 'heavy'", None),
    ("mass as boolean", "mass: 2.75", "mass: true", "base.mass", 'a number > 0', 'boolean true', None),
    ("axis as string", "axis: [1, 0, 0]", "axis: x", "arm.joints[2].axis", 'a list',
     "string 'x'", None),
    ("axis too short", "axis: [1, 0, 0]", "axis: [1, 0]", "arm.joints[2].axis", 'a list of 3 items',
     '2 items', None),
    ("zero axis", "axis: [1, 0, 0]", "axis: [0, 0, 0]", "arm.joints[2].axis", 'a non-zero 3-vector (axis)',
     'the zero vector [0.0, 0.0, 0.0]', None),
    ("limits as list", "limits: {lower: -2.6, upper: 2.6, velocity: 5.5, effort: 2.5}",
     "limits: [-2.6, 2.6]", "arm.joints[2].limits", 'a mapping', 'a list of 2', None),
    ("joints as mapping", "arm:\n  joints:\n", "arm:\n  joints: {}\n  old_joints:\n",
     "arm.joints", 'a list', 'a mapping with keys []', "joints: {}"),
    ("rotors as number", "rotors:\n  layout: x", "rotors: 5\nold_rotors:\n  layout: x",
     "rotors", 'a mapping', '5', "rotors: 5"),
    ("unknown layout", "layout: x", "layout: hex", "rotors.layout", "one of ['x', 'plus', 'explicit']",
     "string 'hex'", None),
    ("joint type typo", "type: prismatic", "type: prismatik", "arm.joints[3].type",
     "one of ['revolute', 'prismatic'] (did you mean 'prismatic'?)", "string 'prismatik'", None),
    ("name as number", "name: am3dof_gripper", "name: 12", "name", "a name of 1 to 64 characters from [A-Za-z0-9_.-], not starting with '.' or '-'", '12', None),
    ("NaN mass", "mass: 2.75", "mass: .nan", "base.mass", 'a finite number > 0', 'nan', None),
    ("inf thrust", "max_thrust: 18.0", "max_thrust: .inf", "rotors.max_thrust", 'a finite number > 0',
     'inf', None),
    ("-inf CoM", J0, J0.replace("com: [0.07, 0, 0]", "com: [-.inf, 0, 0]"),
     "arm.joints[0].link.com[0]", 'a finite number', '-inf', None),
    ("integer too large for a float", "mass: 2.75", "mass: 1" + "0" * 400, "base.mass",
     'a finite number > 0', 'an integer of 401 digits', None),
    ("negative d_am", "d_am: [0.50, 0.50, 0.49]", "d_am: [0.50, -0.50, 0.49]", "d_am[1]",
     'a number > 0', '-0.5', None),
    ("zero velocity limit", "velocity: 0.1", "velocity: 0", "arm.joints[3].limits.velocity",
     'a number > 0 or a pair [lower, upper] with lower < 0 < upper', '0', None),
    ("short body_torque_max", "body_torque_max: [1.5, 1.5, 0.15]", "body_torque_max: [1.5, 1.5]",
     "body_torque_max", 'a list of 3 items', '2 items', None),
    ("missing base mass", "  mass: 2.75\n", "", "base.mass", 'this required field', 'nothing', "base:"),
    ("missing tool", "tool:\n  name: gripper\n  kind: gripper", "old_tool:\n  name: gripper\n"
     "  kind: gripper", "tool", 'this required field', 'nothing', "name: am3dof_gripper"),
    ("negative link radius", J0, J0.replace("radius: 0.03", "radius: -0.03"),
     "arm.joints[0].link.radius", 'a number > 0', '-0.03', None),
    ("negative prop radius", "prop_radius: 0.16", "prop_radius: -0.16", "rotors.prop_radius",
     'a number > 0', '-0.16', None),
    ("base size", "size: [0.22, 0.22, 0.14]", "size: [0.22, 0.22]", "base.size",
     'a list of 3 items', '2 items', None),
    ("huge tool size", "size: [0.08, 0.08, 0.04]", "size: [0.08, 80, 0.04]", "tool.size[1]",
     'a size in (0, 10] m', '80', None),
    ("collinear rotors", "layout: x\n  count: 4\n  arm_length: 0.25",
     "layout: explicit\n  positions:\n    - {position: [0.2, 0, 0], spin: ccw}\n"
     "    - {position: [0.1, 0, 0], spin: cw}\n    - {position: [-0.1, 0, 0], spin: ccw}\n"
     "    - {position: [-0.2, 0, 0], spin: cw}", "rotors", 'rotors that give independent thrust and torques about x, y and z (an allocation matrix of rank 4)',
     'rank 3', "rotors:"),
    ("missing effort", "velocity: 5.5, effort: 2.5}", "velocity: 5.5}",
     "arm.joints[2].limits.effort", 'this required field', 'nothing', None),
    ("missing max_thrust", "  max_thrust: 18.0\n", "", "rotors.max_thrust", 'this required field',
     'nothing', "rotors:"),
    ("bad tool parent", "parent: wrist_roll", "parent: wrist_rol", "tool.parent",
     "'base' or a joint name ['shoulder_pitch', 'elbow_pitch', 'wrist_roll', 'gripper_finger']",
     "'wrist_rol'", None),
    ("tool moves with the fingers", "parent: wrist_roll", "parent: gripper_finger", "tool.parent",
     'a joint before the gripper joint (the tool frame must not move with the fingers)', 'gripper_finger', None),
    ("unknown gripper joint", "joint: gripper_finger", "joint: finger", "gripper.joint",
     "a joint name ['shoulder_pitch', 'elbow_pitch', 'wrist_roll', 'gripper_finger']", "'finger'",
     None),
    ("gripper open beyond limit", "open: 0.04", "open: 0.05", "gripper.open",
     'a number in [0, 0.04]', '0.05', None),
    ("duplicate joint name", "name: elbow_pitch", "name: shoulder_pitch", "arm.joints[1].name",
     'unique joint names', "duplicate 'shoulder_pitch'",
     "name: shoulder_pitch\n      type: revolute\n      axis: [0, 1, 0]\n      origin: {xyz: [0.14"),
    ("arm joints and urdf", "arm:\n  joints:", "arm:\n  urdf: arm.urdf\n  joints:", "arm",
     'either joints or urdf', 'both', "arm:"),
    ("missing urdf file", "arm:\n  joints:", "arm:\n  urdf: no_such_arm.urdf\n  old_joints:",
     "arm.urdf", 'a readable URDF file (path relative to the vehicle file)', "no such file 'no_such_arm.urdf'", "urdf:"),
    # every other field, in full (issue 18: the user's contract is every word)
    ("missing gripper open", "  open: 0.04\n", "", "gripper.open", "this required field", "nothing",
     "gripper:"),
    ('missing base inertia', '  inertia: [0.030, 0.030, 0.052]\n', '',
     'base.inertia', 'this required field', 'nothing', 'base:'),
    ('negative base size', 'size: [0.22, 0.22, 0.14]', 'size: [-0.22, 0.22, 0.14]',
     'base.size[0]', 'a number > 0', '-0.22', None),
    ('tool size over 10 m', 'size: [0.08, 0.08, 0.04]', 'size: [0.08, 0.08, 10.5]',
     'tool.size[2]', 'a size in (0, 10] m', '10.5', None),
    ('missing velocity', 'upper: 2.2, velocity: 5.5, effort: 6.0}', 'upper: 2.2, effort: 6.0}',
     'arm.joints[1].limits.velocity', 'this required field', 'nothing', None),
    ('missing name', 'name: am3dof_gripper\n', '',
     'name', 'this required field', 'nothing', 'description:'),
    ('missing base', 'base:\n  mass: 2.75', 'old_base:\n  mass: 2.75',
     'base', 'this required field', 'nothing', 'name: am3dof_gripper'),
    ('missing rotors', 'rotors:\n  layout: x', 'old_rotors:\n  layout: x',
     'rotors', 'this required field', 'nothing', 'name: am3dof_gripper'),
    ('limits beside joints', 'arm:\n  joints:', 'arm:\n  limits: {}\n  joints:',
     'arm.limits', 'limits overrides only with a URDF arm (a YAML joint has its own limits)', 'limits beside joints', 'limits: {}'),
    ("gripper joint with inverted limits", "lower: 0.0, upper: 0.04", "lower: 0.05, upper: 0.04",
     "arm.joints[3].limits", "lower < upper", "lower 0.05 ≥ upper 0.04", None),
    ('missing joint name', '    - name: elbow_pitch\n      type: revolute', '    - type: revolute',
     'arm.joints[1].name', 'this required field', 'nothing', None),
    ('missing joint type', '    - name: elbow_pitch\n      type: revolute\n', '    - name: elbow_pitch\n',
     'arm.joints[1].type', 'this required field', 'nothing', None),
    ('missing joint axis', '    - name: elbow_pitch\n      type: revolute\n      axis: [0, 1, 0]\n', '    - name: elbow_pitch\n      type: revolute\n',
     'arm.joints[1].axis', 'this required field', 'nothing', None),
    ('missing joint limits', '      limits: {lower: -2.2, upper: 2.2, velocity: 5.5, effort: 6.0}\n', '',
     'arm.joints[1].limits', 'this required field', 'nothing', '- name: elbow_pitch'),
    ('missing joint link', '      link: {name: forearm, radius: 0.03, mass: 0.14, com: [0.07, 0, 0], inertia: [4.0e-5, 2.4e-4, 2.4e-4]}\n', '',
     'arm.joints[1].link', 'this required field', 'nothing', '- name: elbow_pitch'),
    ('bad joint name', '    - name: elbow_pitch', "    - name: 'elbow pitch'",
     'arm.joints[1].name', "a name of 1 to 64 characters from [A-Za-z0-9_.-], not starting with '.' or '-'", "string 'elbow pitch'", None),
    ('bad origin xyz', 'origin: {xyz: [0.14, 0.0, 0.0]}\n      limits: {lower: -2.2', 'origin: {xyz: [0.14, 0.0]}\n      limits: {lower: -2.2',
     'arm.joints[1].origin.xyz', 'a list of 3 items', '2 items', None),
    ('bad origin rpy', 'origin: {xyz: [0.14, 0.0, 0.0]}\n      limits: {lower: -2.2', 'origin: {xyz: [0.14, 0.0, 0.0], rpy: [0, x, 0]}\n      limits: {lower: -2.2',
     'arm.joints[1].origin.rpy[1]', 'a number', "string 'x'", None),
    ('origin as list', 'origin: {xyz: [0.14, 0.0, 0.0]}\n      limits: {lower: -2.2', 'origin: [0.14, 0.0, 0.0]\n      limits: {lower: -2.2',
     'arm.joints[1].origin', 'a mapping', 'a list of 3', None),
    ('origin unknown key', 'origin: {xyz: [0.14, 0.0, 0.0]}\n      limits: {lower: -2.2', 'origin: {xyz: [0.14, 0.0, 0.0], rp: [0, 0, 0]}\n      limits: {lower: -2.2',
     'arm.joints[1].origin.rp', "one of the keys ['xyz', 'rpy'] (did you mean 'rpy'?)", "unknown key 'rp'", None),
    ('missing lower', 'lower: -2.2, upper: 2.2,', 'upper: 2.2,',
     'arm.joints[1].limits.lower', 'this required field', 'nothing', None),
    ('missing upper', 'lower: -2.2, upper: 2.2,', 'lower: -2.2,',
     'arm.joints[1].limits.upper', 'this required field', 'nothing', None),
    ('bad lower', 'lower: -2.2, upper: 2.2,', 'lower: low, upper: 2.2,',
     'arm.joints[1].limits.lower', 'a number', "string 'low'", None),
    ('bad upper', 'lower: -2.2, upper: 2.2,', 'lower: -2.2, upper: .nan,',
     'arm.joints[1].limits.upper', 'a finite number', 'nan', None),
    ('velocity pair from zero', 'upper: 2.2, velocity: 5.5', 'upper: 2.2, velocity: [0, 5.5]',
     'arm.joints[1].limits.velocity', 'a pair [lower, upper] with lower < 0 < upper (the joint must be able to stand still and turn both ways)', '[0, 5.5]', None),
    ('effort pair to zero', 'upper: 2.2, velocity: 5.5, effort: 6.0', 'upper: 2.2, velocity: 5.5, effort: [-6.0, 0]',
     'arm.joints[1].limits.effort', 'a pair [lower, upper] with lower < 0 < upper (the joint must be able to stand still and turn both ways)', '[-6, 0]', None),
    ('velocity as string', 'upper: 2.2, velocity: 5.5', 'upper: 2.2, velocity: fast',
     'arm.joints[1].limits.velocity', 'a number > 0 or a pair [lower, upper] with lower < 0 < upper', "string 'fast'", None),
    ('bad link name', 'link: {name: forearm,', 'link: {name: -forearm,',
     'arm.joints[1].link.name', "a name of 1 to 64 characters from [A-Za-z0-9_.-], not starting with '.' or '-'", "string '-forearm'", None),
    ('bad link inertia', 'link: {name: forearm, radius: 0.03, mass: 0.14, com: [0.07, 0, 0], inertia: [4.0e-5, 2.4e-4, 2.4e-4]}', 'link: {name: forearm, radius: 0.03, mass: 0.14, com: [0.07, 0, 0], inertia: [4.0e-5, 2.4e-4]}',
     'arm.joints[1].link.inertia', 'an inertia [ixx, iyy, izz] or [ixx, iyy, izz, ixy, ixz, iyz] or {ixx:, iyy:, izz:, ...} in kg·m²', 'a list of 2', None),
    ('missing link mass', 'link: {name: forearm, radius: 0.03, mass: 0.14,', 'link: {name: forearm, radius: 0.03,',
     'arm.joints[1].link.mass', 'this required field', 'nothing', None),
    ('huge link radius', 'link: {name: forearm, radius: 0.03,', 'link: {name: forearm, radius: 12,',
     'arm.joints[1].link.radius', 'a size in (0, 10] m', '12', None),
    ('tool as list', 'tool:\n  name: gripper\n', 'tool: [1]\nold_tool:\n  name: gripper\n',
     'tool', 'a mapping', 'a list of 1', 'tool: [1]'),
    ('bad tool name', '  name: gripper\n  kind: gripper', '  name: the gripper\n  kind: gripper',
     'tool.name', "a name of 1 to 64 characters from [A-Za-z0-9_.-], not starting with '.' or '-'", "string 'the gripper'", None),
    ('bad tool kind', '  kind: gripper', '  kind: grabber',
     'tool.kind', "one of ['camera', 'gripper', 'sensor', 'none']", "string 'grabber'", None),
    ('bad tool origin', 'origin: {xyz: [0.09, 0.0, 0.0]}', 'origin: {xyz: [0.09, 0.0, 0.0], rpy: 1}',
     'tool.origin.rpy', 'a list', '1', None),
    ('tool unknown key', '  kind: gripper', '  kind: gripper\n  frame: x',
     'tool.frame', "one of the keys ['name', 'kind', 'parent', 'origin', 'size'] (did you mean 'name'?)", "unknown key 'frame'", 'frame: x'),
    ('gripper as list', 'gripper:\n  joint: gripper_finger', 'gripper: [1]\nold_gripper:\n  joint: gripper_finger',
     'gripper', 'a mapping', 'a list of 1', 'gripper: [1]'),
    ('missing gripper joint', '  joint: gripper_finger\n', '',
     'gripper.joint', 'this required field', 'nothing', 'gripper:'),
    ('missing gripper closed', '  closed: 0.005\n', '',
     'gripper.closed', 'this required field', 'nothing', 'gripper:'),
    ('gripper closed beyond limit', 'closed: 0.005', 'closed: -0.01',
     'gripper.closed', 'a number in [0, 0.04]', '-0.01', None),
    ('gripper joint base', 'joint: gripper_finger', 'joint: base',
     'gripper.joint', "a joint name ['shoulder_pitch', 'elbow_pitch', 'wrist_roll', 'gripper_finger']", "'base'", None),
    ('base as number', 'base:\n  mass: 2.75', 'base: 3\nold_base:\n  mass: 2.75',
     'base', 'a mapping', '3', 'base: 3'),
    ('bad base name', 'base:\n  mass: 2.75', 'base:\n  name: 3\n  mass: 2.75',
     'base.name', "a name of 1 to 64 characters from [A-Za-z0-9_.-], not starting with '.' or '-'", '3', 'name: 3'),
    ('bad base com', 'com: [-0.03, 0.0, 0.0]', 'com: [-0.03, 0.0]',
     'base.com', 'a list of 3 items', '2 items', None),
    ('base size too large', 'size: [0.22, 0.22, 0.14]', 'size: [0.22, 0.22, 14]',
     'base.size[2]', 'a size in (0, 10] m', '14', None),
    ('positions with layout x', '  arm_length: 0.25\n', '  arm_length: 0.25\n  positions: []\n',
     'rotors.positions', 'no explicit positions unless layout: explicit', 'layout x', 'positions: []'),
    ('missing arm_length', '  arm_length: 0.25\n', '',
     'rotors.arm_length', 'the rotor arm length (m) for a generated layout', 'nothing', 'rotors:'),
    ('bad arm_length', 'arm_length: 0.25', 'arm_length: -0.25',
     'rotors.arm_length', 'a number > 0', '-0.25', None),
    ('bad height', '  arm_length: 0.25\n', '  arm_length: 0.25\n  height: low\n',
     'rotors.height', 'a number', "string 'low'", 'height: low'),
    ('bad first_spin', '  arm_length: 0.25\n', '  arm_length: 0.25\n  first_spin: left\n',
     'rotors.first_spin', "one of ['ccw', 'cw']", "string 'left'", 'first_spin: left'),
    ('zero time constant', 'time_constant: 0.03', 'time_constant: 0',
     'rotors.time_constant', 'a number > 0', '0', None),
    ('missing moment_ratio', '  moment_ratio: 0.016\n', '',
     'rotors.moment_ratio', 'this required field', 'nothing', 'rotors:'),
    ('bad moment_ratio', 'moment_ratio: 0.016', 'moment_ratio: -0.016',
     'rotors.moment_ratio', 'a number > 0', '-0.016', None),
    ('explicit without positions', 'layout: x\n  count: 4\n  arm_length: 0.25', 'layout: explicit',
     'rotors.positions', 'a list', 'nothing (null)', 'rotors:'),
    ('three explicit rotors', 'layout: x\n  count: 4\n  arm_length: 0.25', 'layout: explicit\n  positions:\n    - {position: [0.2, 0.2, 0], spin: ccw}\n    - {position: [-0.2, 0.2, 0], spin: cw}\n    - {position: [-0.2, -0.2, 0], spin: ccw}',
     'rotors.positions', 'a list of at least 4 items', '3 items', 'positions:'),
    ('explicit rotor not a mapping', 'layout: x\n  count: 4\n  arm_length: 0.25', 'layout: explicit\n  positions:\n    - {position: [0.2, 0.2, 0], spin: ccw}\n    - {position: [-0.2, 0.2, 0], spin: cw}\n    - {position: [-0.2, -0.2, 0], spin: ccw}\n    - [0.2, -0.2, 0]',
     'rotors.positions[3]', 'a mapping', 'a list of 3', '- [0.2, -0.2, 0]'),
    ('explicit rotor without spin', 'layout: x\n  count: 4\n  arm_length: 0.25', 'layout: explicit\n  positions:\n    - {position: [0.2, 0.2, 0], spin: ccw}\n    - {position: [-0.2, 0.2, 0], spin: cw}\n    - {position: [-0.2, -0.2, 0], spin: ccw}\n    - {position: [0.2, -0.2, 0]}',
     'rotors.positions[3].spin', 'this required field', 'nothing', '- {position: [0.2, -0.2, 0]}'),
    ('explicit rotor without position', 'layout: x\n  count: 4\n  arm_length: 0.25', 'layout: explicit\n  positions:\n    - {position: [0.2, 0.2, 0], spin: ccw}\n    - {position: [-0.2, 0.2, 0], spin: cw}\n    - {position: [-0.2, -0.2, 0], spin: ccw}\n    - {spin: cw}',
     'rotors.positions[3].position', 'this required field', 'nothing', '- {spin: cw}'),
    ('explicit rotor bad spin', 'layout: x\n  count: 4\n  arm_length: 0.25', 'layout: explicit\n  positions:\n    - {position: [0.2, 0.2, 0], spin: ccw}\n    - {position: [-0.2, 0.2, 0], spin: cw}\n    - {position: [-0.2, -0.2, 0], spin: ccw}\n    - {position: [0.2, -0.2, 0], spin: cww}',
     'rotors.positions[3].spin', "one of ['ccw', 'cw'] (did you mean 'cw'?)", "string 'cww'", '- {position: [0.2, -0.2, 0], spin: cww}'),
    ('explicit rotor bad position', 'layout: x\n  count: 4\n  arm_length: 0.25', 'layout: explicit\n  positions:\n    - {position: [0.2, 0.2, 0], spin: ccw}\n    - {position: [-0.2, 0.2, 0], spin: cw}\n    - {position: [-0.2, -0.2, 0], spin: ccw}\n    - {position: [0.2, -0.2], spin: cw}',
     'rotors.positions[3].position', 'a list of 3 items', '2 items', '- {position: [0.2, -0.2], spin: cw}'),
    ('negative body_torque_max', 'body_torque_max: [1.5, 1.5, 0.15]', 'body_torque_max: [1.5, 1.5, -0.15]',
     'body_torque_max[2]', 'a number > 0', '-0.15', None),
    ('description as number', 'description: Quadrotor + 3-DoF arm + prismatic gripper', 'description: 3',
     'description', 'a string', '3', None),
    ('short d_am', 'd_am: [0.50, 0.50, 0.49]', 'd_am: [0.50, 0.50]',
     'd_am', 'a list of 3 items', '2 items', None),
    ('arm as list', 'arm:\n  joints:', 'arm: [1]\nold_arm:\n  joints:',
     'arm', 'a mapping', 'a list of 1', 'arm: [1]'),
    ('urdf as number', 'arm:\n  joints:', 'arm:\n  urdf: 3\n  old_joints:',
     'arm.urdf', 'a non-empty string', '3', 'urdf: 3'),
    ('arm unknown key', 'arm:\n  joints:', 'arm:\n  joint: 1\n  joints:',
     'arm.joint', "one of the keys ['joints', 'urdf', 'limits'] (did you mean 'joints'?)", "unknown key 'joint'", 'joint: 1'),
]


def line_of(text: str, marker: str) -> int:
    return text.count("\n", 0, text.index(marker)) + 1


@pytest.mark.parametrize("case", BAD, ids=[b[0] for b in BAD])
def test_each_invalid_field_has_its_own_message(case):
    _, old, new, field, expected, found, marker = case
    assert GRIPPER.count(old) >= 1
    text = GRIPPER.replace(old, new, 1)
    with pytest.raises(VehicleError) as ei:
        parse_text(text)
    probs = [p for p in ei.value.problems if p.field == field]
    assert probs, f"no problem for {field}: {[str(p) for p in ei.value.problems]}"
    p = probs[0]
    assert p.file == "v.yaml"
    assert p.line == line_of(text, marker or new), str(p)
    assert (p.expected, p.found) == (expected, found), str(p)
    assert f"v.yaml:{p.line}: {field}: expected {expected}, found {found}" in str(ei.value)
    # one fault, one message (sections renamed old_* to break them add their own "unknown key")
    others = [q for q in ei.value.problems
              if q is not p and not q.field.startswith(("old_", "arm.old_"))]
    assert not others, [str(q) for q in ei.value.problems]


def test_all_problems_are_reported_at_once():
    text = (GRIPPER.replace("mass: 2.75", "mass: -1").replace("count: 4", "count: 5")
            .replace("lower: -0.5, upper: 2.0", "lower: 2.0, upper: 1.0")
            .replace("moment_ratio: 0.016", "moment_ratio: 0.016\n  heigth: 0.0")
            .replace("joint: gripper_finger", "joint: finger")
            .replace("inertia: [1.0e-4, 6.0e-5, 1.0e-4]", "inertia: [1.0e-4, 6.0e-5, 1.0]")
            .replace("d_am: [0.50, 0.50, 0.49]", "d_am: [0.50, .nan, 0.49]"))
    with pytest.raises(VehicleError) as ei:
        parse_text(text)
    fields = [p.field for p in ei.value.problems]
    assert sorted(fields) == sorted(["base.mass", "rotors.count", "arm.joints[0].limits",
                                     "rotors.heigth", "gripper.joint",
                                     "arm.joints[2].link.inertia", "d_am[1]"])
    assert all(p.line is not None and p.file == "v.yaml" for p in ei.value.problems)
    assert len(str(ei.value).splitlines()) == 7


@pytest.mark.parametrize("text,found", [("- 1\n- 2\n", "a list of 2"), ("42\n", "42"),
                                        ("null\n", "nothing (null)")])
def test_document_that_is_not_a_mapping(text, found):
    msg = f"v.yaml:1: (document): expected a mapping, found {found}"
    with pytest.raises(VehicleError, match=re.escape(msg)):
        parse_text(text)


# ------------------------------------------------------------------ URDF arm == YAML arm
REF_BASE = "base:\n  mass: 2.7\n  com: [0.0, 0.0, 0.0]\n  inertia: [0.030, 0.030, 0.052]\n"


def test_urdf_arm_equals_yaml_arm():
    # the plant's arm on the base that tests/data/am4dof_urdf.yaml + the URDF root link make up
    # (the plant's own base may be retuned without touching the arm)
    text = (ROOT / "plants" / "am4dof_camera.yaml").read_text()
    text, n = re.subn(r"^base:\n(?:[ \t]+.*\n)+", REF_BASE, text, flags=re.M)
    assert n == 1
    a = VehicleModel(parse_text(text, "am4dof_camera.yaml"))
    b = model(str(DATA / "am4dof_urdf.yaml"))
    assert b.desc.joint_names == a.desc.joint_names
    assert [j.kind for j in b.desc.joints] == [j.kind for j in a.desc.joints]
    assert b.m_t == pytest.approx(a.m_t, rel=1e-15)
    # the URDF root link merged into the base gives the plant's base exactly
    assert b.desc.base.mass == pytest.approx(2.7, rel=1e-15)
    np.testing.assert_allclose(b.desc.base.com, 0.0, atol=1e-17)
    np.testing.assert_allclose(b.desc.base.inertia, a.desc.base.inertia, atol=1e-15)
    for ja, jb in zip(a.desc.joints, b.desc.joints):
        assert (jb.lower, jb.upper, jb.velocity, jb.effort) == (ja.lower, ja.upper, ja.velocity,
                                                                ja.effort)
        assert jb.link.mass == pytest.approx(ja.link.mass, rel=1e-14)
    rng = np.random.default_rng(4)
    da, db = a.model.createData(), b.model.createData()
    for _ in range(25):
        eta = rng.uniform(a.eta_lower, a.eta_upper)
        np.testing.assert_allclose(b.com_offset(eta), a.com_offset(eta), atol=1e-15)
        np.testing.assert_allclose(b.com_offset(eta), com_offset(b.desc, eta), atol=1e-15)
        for (Ra, pa), (Rb, pb) in zip([a.tool_in_body(eta)], [b.tool_in_body(eta)]):
            np.testing.assert_allclose(Rb, Ra, atol=1e-14)
            np.testing.assert_allclose(pb, pa, atol=1e-15)
        q, v, acc = random_q(a, rng)
        np.testing.assert_allclose(pin.rnea(b.model, db, q, v, acc),
                                   pin.rnea(a.model, da, q, v, acc), atol=1e-12)
        np.testing.assert_allclose(pin.crba(b.model, db, q), pin.crba(a.model, da, q), atol=1e-14)
    np.testing.assert_allclose(b.d_com, a.d_com, atol=1e-14)


URDF_LINK = ('<link name="{n}"><inertial><origin xyz="0.1 0 0"/><mass value="0.1"/>'
             '<inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>')
URDF_JOINT = ('<joint name="{n}" type="{t}"><parent link="{p}"/><child link="{c}"/>'
              '<origin xyz="0.1 0.02 -0.03" rpy="0.2 -0.3 0.4"/><axis xyz="{a}"/>'
              '<limit lower="-1" upper="1" velocity="1" effort="{e}"/></joint>')


def urdf_vehicle(tmp_path, links, joints, parent="j1", axes=()):
    axes = list(axes) + ["0 1 0"] * len(joints)
    body = "".join(URDF_LINK.format(n=n) for n in links) + "".join(
        URDF_JOINT.format(n=n, t=t, p=p, c=c, e=e, a=a) for (n, t, p, c, e), a in zip(joints, axes))
    (tmp_path / "arm.urdf").write_text(f'<?xml version="1.0"?><robot name="a">{body}</robot>')
    text = (ROOT / "plants" / "quad_boom.yaml").read_text().replace(
        "tool:\n", "arm:\n  urdf: arm.urdf\ntool:\n").replace("parent: base", f"parent: {parent}")
    (tmp_path / "v.yaml").write_text(text)
    return tmp_path / "v.yaml"


def test_urdf_arm_loads(tmp_path):
    kinds = ["revolute", "prismatic", "revolute", "prismatic", "revolute"]
    axes = ["1 0 0", "0 0 1", "0 1 0", "0 -1 0", "0.6 0 -0.8"]
    links = ["r", "a", "b", "c", "d", "e"]
    joints = [(f"j{i + 1}", kinds[i], links[i], links[i + 1], i + 1) for i in range(5)]
    v = urdf_vehicle(tmp_path, links, joints, parent="j5", axes=axes)
    d = load_vehicle(v)
    assert d.joint_names == [f"j{i}" for i in range(1, 6)] and [j.kind for j in d.joints] == kinds
    assert [j.effort for j in d.joints] == [1, 2, 3, 4, 5]
    assert d.total_mass == pytest.approx(2.8 + 0.6)  # root link merged into the base
    assert d.base.com[0] == pytest.approx(0.1 * 0.1 / 2.9 + 2.8 * 0.02 / 2.9)
    assert d.tool.parent == 4
    # the arm against Pinocchio's own reading of the URDF (fixed base at B)
    ref = pin.buildModelFromUrdf(str(tmp_path / "arm.urdf"))
    rd = ref.createData()
    vm = VehicleModel(d)
    rng = np.random.default_rng(9)
    for _ in range(10):
        eta = rng.uniform(-1, 1, 5)
        pin.forwardKinematics(ref, rd, eta)
        pin.framesForwardKinematics(vm.model, vm.data, vm.q_body(eta))
        for i in range(5):
            M = vm.data.oMf[vm.link_frames[i]]
            np.testing.assert_allclose(M.homogeneous, rd.oMi[i + 1].homogeneous, atol=1e-14)
        # quad_boom base 2.8 kg at [0.02, 0, -0.01]; root link and 5 links 0.1 kg at x = 0.1
        coms = [np.array([0.1, 0, 0])] + [rd.oMi[i].act(np.array([0.1, 0, 0])) for i in range(1, 6)]
        c_ref = (2.8 * np.array([0.02, 0.0, -0.01]) + 0.1 * sum(coms)) / 3.4
        np.testing.assert_allclose(vm.com_offset(eta), c_ref, atol=1e-15)


@pytest.mark.parametrize("links,joints,field,expected", [
    (["r", "a", "b"], [("j1", "revolute", "r", "a", 1), ("j2", "revolute", "r", "b", 1)],
     "joint j2", "a serial chain"),
    (["r", "a"], [("j1", "revolute", "r", "a", 0)], "joint 'j1' limit.effort", "effort limit > 0"),
    (["r", "a"], [("j1", "floating", "r", "a", 1)], "joint j1", "revolute or prismatic"),
])
def test_invalid_urdf_arm_is_reported(tmp_path, links, joints, field, expected):
    v = urdf_vehicle(tmp_path, links, joints)
    with pytest.raises(VehicleError) as ei:
        load_vehicle(v)
    (p,) = ei.value.problems  # no follow-up noise about tool.parent naming a joint
    assert p.file == str(tmp_path / "arm.urdf") and p.field == field and expected in p.expected


GOOD_INERTIA = 'ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"'
GOOD_LIMIT = 'lower="-1" upper="1" velocity="1" effort="1"'
BAD_URDF = [  # (id, old text of the URDF, new text, field, expected, found)
    ("negative inertia", GOOD_INERTIA, GOOD_INERTIA.replace('izz="1e-4"', 'izz="-1e-4"'),
     "link 'r' inertial.inertia", "a positive-definite inertia", "eigenvalues"),
    ("indefinite inertia", GOOD_INERTIA, GOOD_INERTIA.replace('ixy="0"', 'ixy="3e-4"'),
     "link 'r' inertial.inertia", "a positive-definite inertia", "eigenvalues"),
    ("triangle inequality", GOOD_INERTIA, GOOD_INERTIA.replace('izz="1e-4"', 'izz="5e-4"'),
     "link 'r' inertial.inertia", "triangle inequality", "<"),
    ("nan inertia", GOOD_INERTIA, GOOD_INERTIA.replace('iyy="1e-4"', 'iyy="nan"'),
     "link 'r' inertial.inertia.iyy", "1 finite number(s)", "'nan'"),
    ("negative mass", '<mass value="0.1"/>', '<mass value="-0.1"/>',
     "link 'r' inertial.mass.value", "a mass > 0 kg", "-0.1"),
    ("zero axis", '<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>',
     "joint 'j1' axis.xyz", "a non-zero axis", "'0 0 0'"),
    ("two-number axis", '<axis xyz="0 1 0"/>', '<axis xyz="0 1"/>',
     "joint 'j1' axis.xyz", "3 finite number(s)", "'0 1'"),
    ("inf origin", '<origin xyz="0.1 0.02 -0.03"', '<origin xyz="0.1 inf -0.03"',
     "joint 'j1' origin.xyz", "3 finite number(s)", "inf"),
    ("nan limit", GOOD_LIMIT, GOOD_LIMIT.replace('upper="1"', 'upper="nan"'),
     "joint 'j1' limit.upper", "1 finite number(s)", "'nan'"),
    ("inverted limits", GOOD_LIMIT, GOOD_LIMIT.replace('lower="-1"', 'lower="2"'),
     "joint 'j1' limit", "lower < upper", "lower 2, upper 1"),
    ("zero velocity", GOOD_LIMIT, GOOD_LIMIT.replace('velocity="1"', 'velocity="0"'),
     "joint 'j1' limit.velocity", "a velocity limit > 0", "0"),
    ("no limit", f"<limit {GOOD_LIMIT}/>", "", "joint 'j1' limit", "a <limit", "nothing"),
    ("hostile joint name", 'joint name="j1"', 'joint name="j1&quot;);system(&quot;x"',
     "joint name", "a name of 1 to 64 characters", "j1\");system("),
    ("hostile link name", '<link name="a">', '<link name="a&#10;#define">',
     "link name", "a name of 1 to 64 characters", "\\n#define"),
]


@pytest.mark.parametrize("case", BAD_URDF, ids=[c[0] for c in BAD_URDF])
def test_malformed_urdf_is_reported_naming_the_element(tmp_path, case):
    """Each malformed element gives one problem with the URDF's file, line and element, before
    Pinocchio reads the file (which accepts these and crashes or yields NaN later)."""
    _, old, new, field, expected, found = case
    v = urdf_vehicle(tmp_path, ["r", "a"], [("j1", "revolute", "r", "a", 1)])
    urdf = tmp_path / "arm.urdf"
    text = urdf.read_text().replace("><", ">\n<")
    assert old in text
    urdf.write_text(text.replace(old, new, 1))
    with pytest.raises(VehicleError) as ei:
        load_vehicle(v)
    probs = [p for p in ei.value.problems if p.field == field]
    assert len(probs) == 1, [str(p) for p in ei.value.problems]
    p = probs[0]
    assert p.file == str(urdf) and expected in p.expected and found in p.found, str(p)
    if new:  # the line of the changed element
        lines = urdf.read_text().splitlines()
        assert p.line == next(i for i, ln in enumerate(lines, 1) if new in ln), str(p)


def test_unreadable_urdf_is_reported(tmp_path):
    (tmp_path / "arm.urdf").write_text("<robot name='a'><link name='x'></robot>")
    text = GRIPPER.replace("arm:\n  joints:", "arm:\n  urdf: arm.urdf\n  old:")
    (tmp_path / "v.yaml").write_text(text)
    with pytest.raises(VehicleError) as ei:
        load_vehicle(tmp_path / "v.yaml")
    fields = {p.field: p for p in ei.value.problems}
    assert set(fields) == {"arm.old", ""}, [str(p) for p in ei.value.problems]
    assert fields[""].file == str(tmp_path / "arm.urdf") and "well-formed XML" in fields[""].expected


# ------------------------------------------------------------------ URDF out
@pytest.mark.parametrize("name", PLANTS + [str(DATA / "am4dof_urdf.yaml")])
def test_vehicle_urdf_loads_back_into_pinocchio(name):
    vm = model(name)
    text = vehicle_urdf(vm.desc)
    m = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
    m.gravity = pin.Motion(np.array([0.0, 0.0, -G]), np.zeros(3))
    d = m.createData()
    assert [m.names[i] for i in range(2, m.njoints)] == vm.desc.joint_names
    assert sum(i.mass for i in m.inertias) == pytest.approx(vm.m_t, rel=1e-9)
    assert m.existFrame("base_link") and m.existFrame("tool")
    rng = np.random.default_rng(6)
    dv = vm.model.createData()
    for _ in range(10):
        q, v, a = random_q(vm, rng)
        np.testing.assert_allclose(pin.centerOfMass(m, d, q), pin.centerOfMass(vm.model, dv, q),
                                   atol=1e-9)
        pin.framesForwardKinematics(m, d, q)
        pin.framesForwardKinematics(vm.model, dv, q)
        T1, T2 = d.oMf[m.getFrameId("tool")], dv.oMf[vm.tool_frame]
        np.testing.assert_allclose(T1.homogeneous, T2.homogeneous, atol=1e-8)
        np.testing.assert_allclose(pin.rnea(m, d, q, v, a), pin.rnea(vm.model, dv, q, v, a),
                                   atol=1e-6)


# ------------------------------------------------------------------ values, defaults, warnings
def test_documented_defaults():
    """README "Vehicle files": time_constant 0.02 s, height 0, com 0, tool parent the last joint;
    and the defaults the README does not state yet (a layout x of count 4, first spin ccw, the
    tool named 'tool' of kind 'none', a base 'base_link', link i named 'link<i>')."""
    text = (GRIPPER.replace("  layout: x\n  count: 4\n", "").replace("  time_constant: 0.03\n", "")
            .replace("  com: [-0.03, 0.0, 0.0]      # battery slid aft to balance the arm\n", "")
            .replace("  name: gripper\n  kind: gripper\n  parent: wrist_roll\n", "")
            .replace("gripper:\n  joint: gripper_finger\n  open: 0.04\n  closed: 0.005\n", "")
            .replace("link: {name: forearm, ", "link: {"))
    d = parse_text(text)
    assert d.rotor_time_constant == 0.02
    assert d.base.com.tolist() == [0.0, 0.0, 0.0] and d.base.name == "base_link"
    assert d.tool.parent == 3 and (d.tool.name, d.tool.kind) == ("tool", "none")
    assert d.joints[1].link.name == "link2" and d.joints[0].link.name == "upper_arm"
    a = np.pi / 4 + np.pi / 2 * np.arange(4)
    np.testing.assert_allclose([r.position for r in d.rotors],
                               np.column_stack([0.25 * np.cos(a), 0.25 * np.sin(a), np.zeros(4)]),
                               atol=1e-15)
    assert [r.spin for r in d.rotors] == [1, -1, 1, -1] and d.gripper is None
    # a vehicle without an arm: the tool's default parent is the base
    boom = (ROOT / "plants" / "quad_boom.yaml").read_text().replace("  parent: base\n", "")
    assert parse_text(boom).tool.parent == -1


def test_gripper_tool_and_kinds():
    d = parse_text(GRIPPER)
    assert (d.gripper.joint, d.gripper.open, d.gripper.closed) == (3, 0.04, 0.005)
    assert (d.tool.name, d.tool.kind, d.tool.parent) == ("gripper", "gripper", 2)
    np.testing.assert_allclose(d.tool.origin_p, [0.09, 0, 0])
    np.testing.assert_allclose(d.tool.size, [0.08, 0.08, 0.04])
    for kind in ("camera", "gripper", "sensor", "none"):
        assert parse_text(GRIPPER.replace("  kind: gripper", f"  kind: {kind}")).tool.kind == kind
    # the gripper joint itself, or a joint after it, may not carry the tool; one before it may
    for parent in ("shoulder_pitch", "base"):
        t = parse_text(GRIPPER.replace("parent: wrist_roll", f"parent: {parent}")).tool
        assert t.parent == {"shoulder_pitch": 0, "base": -1}[parent]


def _hexa_urdf(overrides: str) -> str:
    return (DATA / "hexa_3dof_urdf.yaml").read_text().replace(
        "arm: {urdf: hexa_3dof_arm.urdf}",
        "arm:\n  urdf: " + str(DATA / "hexa_3dof_arm.urdf") + "\n  limits:\n" + overrides)


def test_urdf_limit_overrides_replace_each_field():
    base = parse_text(_hexa_urdf("    joint1: {}\n"))
    j1, j2, j3 = parse_text(_hexa_urdf(
        "    joint1: {lower: -0.5, upper: 0.7, velocity: 2.0, effort: [-1.0, 3.0]}\n"
        "    joint2: {velocity: [-1.5, 2.5]}\n")).joints
    assert (j1.lower, j1.upper, j1.velocity_range, j1.effort_range) == (-0.5, 0.7, (-2.0, 2.0),
                                                                        (-1.0, 3.0))
    b2 = base.joints[1]
    assert (j2.lower, j2.upper, j2.effort_range) == (b2.lower, b2.upper, b2.effort_range)
    assert j2.velocity_range == (-1.5, 2.5)
    assert [(j.lower, j.upper, j.velocity_range, j.effort_range) for j in (j3,)] == \
        [(base.joints[2].lower, base.joints[2].upper, base.joints[2].velocity_range,
          base.joints[2].effort_range)]


@pytest.mark.parametrize("override,field,expected,found", [
    ("{lower: 0.8, upper: 0.7}", "arm.limits.joint1", "lower < upper", "lower 0.8 ≥ upper 0.7"),
    ("{lower: 0.7, upper: 0.7}", "arm.limits.joint1", "lower < upper", "lower 0.7 ≥ upper 0.7"),
    ("{lower: x}", "arm.limits.joint1.lower", "a number", "string 'x'"),
    ("{upper: .nan}", "arm.limits.joint1.upper", "a finite number", "nan"),
    ("{velocity: [0.5, 2]}", "arm.limits.joint1.velocity",
     "a pair [lower, upper] with lower < 0 < upper (the joint must be able to stand still and "
     "turn both ways)", "[0.5, 2]"),
    ("{effort: 0}", "arm.limits.joint1.effort",
     "a number > 0 or a pair [lower, upper] with lower < 0 < upper", "0"),
    ("{lowr: 1}", "arm.limits.joint1.lowr",
     "one of the keys ['lower', 'upper', 'velocity', 'effort'] (did you mean 'lower'?)",
     "unknown key 'lowr'"),
    ("[1]", "arm.limits.joint1", "a mapping", "a list of 1"),
])
def test_bad_urdf_limit_overrides(override, field, expected, found):
    text = _hexa_urdf(f"    joint1: {override}\n")
    with pytest.raises(VehicleError) as ei:
        parse_text(text)
    (p,) = ei.value.problems
    assert (p.field, p.line, p.expected, p.found) == (field, line_of(text, "joint1:"), expected,
                                                      found)


def test_load_vehicle_of_a_missing_file(tmp_path):
    with pytest.raises(InputError) as ei:  # (yamlio's: not a VehicleError, see mission._Plants)
        load_vehicle(tmp_path / "none.yaml")
    (p,) = ei.value.problems
    assert (p.file, p.expected) == (str(tmp_path / "none.yaml"), "a readable vehicle file")


def test_urdf_root_link_is_merged_into_the_base(tmp_path):
    """The URDF's root link (0.1 kg at x = 0.1 m) joins quad_boom's base: masses add, the CoM is
    their weighted mean, the inertia is Pinocchio's sum of the two spatial inertias; the base
    keeps its name and box."""
    v = urdf_vehicle(tmp_path, ["r", "a"], [("j1", "revolute", "r", "a", 1)])
    d = load_vehicle(v)
    boom = load_vehicle(ROOT / "plants" / "quad_boom.yaml").base
    ref = pin.Inertia(boom.mass, boom.com, boom.inertia) + pin.Inertia(
        0.1, np.array([0.1, 0, 0]), 1e-4 * np.eye(3))
    assert d.base.mass == pytest.approx(ref.mass, rel=1e-15)
    np.testing.assert_allclose(d.base.com, ref.lever, atol=1e-15)
    np.testing.assert_allclose(d.base.inertia, ref.inertia, atol=1e-15)
    assert d.base.name == boom.name and d.base.size.tolist() == boom.size.tolist()


@pytest.mark.parametrize("sign", [1, -1])
def test_default_body_torque_max_of_an_uneven_layout(sign):
    """Explicit rotors off centre (and mirrored: sign −1): each axis's capacity is the weaker
    side's, all its rotors at f_max and the others at 0 — τx = f·min(Σ_{y>0} y, Σ_{y<0} |y|),
    τy likewise in x, τz = c·f·min(#ccw, #cw)."""
    xy = sign * np.array([[0.2, 0.1], [-0.3, 0.1], [-0.3, -0.4], [0.2, -0.4]])
    rotors = "".join(f"    - {{position: [{x:g}, {y:g}, 0], spin: {s}}}\n"
                     for (x, y), s in zip(xy, ["ccw", "cw", "ccw", "cw"]))
    text = GRIPPER.replace("body_torque_max: [1.5, 1.5, 0.15]\n", "").replace(
        "layout: x\n  count: 4\n  arm_length: 0.25\n", "layout: explicit\n  positions:\n" + rotors)
    d = parse_text(text)
    assert [r.position.tolist() for r in d.rotors] == [[x, y, 0.0] for x, y in xy.tolist()]
    assert [r.spin for r in d.rotors] == [1, -1, 1, -1]
    assert [r.max_thrust for r in d.rotors] == [18.0] * 4
    y, x = xy[:, 1], xy[:, 0]
    tx = 18 * min(y[y > 0].sum(), -y[y < 0].sum())
    ty = 18 * min(x[x > 0].sum(), -x[x < 0].sum())
    np.testing.assert_allclose(d.body_torque_max, [tx, ty, 0.016 * 2 * 18], rtol=1e-12)
    assert (tx, ty) == pytest.approx((18 * 0.2, 18 * 0.4))  # the small sides: 0.1 + 0.1, 0.2 + 0.2


def test_d_am_warning_in_full_and_once(tmp_path, caplog):
    """A d_am that the geometry exceeds: one warning per file content, with the file, d_am, the
    reach per short axis (and the joints where, for an arm) and the d_am to set (reach rounded up
    to the mm)."""
    from amplan.vehicle import loader
    from amplan.vehicle.geometry import reach

    for name, d_am in (("quad_boom", [0.1, 0.4567, 0.25]), ("am3dof_gripper", [0.5, 0.1, 0.1])):
        path = tmp_path / f"{name}.yaml"
        text = (ROOT / "plants" / f"{name}.yaml").read_text()
        old = next(line for line in text.splitlines() if line.startswith("d_am:"))
        path.write_text(text.replace(old, f"d_am: {d_am}"))
        loader._WARNED.clear()
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="amplan.vehicle.loader"):
            desc = load_vehicle(path)
            load_vehicle(path)  # the same content: warned once
        r, eta = reach(VehicleModel(desc))
        short = [a for a in range(3) if r[a] > d_am[a]]
        parts = ", ".join(f"{r[a]:.3f} m along {'xyz'[a]}_b" + (
            f" (joints {[round(float(e), 2) + 0.0 for e in eta[a]]})" if desc.k else "")
            for a in short)
        want = [round(max(d_am[a], math.ceil(r[a] * 1000) / 1000), 3) for a in range(3)]
        assert [rec.getMessage() for rec in caplog.records] == [
            f"{path}: d_am {[round(x, 3) for x in d_am]} m is smaller than the vehicle's geometry (rotors, links, tool), "
            f"which reaches {parts} from the base origin; amplan checks the corridor on the "
            f"geometry, not on d_am: set d_am to at least {want} m"]
        assert short == ([0] if name == "quad_boom" else [1, 2])
        # a d_am that covers the geometry, or none: no warning
        caplog.clear()
        for new in (f"d_am: {[round(w + 0.001, 3) for w in want]}", ""):
            path.write_text(text.replace(old, new))
            with caplog.at_level(logging.WARNING, logger="amplan.vehicle.loader"):
                load_vehicle(path)
        assert not caplog.records


def test_missing_moment_ratio_without_body_torque_max_is_one_problem():
    text = GRIPPER.replace("body_torque_max: [1.5, 1.5, 0.15]\n", "").replace(
        "  moment_ratio: 0.016\n", "")
    with pytest.raises(VehicleError) as ei:
        parse_text(text)
    (p,) = ei.value.problems
    assert (p.field, p.line, p.expected, p.found) == ("rotors.moment_ratio",
                                                      line_of(text, "rotors:"),
                                                      "this required field", "nothing")


def test_description_fields_as_written():
    d = parse_text(GRIPPER)
    assert d.name == "am3dof_gripper" and d.file == "v.yaml"
    assert d.description == "Quadrotor + 3-DoF arm + prismatic gripper"
    assert d.source_text == GRIPPER.encode()
    assert d.sha256 == hashlib.sha256(GRIPPER.encode()).hexdigest()
    assert d.d_am.tolist() == [0.5, 0.5, 0.49] and d.prop_radius == 0.16
    assert d.base.size.tolist() == [0.22, 0.22, 0.14] and d.joints[0].link.radius == 0.03
    assert d.body_torque_max.tolist() == [1.5, 1.5, 0.15]
    # the optional ones absent: description "", no d_am, prop_radius and sizes by default (None)
    bare = (GRIPPER.replace("description: Quadrotor + 3-DoF arm + prismatic gripper\n", "")
            .replace("d_am: [0.50, 0.50, 0.49]", "").replace("  prop_radius: 0.16\n", "")
            .replace("  size: [0.22, 0.22, 0.14]", "").replace("link: {name: upper_arm, radius: 0.03,",
                                                               "link: {name: upper_arm,"))
    b = parse_text(bare)
    assert (b.description, b.d_am, b.prop_radius, b.base.size, b.joints[0].link.radius) == \
        ("", None, None, None, None)


def test_origins_and_sizes():
    """A joint or tool without `origin` sits at the previous frame (R = I, p = 0); `xyz` and
    `rpy` default to zeros alone; sizes up to 10 m are accepted."""
    text = GRIPPER.replace("      origin: {xyz: [0.14, 0.0, 0.0]}\n      limits: {lower: -2.2",
                           "      limits: {lower: -2.2").replace(
        "origin: {xyz: [0.09, 0.0, 0.0]}", "origin: {rpy: [0, 0.3, 0]}").replace(
        "size: [0.08, 0.08, 0.04]", "size: [0.08, 0.08, 10]")
    d = parse_text(text)
    j = d.joints[1]
    assert j.origin_R.tolist() == np.eye(3).tolist() and j.origin_p.tolist() == [0.0, 0.0, 0.0]
    assert d.tool.origin_p.tolist() == [0.0, 0.0, 0.0]
    np.testing.assert_allclose(d.tool.origin_R, [[np.cos(0.3), 0, np.sin(0.3)], [0, 1, 0],
                                                 [-np.sin(0.3), 0, np.cos(0.3)]], atol=1e-15)
    assert d.tool.size.tolist() == [0.08, 0.08, 10.0]
    VehicleModel(d)  # and the model builds from them
    # an empty arm: no joints
    boom = (ROOT / "plants" / "quad_boom.yaml").read_text().replace("tool:\n", "arm: {}\ntool:\n")
    assert parse_text(boom).joints == ()


def test_every_bad_explicit_rotor_is_reported():
    text = GRIPPER.replace("layout: x\n  count: 4\n  arm_length: 0.25", (
        "layout: explicit\n  positions:\n    - [0.2, 0.2, 0]\n"
        "    - {position: [-0.2, 0.2, 0], spin: cw}\n    - {position: [-0.2, -0.2, 0], spin: up}\n"
        "    - {position: [0.2, -0.2, 0], spin: cw}"))
    with pytest.raises(VehicleError) as ei:
        parse_text(text)
    assert [(p.field, p.expected, p.found) for p in ei.value.problems] == [
        ("rotors.positions[0]", "a mapping", "a list of 3"),
        ("rotors.positions[2].spin", "one of ['ccw', 'cw']", "string 'up'")]
