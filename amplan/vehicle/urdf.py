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


def vehicle_urdf(desc: VehicleDescription) -> str:
    """URDF of the whole vehicle: base_link (with rotor geometry), the arm, and the tool link."""
    base = desc.base
    parts = [f'<?xml version="1.0"?>\n<robot name="{escape(desc.name)}">\n',
             f'  <link name="base_link">\n{_inertial(base)}']
    for i, r in enumerate(desc.rotors):
        parts.append(f'    <visual name="rotor_{i + 1}">\n      <origin xyz="{_fmt(r.position)}" rpy="0 0 0"/>\n'
                     f'      <geometry><cylinder radius="0.1" length="0.01"/></geometry>\n    </visual>\n')
    parts.append("  </link>\n")
    links = link_names(desc)
    parent = "base_link"
    for j, lname in zip(desc.joints, links):
        lo, hi = j.lower, j.upper
        parts.append(f'  <link name="{escape(lname)}">\n{_inertial(j.link)}  </link>\n')
        parts.append(f'  <joint name="{escape(j.name)}" type="{j.kind}">\n'
                     f'    <parent link="{parent}"/>\n    <child link="{escape(lname)}"/>\n'
                     f'    <origin xyz="{_fmt(j.origin_p)}" rpy="{_fmt(rotation_to_rpy(j.origin_R))}"/>\n'
                     f'    <axis xyz="{_fmt(j.axis)}"/>\n'
                     f'    <limit lower="{lo:.9g}" upper="{hi:.9g}" velocity="{j.velocity:.9g}" '
                     f'effort="{j.effort:.9g}"/>\n  </joint>\n')
        parent = lname
    tool = desc.tool
    tparent = "base_link" if tool.parent < 0 else links[tool.parent]
    parts.append('  <link name="tool"/>\n')
    parts.append(f'  <joint name="tool_joint" type="fixed">\n    <parent link="{escape(tparent)}"/>\n'
                 f'    <child link="tool"/>\n'
                 f'    <origin xyz="{_fmt(tool.origin_p)}" rpy="{_fmt(rotation_to_rpy(tool.origin_R))}"/>\n  </joint>\n')
    parts.append("</robot>\n")
    return "".join(parts)
