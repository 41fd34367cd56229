"""URDF in and out.

`arm_from_urdf` reads a serial arm chain with Pinocchio (fixed links are merged into their
parent, the root link's inertia is added to the base) into the same `Joint` descriptions a YAML
arm gives. `vehicle_urdf` writes the whole vehicle (base + arm + tool) as URDF text, with full
inertial data, root link `base_link` and tool link `tool`, for `/robot_description`.
"""
from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import escape as _escape

import numpy as np

from ..errors import Problem, VehicleError
from ..rotations import rotation_to_rpy
from ..text import xml_text
from .geometry import PROP_HALF_THICKNESS, ROTOR_ARM_RADIUS, SERVO_SCALE
from .types import Body, Joint, VehicleDescription


def arm_from_urdf(path: Path) -> tuple[list[Joint], Body | None]:
    import pinocchio as pin

    from .urdf_check import urdf_problems

    name = str(path)
    if not Path(path).is_file():
        raise VehicleError([Problem(name, None, "", "a readable URDF file", "no such file")])
    problems = urdf_problems(path)
    if problems:
        raise VehicleError(problems)
    try:
        model = pin.buildModelFromUrdf(str(path))
    except Exception as e:  # Pinocchio raises plain RuntimeError/ValueError
        raise VehicleError([Problem(name, None, "", "a valid URDF", str(e).splitlines()[0])]) from None
    joints: list[Joint] = []
    problems = []
    for i in range(1, model.njoints):
        jm = model.joints[i]
        jname = model.names[i]
        if model.parents[i] != i - 1:
            problems.append(Problem(name, None, f"joint {jname}", "a serial chain",
                                    f"parent {model.names[model.parents[i]]}"))
            continue
        short = jm.shortname()
        if short.startswith("JointModelRevolute") or short.startswith("JointModelR"):
            kind = "revolute"
        elif short.startswith("JointModelPrismatic") or short.startswith("JointModelP"):
            kind = "prismatic"
        else:
            problems.append(Problem(name, None, f"joint {jname}", "revolute or prismatic", short))
            continue
        if jm.nq != 1:
            problems.append(Problem(name, None, f"joint {jname}", "a bounded 1-DoF joint "
                                    "(continuous joints need limits)", short))
            continue
        if "Unaligned" in short:
            axis = np.array(jm.extract().axis).ravel()
        else:
            axis = np.zeros(3)
            axis["XYZ".index(short[-1])] = 1.0
        inert = model.inertias[i]
        body = Body(_child_link(model, i), float(inert.mass), np.array(inert.lever),
                    np.array(inert.inertia))
        lo, hi = float(model.lowerPositionLimit[i - 1]), float(model.upperPositionLimit[i - 1])
        vel, eff = float(model.velocityLimit[i - 1]), float(model.effortLimit[i - 1])
        if not (lo < hi) or vel <= 0 or eff <= 0 or body.mass <= 0:
            problems.append(Problem(name, None, f"joint {jname}",
                                    "limits lower < upper, velocity > 0, effort > 0 and a link mass > 0",
                                    f"lower {lo:g}, upper {hi:g}, velocity {vel:g}, effort {eff:g}, "
                                    f"mass {body.mass:g}"))
            continue
        pl = model.jointPlacements[i]
        joints.append(Joint(jname, kind, axis, np.array(pl.rotation), np.array(pl.translation),
                            body, lo, hi, vel, eff))
    if problems:
        raise VehicleError(problems)
    root = model.inertias[0]
    extra = Body("arm_mount", float(root.mass), np.array(root.lever), np.array(root.inertia)) \
        if root.mass > 0 else None
    return joints, extra


def _child_link(model, joint_id: int) -> str:
    import pinocchio as pin

    for f in model.frames:
        if f.parentJoint == joint_id and f.type == pin.FrameType.BODY:
            return f.name
    return model.names[joint_id] + "_link"


def escape(s: str) -> str:
    """XML attribute value text: markup characters and quotes escaped."""
    return _escape(xml_text(s), {'"': "&quot;", "\n": "&#10;", "\r": "&#13;", "\t": "&#9;"})


def _fmt(v) -> str:
    return " ".join(f"{x:.9g}" for x in np.asarray(v, dtype=float).ravel())


def _inertial(body: Body) -> str:
    I = body.inertia
    return (f'    <inertial>\n      <origin xyz="{_fmt(body.com)}" rpy="0 0 0"/>\n'
            f'      <mass value="{body.mass:.9g}"/>\n'
            f'      <inertia ixx="{I[0, 0]:.9g}" ixy="{I[0, 1]:.9g}" ixz="{I[0, 2]:.9g}" '
            f'iyy="{I[1, 1]:.9g}" iyz="{I[1, 2]:.9g}" izz="{I[2, 2]:.9g}"/>\n    </inertial>\n')


def link_names(desc: VehicleDescription) -> list[str]:
    """URDF link names: base_link, then one per joint (unique)."""
    out, seen = [], {"base_link", "tool"}
    for j in desc.joints:
        n = j.link.name if j.link.name not in seen else j.name + "_link"
        seen.add(n)
        out.append(n)
    return out


#: The shapes are those the corridor is checked on (vehicle.geometry: its sizes, defaults and
#: constants), drawn as the URDF's visual and collision geometry.
_COLORS = {"base": "0.25 0.25 0.28 1", "rotor": "0.2 0.5 0.9 0.6", "link": "0.9 0.55 0.1 1",
           "joint": "0.15 0.15 0.15 1", "tool": "0.1 0.7 0.3 1"}


def _geometry(name: str, color: str, xyz, rpy, shape: str) -> str:
    """A <visual> and the same <collision>."""
    origin = f'<origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>'
    return (f'    <visual name="{name}">\n      {origin}\n      <geometry>{shape}</geometry>\n'
            f'      <material name="amplan_{color}"><color rgba="{_COLORS[color]}"/></material>\n'
            f'    </visual>\n    <collision name="{name}">\n      {origin}\n'
            f'      <geometry>{shape}</geometry>\n    </collision>\n')


def _box(size) -> str:
    return f'<box size="{_fmt(size)}"/>'


def _tube(name: str, color: str, a, b, radius: float) -> str:
    """A cylinder from point a to point b (m, link frame); a sphere when they coincide."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    n = float(np.linalg.norm(d))
    if n < 1e-6:
        return _geometry(name, color, a, (0, 0, 0), f'<sphere radius="{radius:.9g}"/>')
    z = d / n   # URDF cylinders lie along their z axis: rotate e3 onto d
    x = np.cross([0.0, 1.0, 0.0], z) if abs(z[1]) < 0.9 else np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    return _geometry(name, color, (a + b) / 2, rotation_to_rpy(R),
                     f'<cylinder radius="{radius:.9g}" length="{n:.9g}"/>')


def _base_geometry(desc: VehicleDescription, sh: dict) -> str:
    """The central body (a box), an arm tube and a prop disc per rotor."""
    parts = [_geometry("frame", "base", (0, 0, 0), (0, 0, 0), _box(sh["base_size"]))]
    for i, r in enumerate(desc.rotors):
        parts.append(_tube(f"rotor_arm_{i + 1}", "base", (0, 0, 0), r.position, ROTOR_ARM_RADIUS))
        parts.append(_geometry(f"rotor_{i + 1}", "rotor", r.position, (0, 0, 0),
                               f'<cylinder radius="{sh["prop_radius"]:.9g}" '
                               f'length="{2 * PROP_HALF_THICKNESS:.9g}"/>'))
    return "".join(parts)


def _link_geometry(desc: VehicleDescription, i: int, sh: dict) -> str:
    """Link i: a servo at its joint and a tube to where the next body hangs (the next joint's
    origin, else the tool's, else twice its CoM)."""
    link = desc.joints[i].link
    r = float(sh["link_radius"][i])
    if i + 1 < desc.k:
        end = desc.joints[i + 1].origin_p
    elif desc.tool.parent == i:
        end = desc.tool.origin_p
    else:
        end = 2 * np.asarray(link.com, float)
    return (_geometry("servo", "joint", (0, 0, 0), (0, 0, 0),
                      f'<sphere radius="{SERVO_SCALE * r:.9g}"/>')
            + _tube("tube", "link", (0, 0, 0), end, r))


def _tool_geometry(desc: VehicleDescription, sh: dict) -> str:
    return _geometry(desc.tool.kind, "tool", (0, 0, 0), (0, 0, 0), _box(sh["tool_size"]))


def vehicle_urdf(desc: VehicleDescription) -> str:
    """URDF of the whole vehicle: base_link (body, rotor arms and discs), the arm, the tool link;
    every link with inertial data and a <visual> and <collision> geometry (the vehicle file's
    optional base.size, link radius, tool.size and rotors.prop_radius, else vehicle.geometry's
    defaults: the solids the corridor is checked on)."""
    from .geometry import shape

    sh = shape(desc)
    base = desc.base
    parts = [f'<?xml version="1.0"?>\n<robot name="{escape(desc.name)}">\n',
             f'  <link name="base_link">\n{_inertial(base)}{_base_geometry(desc, sh)}  </link>\n']
    links = link_names(desc)
    parent = "base_link"
    for i, (j, lname) in enumerate(zip(desc.joints, links)):
        lo, hi = j.lower, j.upper
        parts.append(f'  <link name="{escape(lname)}">\n{_inertial(j.link)}'
                     f'{_link_geometry(desc, i, sh)}  </link>\n')
        parts.append(f'  <joint name="{escape(j.name)}" type="{j.kind}">\n'
                     f'    <parent link="{parent}"/>\n    <child link="{escape(lname)}"/>\n'
                     f'    <origin xyz="{_fmt(j.origin_p)}" rpy="{_fmt(rotation_to_rpy(j.origin_R))}"/>\n'
                     f'    <axis xyz="{_fmt(j.axis)}"/>\n'
                     f'    <limit lower="{lo:.9g}" upper="{hi:.9g}" '
                     f'velocity="{min(-j.velocity_range[0], j.velocity):.9g}" '
                     f'effort="{min(-j.effort_range[0], j.effort):.9g}"/>\n  </joint>\n')
        parent = lname
    tool = desc.tool
    tparent = "base_link" if tool.parent < 0 else links[tool.parent]
    parts.append(f'  <link name="tool">\n{_tool_geometry(desc, sh)}  </link>\n')
    parts.append(f'  <joint name="tool_joint" type="fixed">\n    <parent link="{escape(tparent)}"/>\n'
                 f'    <child link="tool"/>\n'
                 f'    <origin xyz="{_fmt(tool.origin_p)}" rpy="{_fmt(rotation_to_rpy(tool.origin_R))}"/>\n  </joint>\n')
    parts.append("</robot>\n")
    return "".join(parts)
