"""A published-style whole-vehicle URDF (issue 16, item 7): tests/data/hexa_3dof_arm.urdf has the
frame as its root link, six rotor links and the arm mount on fixed joints, joint frames rotated
by rpy="1.5708 1.5708 0" (rounded, as CAD exports write it) that turn about their own z axis,
three parallel pitch joints, a massless end link and package:// meshes.

The cause of "orientation unreachable … remaining error 0.0000 rad": this arm turns the tool
about one horizontal axis only (Case 2), so a target whose angles are written to four decimals
is off what the arm reaches by their rounding (1.5708 − π/2 = 3.7e-6 rad) about an axis no
joint turns, and the IK's tolerance was 1e-6 rad. The "exactly 0.37 rad" case is a target
written in the YAML arm's tool frame: with the rotated joint frames the URDF tool frame is
turned by rpy (π/2, π/2, 0), and no joint motion makes up for that (the message now says
which orientation the arm reaches instead).

The oracle: the URDF's XML composed by hand (origins and Rodrigues rotations about the axes),
not Pinocchio."""
from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from amplan.errors import InfeasibleError
from amplan.plan import ik
from amplan.rotations import rpy_matrix
from amplan.vehicle import VehicleModel, load_vehicle

from conftest import DATA, axis_rotation

URDF = DATA / "hexa_3dof_arm.urdf"
YAML = DATA / "hexa_3dof_urdf.yaml"


def xml_chain(path):
    """From the XML alone: {joint name: (parent link, child link, R0, p0, axis, type)}."""
    out = {}
    for j in ET.parse(path).getroot().iter("joint"):
        o = j.find("origin")
        xyz = np.array([float(v) for v in (o.get("xyz") if o is not None else "0 0 0").split()])
        rpy = np.array([float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()])
        a = j.find("axis")
        axis = np.array([float(v) for v in a.get("xyz").split()]) if a is not None else np.zeros(3)
        out[j.get("name")] = (j.find("parent").get("link"), j.find("child").get("link"),
                              rpy_matrix(rpy), xyz, axis, j.get("type"))
    return out


def xml_tool(path, eta, tool_p):
    """The tool frame in B (the URDF root link) for joint values eta: walk from the root through
    mount_joint, joint1..3, then the tool origin in joint3's frame."""
    ch = xml_chain(path)
    R, p = np.eye(3), np.zeros(3)
    order = ["mount_joint", "joint1", "joint2", "joint3"]
    q = dict(zip(order[1:], eta))
    for name in order:
        _, _, R0, p0, axis, kind = ch[name]
        p = p + R @ p0
        R = R @ R0
        if kind == "revolute":
            R = R @ axis_rotation(axis, q[name])
    return R, p + R @ tool_p


@pytest.fixture(scope="module")
def vm():
    return VehicleModel(load_vehicle(YAML))


def test_the_whole_vehicle_urdf_loads_with_its_masses_and_frames(vm):
    d = vm.desc
    assert d.joint_names == ["joint1", "joint2", "joint3"]
    assert vm.m_t == pytest.approx(0.3 + 2.2 + 6 * 0.05 + 0.1 + 0.15 + 0.12 + 0.08, rel=1e-12)
    assert [j.kind for j in d.joints] == ["revolute"] * 3
    ax = [d.joints[0].origin_R @ j.axis for j in d.joints]  # at η = 0 joint frames 2, 3 = 1's
    for a in ax:
        np.testing.assert_allclose(a, [0, -1, 0], atol=1e-4)   # three parallel pitch axes (−y_b)
    rng = np.random.default_rng(1)
    for eta in rng.uniform(vm.eta_lower, vm.eta_upper, size=(20, 3)):
        R, p = vm.tool_in_body(eta)
        R0, p0 = xml_tool(URDF, eta, d.tool.origin_p)
        np.testing.assert_allclose(R, R0, atol=1e-12)
        np.testing.assert_allclose(p, p0, atol=1e-12)


def _target(vm, psi, eta, decimals=None):
    """The tool pose (E) at hover with yaw psi and joints eta, from the XML oracle, its rpy
    rounded to `decimals` (as a mission file writes it) → (position, quaternion)."""
    R, p = xml_tool(URDF, eta, vm.desc.tool.origin_p)
    Rz = ik.rz(psi)
    R_e, p_e = Rz @ R, np.array([0.5, -0.2, 1.5]) + Rz @ p
    rpy = Rotation.from_matrix(R_e).as_euler("xyz")   # extrinsic xyz = ZYX rpy
    if decimals is not None:
        rpy = np.round(rpy, decimals)
    return p_e, Rotation.from_euler("xyz", rpy).as_quat()


@pytest.mark.parametrize("decimals", [None, 4])
def test_ik_reaches_poses_of_the_urdf_arm(vm, decimals):
    """Poses the arm reaches (random yaw and joints), exact or with rpy written to four
    decimals: reached, the remaining orientation error below the rounding's (≤ 1e-4 rad; ≤ 1e-9
    when exact), the position exact (the base goes where the tool needs it)."""
    rng = np.random.default_rng(2)
    prev_psi, prev_eta = 0.0, np.zeros(3)
    for _ in range(12):
        psi = rng.uniform(-np.pi, np.pi)
        eta = rng.uniform(0.8 * vm.eta_lower, 0.8 * vm.eta_upper)
        pos, quat = _target(vm, psi, eta, decimals)
        cfg = ik.solve(vm, "wp", pos, quat, prev_psi, prev_eta)
        assert cfg.position_error_m < 1e-12
        assert cfg.orientation_error_rad <= (1e-9 if decimals is None else ik.ORIENTATION_ACCEPT)
        R0, _ = xml_tool(URDF, cfg.eta, vm.desc.tool.origin_p)
        R_t = Rotation.from_quat(quat).as_matrix()
        assert ik.orientation_error(ik.rz(cfg.psi) @ R0, R_t) == pytest.approx(
            cfg.orientation_error_rad, abs=1e-9)
        prev_psi, prev_eta = cfg.psi, cfg.eta


def test_a_pitch_target_moves_the_parallel_joints(vm):
    """From the start configuration, the tool pitched by 0.37 rad (about the arm's axis) with its
    rpy written to four decimals: reached by the three parallel joints together (Σ Δη = 0.37,
    the redundancy resolved to the nearest configuration: equal shares)."""
    R0, p0 = xml_tool(URDF, np.zeros(3), vm.desc.tool.origin_p)
    R_t = axis_rotation([0, -1, 0], 0.37) @ R0
    rpy = np.round(Rotation.from_matrix(R_t).as_euler("xyz"), 4)
    cfg = ik.solve(vm, "pitched", np.array([1.0, 0, 1.2]), Rotation.from_euler("xyz", rpy).as_quat(),
                   0.0, np.zeros(3))
    assert cfg.orientation_error_rad <= ik.ORIENTATION_ACCEPT
    assert abs(cfg.psi) < 1e-3
    np.testing.assert_allclose(cfg.eta, np.full(3, 0.37 / 3), atol=1e-3)


def test_a_target_in_another_tool_frame_names_what_the_arm_reaches(vm):
    """rpy [0, 1.2008, 0]: the YAML arm's tool frame (x along the link, no roll); the URDF's tool
    frame is turned by its joint frames' rpy (π/2, π/2, 0). No joint motion makes up for the
    roll: unreachable by 0.37 rad, and the message gives the orientation the arm does reach."""
    with pytest.raises(InfeasibleError) as ei:
        ik.solve(vm, "b", np.array([0.3, 0, 1.0]),
                 Rotation.from_euler("xyz", [0, 1.2008, 0]).as_quat(), 0.0, np.zeros(3))
    msg = ei.value.detail
    assert "best remaining error 0.3700 rad" in msg and "tolerance 0.0001 rad" in msg
    assert "the closest it reaches is rpy" in msg and "tool x along [0.0, 0.0, -1.0]" in msg


def test_the_mission_plans(tmp_path):
    """A mission of the URDF vehicle with angles written to four decimals plans."""
    from amplan.mission import load_missions
    from amplan.plan.planner import plan_mission

    R0, p0 = xml_tool(URDF, np.zeros(3), np.array([0.08, 0, 0]))
    rpy0 = np.round(Rotation.from_matrix(R0).as_euler("xyz"), 4).tolist()
    rpy1 = np.round(Rotation.from_matrix(axis_rotation([0, -1, 0], 0.37) @ R0)
                    .as_euler("xyz"), 4).tolist()
    start = np.array([0.0, 0.0, 1.5])
    (tmp_path / "m.yaml").write_text(f"""\
name: hexa urdf
plant: {YAML}
start: {{base_position: [0, 0, 1.5], yaw: 0.0, joints: [0, 0, 0]}}
waypoints:
  - {{name: same, position: {np.round(start + p0, 4).tolist()}, rpy: {rpy0}, hold_s: 0.5}}
  - {{name: pitched, position: {np.round(start + p0 + [0.6, 0.0, 0.1], 4).tolist()}, rpy: {rpy1}}}
""")
    res = plan_mission(load_missions(tmp_path / "m.yaml")[0], toppra=False)
    assert res.status == "ok", res.error
    assert all(s.end.orientation_error_rad <= ik.ORIENTATION_ACCEPT for s in res.segments)
