"""Vehicle files: `plants/*.yaml` (the arm optionally from a URDF) parsed and validated into
`vehicle.types.VehicleDescription`, every problem reported at once with file:line.

The file format is documented in README.md ("Vehicle files").
"""
from __future__ import annotations

import hashlib
import logging
from pathlib import Path

import numpy as np

from ..errors import VehicleError
from ..schema import Checker
from ..yamlio import Doc, describe, load_yaml
from ..rotations import rpy_matrix
from .types import CCW, CW, Body, Gripper, Joint, Rotor, Tool, VehicleDescription

log = logging.getLogger(__name__)

# ---------------------------------------------------------------------------------- parsing

_TOP = ["name", "description", "base", "rotors", "body_torque_max", "arm", "tool", "gripper", "d_am"]
_ROT = ["layout", "count", "arm_length", "height", "max_thrust", "moment_ratio", "time_constant",
        "first_spin", "positions", "prop_radius"]


def _origin(c: Checker, path, value):
    if value is None:
        return np.eye(3), np.zeros(3)
    m = c.mapping(path, value, ["xyz", "rpy"])
    if m is None:
        return None, None
    xyz = c.vector(path + ("xyz",), m.get("xyz", [0, 0, 0]), 3)
    rpy = c.vector(path + ("rpy",), m.get("rpy", [0, 0, 0]), 3)
    if xyz is None or rpy is None:
        return None, None
    return rpy_matrix(rpy), xyz


def _body(c: Checker, path, value, default_name: str, drawn: str) -> Body | None:
    """A body mapping; drawn: its optional shape key, 'size' (the base's box) or 'radius' (a
    link's tube; vehicle.geometry)."""
    m = c.mapping(path, value, ["name", "mass", "com", "inertia", drawn], ["mass", "inertia"])
    if m is None:
        return None
    name = c.identifier(path + ("name",), m.get("name", default_name))
    mass = c.number(path + ("mass",), m.get("mass"), positive=True) if "mass" in m else None
    com = c.vector(path + ("com",), m.get("com", [0, 0, 0]), 3)
    inertia = c.inertia(path + ("inertia",), m.get("inertia")) if "inertia" in m else None
    size = _size(c, path + (drawn,), m.get(drawn), 3 if drawn == "size" else 0)
    if any(x is None for x in (name, mass, com, inertia)) or size is False:
        return None
    return Body(name, mass, com, inertia, **{drawn: size})


def _size(c: Checker, path, value, n: int):
    """An optional shape size (m, ≤ 10): n = 3 a box, 0 a radius; None absent, False bad."""
    if value is None:
        return None
    v = c.vector(path, value, n, positive=True) if n else c.number(path, value, positive=True)
    if v is None:
        return False
    big = np.flatnonzero(np.atleast_1d(v) > 10.0)
    if big.size:  # the component that is too large, by its index (as c.vector names them)
        i = int(big[0])
        c.add(path + (i,) if n else path, "a size in (0, 10] m", describe(value[i] if n else value))
        return False
    return v


def _rotors(c: Checker, value) -> tuple[list[Rotor] | None, float | None, float | None]:
    path = ("rotors",)
    m = c.mapping(path, value, _ROT, ["max_thrust", "moment_ratio"])
    if m is None:
        return None, None, None
    f_max = c.number(path + ("max_thrust",), m.get("max_thrust"), positive=True) \
        if "max_thrust" in m else None
    ratio = c.number(path + ("moment_ratio",), m.get("moment_ratio"), positive=True) \
        if "moment_ratio" in m else None
    tau = c.number(path + ("time_constant",), m.get("time_constant", 0.02), positive=True)
    layout = c.choice(path + ("layout",), m.get("layout", "x"), ["x", "plus", "explicit"])
    rotors: list[Rotor] = []
    if layout == "explicit":
        seq = c.sequence(path + ("positions",), m.get("positions"), min_len=4)
        if seq is not None:
            if len(seq) % 2:
                c.add(path + ("positions",), "an even number of rotors (n ≥ 2 pairs)",
                      f"{len(seq)} rotors")
            for i, r in enumerate(seq):
                rp = path + ("positions", i)
                rm = c.mapping(rp, r, ["position", "spin"], ["position", "spin"])
                if rm is None:
                    continue
                pos = c.vector(rp + ("position",), rm["position"], 3) if "position" in rm else None
                spin = c.choice(rp + ("spin",), rm["spin"], ["ccw", "cw"]) if "spin" in rm else None
                if pos is not None and spin is not None and f_max is not None:
                    rotors.append(Rotor(pos, CCW if spin == "ccw" else CW, f_max))
            if len(rotors) != len(seq):
                rotors = []  # a bad rotor is reported; the others alone say nothing (rank, torques)
            if rotors and not len(seq) % 2:
                spins = sum(r.spin for r in rotors)
                if spins != 0:
                    c.add(path + ("positions",), "as many ccw as cw rotors (pairs)",
                          f"{sum(r.spin > 0 for r in rotors)} ccw, {sum(r.spin < 0 for r in rotors)} cw")
    elif layout is not None:
        if "positions" in m:
            c.add(path + ("positions",), "no explicit positions unless layout: explicit",
                  f"layout {layout}")
        count = c.number(path + ("count",), m.get("count", 4), integer=True, lo=4,
                         what="an even integer ≥ 4 (quad, hexa, octo)")
        if count is not None and count % 2:
            c.add(path + ("count",), "an even integer ≥ 4 (quad, hexa, octo)", repr(count))
            count = None
        arm = c.number(path + ("arm_length",), m.get("arm_length"), positive=True) \
            if "arm_length" in m else None
        if "arm_length" not in m:
            c.add(path + ("arm_length",), "the rotor arm length (m) for a generated layout", "nothing")
        height = c.number(path + ("height",), m.get("height", 0.0))
        first = c.choice(path + ("first_spin",), m.get("first_spin", "ccw"), ["ccw", "cw"])
        if all(x is not None for x in (count, arm, height, first, f_max)):
            start = np.pi / count if layout == "x" else 0.0
            s0 = CCW if first == "ccw" else CW
            for i in range(count):
                a = start + 2 * np.pi * i / count
                pos = np.array([arm * np.cos(a), arm * np.sin(a), height])
                pos[np.abs(pos) < 1e-15] = 0.0
                rotors.append(Rotor(pos, s0 * (-1) ** i, f_max))
    return (rotors or None), ratio, tau


def _joint(c: Checker, path, value, index: int) -> Joint | None:
    m = c.mapping(path, value, ["name", "type", "axis", "origin", "limits", "link"],
                  ["name", "type", "axis", "limits", "link"])
    if m is None:
        return None
    name = c.identifier(path + ("name",), m.get("name")) if "name" in m else None
    kind = c.choice(path + ("type",), m.get("type"), ["revolute", "prismatic"]) if "type" in m else None
    axis = c.unit_vector(path + ("axis",), m.get("axis")) if "axis" in m else None
    R, p = _origin(c, path + ("origin",), m.get("origin"))
    link = _body(c, path + ("link",), m.get("link"), f"link{index + 1}", "radius") \
        if "link" in m else None
    lim = c.mapping(path + ("limits",), m.get("limits"), ["lower", "upper", "velocity", "effort"],
                    ["lower", "upper", "velocity", "effort"]) if "limits" in m else None
    lo = hi = vel = eff = None
    if lim is not None:
        lp = path + ("limits",)
        lo = c.number(lp + ("lower",), lim.get("lower")) if "lower" in lim else None
        hi = c.number(lp + ("upper",), lim.get("upper")) if "upper" in lim else None
        vel = _rate_limit(c, lp + ("velocity",), lim.get("velocity")) if "velocity" in lim else None
        eff = _rate_limit(c, lp + ("effort",), lim.get("effort")) if "effort" in lim else None
        if lo is not None and hi is not None and lo >= hi:
            c.add(lp, "lower < upper", f"lower {lo:g} ≥ upper {hi:g}")
            lo = None
    if any(x is None for x in (name, kind, lo, hi, vel, eff, axis, link, R)):
        return None
    return Joint(name, kind, axis, R, p, link, lo, hi, vel[1], eff[1], vel[0], eff[0])


def _rate_limit(c: Checker, path, value) -> tuple[float, float] | None:
    """A joint's velocity or effort limit: a number v > 0 (the range [−v, v]) or a pair
    [lower, upper] with lower < 0 < upper (servos and URDFs are often not symmetric)."""
    if isinstance(value, list):
        pair = c.vector(path, value, 2)
        if pair is None:
            return None
        if not pair[0] < 0 < pair[1]:
            c.add(path, "a pair [lower, upper] with lower < 0 < upper (the joint must be able to "
                  "stand still and turn both ways)", f"[{pair[0]:g}, {pair[1]:g}]")
            return None
        return float(pair[0]), float(pair[1])
    v = c.number(path, value, positive=True, what="a number > 0 or a pair [lower, upper] with "
                 "lower < 0 < upper")
    return None if v is None else (-float(v), float(v))


def load_vehicle(path: str | Path) -> VehicleDescription:
    """Load and validate a vehicle file; raises VehicleError listing every problem. Warns
    (once per file content) when its d_am is smaller than the vehicle's geometry."""
    doc = load_yaml(path, "vehicle file")
    desc = parse_vehicle(doc)
    _warn_d_am(desc)
    return desc


_WARNED: set[str] = set()


def _warn_d_am(desc: VehicleDescription) -> None:
    """d_am is the paper's ellipsoid enclosing the vehicle; amplan checks the corridor on the
    geometry itself (vehicle.geometry). A d_am that the geometry exceeds is a wrong number in
    the file: say so, with the numbers."""
    if desc.d_am is None or desc.sha256 in _WARNED:
        return
    from .geometry import reach
    from .model import VehicleModel

    r, eta = reach(VehicleModel(desc))
    short = [a for a in range(3) if r[a] > desc.d_am[a] + 1e-6]
    if not short:
        return
    _WARNED.add(desc.sha256)
    parts = ", ".join(f"{r[a]:.3f} m along {'xyz'[a]}_b" + (
        f" (joints {(np.round(eta[a], 2) + 0.0).tolist()})" if desc.k else "") for a in short)
    log.warning("%s: d_am %s m is smaller than the vehicle's geometry (rotors, links, tool), which "
                "reaches %s from the base origin; amplan checks the corridor on the geometry, not "
                "on d_am: set d_am to at least %s m", desc.file, np.round(desc.d_am, 3).tolist(),
                parts, np.round(np.maximum(desc.d_am, np.ceil(r * 1000) / 1000), 3).tolist())


def parse_vehicle(doc: Doc) -> VehicleDescription:
    """Validate a loaded vehicle document; raises VehicleError listing every problem."""
    c = Checker(doc, VehicleError)
    top = c.mapping((), doc.data, _TOP, ["name", "base", "rotors", "tool"])
    if top is None:
        c.raise_if_any()
    name = c.identifier(("name",), top.get("name")) if "name" in top else None
    descr = c.text(("description",), top.get("description", ""))
    base = _body(c, ("base",), top.get("base"), "base_link", "size") if "base" in top else None
    rotors, ratio, tau = _rotors(c, top.get("rotors")) if "rotors" in top else (None, None, None)
    d_am = c.vector(("d_am",), top.get("d_am"), 3, positive=True) if "d_am" in top else None
    joints, declared, base_extra = _arm(c, top.get("arm"), doc.file)
    refs = _JointRefs(c, joints, declared)
    tool = _tool(c, top["tool"], refs) if "tool" in top else None
    gripper = _gripper(c, top["gripper"], refs, tool) if top.get("gripper") is not None else None
    tmax = None
    if top.get("body_torque_max") is not None:
        tmax = c.vector(("body_torque_max",), top["body_torque_max"], 3, positive=True)
    elif rotors is not None and ratio is not None:
        tmax = _default_torque_max(rotors, ratio)
    _check_rank(c, rotors, ratio)
    prop = _prop_radius(c, top.get("rotors"))
    c.raise_if_any()
    return VehicleDescription(
        name=name, file=doc.file, sha256=hashlib.sha256(doc.text).hexdigest(),
        base=_merge_bodies(base, base_extra) if base_extra else base,
        rotors=tuple(rotors), moment_ratio=ratio, rotor_time_constant=tau,
        body_torque_max=tmax, joints=tuple(joints), tool=tool, gripper=gripper, d_am=d_am,
        description=descr, source_text=doc.text, prop_radius=prop)


def _check_rank(c: Checker, rotors, ratio) -> None:
    """Rotors that cannot give independent thrust and torques (an allocation matrix of rank < 4,
    e.g. all on one line) are bad input."""
    if rotors is None or ratio is None:
        return
    D = np.array([[1.0, r.position[1], -r.position[0], -r.spin * ratio] for r in rotors]).T
    rank = int(np.linalg.matrix_rank(D))
    if rank < 4:
        c.add(("rotors",), "rotors that give independent thrust and torques about x, y and z "
              "(an allocation matrix of rank 4)", f"rank {rank}")


def _prop_radius(c: Checker, rm) -> float | None:
    """rotors.prop_radius (None: vehicle.geometry's default)."""
    prop = _size(c, ("rotors", "prop_radius"), rm.get("prop_radius") if isinstance(rm, dict)
                 else None, 0)
    return float(prop) if prop is not None and prop is not False else None


def _arm(c: Checker, arm, file: str) -> tuple[list[Joint], list | None, Body | None]:
    """(joints, declared joint names, extra base body) of the `arm` section. declared: the names
    the file declares, valid or not (None: unknown, e.g. an unreadable URDF), so that a bad joint
    is reported once, not again by every tool/gripper field naming it."""
    if arm is None:
        return [], [], None
    am = c.mapping(("arm",), arm, ["joints", "urdf", "limits"])
    if am is None:
        return [], None, None
    if "urdf" in am and "joints" in am:
        c.add(("arm",), "either joints or urdf", "both")
        return [], None, None
    if "urdf" in am:
        joints, declared, extra = _urdf_arm(c, am.get("urdf"), file)
        if "limits" in am and declared is not None:
            joints = _limit_overrides(c, am["limits"], joints)
        return joints, declared, extra
    if "limits" in am:
        c.add(("arm", "limits"), "limits overrides only with a URDF arm (a YAML joint has its "
              "own limits)", "limits beside joints")
    return _yaml_arm(c, am.get("joints", []))


def _limit_overrides(c: Checker, value, joints: list[Joint]) -> list[Joint]:
    """arm.limits: {joint: {lower, upper, velocity, effort}} replacing a URDF's limits (a URDF's
    velocity and effort limits are symmetric; pairs [lower, upper] as in a YAML joint)."""
    import dataclasses

    path = ("arm", "limits")
    m = c.mapping(path, value, [j.name for j in joints])
    if m is None:
        return joints
    out = []
    for j in joints:
        jm = c.mapping(path + (j.name,), m[j.name], ["lower", "upper", "velocity", "effort"]) \
            if j.name in m else None
        if jm is None:
            out.append(j)
            continue
        jp = path + (j.name,)
        lo = c.number(jp + ("lower",), jm["lower"]) if "lower" in jm else j.lower
        hi = c.number(jp + ("upper",), jm["upper"]) if "upper" in jm else j.upper
        vel = _rate_limit(c, jp + ("velocity",), jm["velocity"]) if "velocity" in jm \
            else j.velocity_range
        eff = _rate_limit(c, jp + ("effort",), jm["effort"]) if "effort" in jm else j.effort_range
        if lo is not None and hi is not None and lo >= hi:
            c.add(jp, "lower < upper", f"lower {lo:g} ≥ upper {hi:g}")
        elif None not in (lo, hi, vel, eff):
            j = dataclasses.replace(j, lower=lo, upper=hi, velocity=vel[1], effort=eff[1],
                                    velocity_min=vel[0], effort_min=eff[0])
        out.append(j)
    return out


def _urdf_arm(c: Checker, value, file: str) -> tuple[list[Joint], list | None, Body | None]:
    upath = c.string(("arm", "urdf"), value)
    if upath is None:
        return [], None, None
    from .urdf import arm_from_urdf

    full = Path(file).parent / upath
    if not full.is_file():
        c.add(("arm", "urdf"), "a readable URDF file (path relative to the vehicle file)",
              f"no such file '{full}'")
        return [], None, None
    try:
        joints, base_extra = arm_from_urdf(full)
    except VehicleError as e:  # (arm_from_urdf names every problem, with the URDF's file:line)
        c.problems.extend(e.problems)
        return [], None, None
    return joints, [j.name for j in joints], base_extra


def _yaml_arm(c: Checker, value) -> tuple[list[Joint], list | None, None]:
    seq = c.sequence(("arm", "joints"), value)
    declared = None if seq is None else [jv.get("name") for jv in seq if isinstance(jv, dict)]
    joints = [j for i, jv in enumerate(seq or [])
              if (j := _joint(c, ("arm", "joints", i), jv, i)) is not None]
    names = [j.name for j in joints]
    for i, n in enumerate(names):
        if names.index(n) != i:
            c.add(("arm", "joints", i, "name"), "unique joint names", f"duplicate '{n}'")
    return joints, declared, None


class _JointRefs:
    """Fields that name a joint (tool.parent, gripper.joint), resolved against the arm."""

    def __init__(self, c: Checker, joints: list[Joint], declared: list | None):
        self.c, self.joints, self.declared = c, joints, declared
        self.names = [j.name for j in joints]

    def index(self, path, value, expected: str, base_ok: bool) -> int | None:
        """Index in the joints of the joint named `value` (−1 for 'base'); None when unknown."""
        if base_ok and value == "base":
            return -1
        if value in self.names:
            return self.names.index(value)
        if self.declared is None or value in self.declared:
            return None  # the arm or that joint is invalid: already reported
        self.c.add(path, f"{expected} {self.declared}", repr(value))
        return None


def _tool(c: Checker, value, refs: _JointRefs) -> Tool | None:
    tm = c.mapping(("tool",), value, ["name", "kind", "parent", "origin", "size"])
    if tm is None:
        return None
    tname = c.identifier(("tool", "name"), tm.get("name", "tool"))
    kind = c.choice(("tool", "kind"), tm.get("kind", "none"), ["camera", "gripper", "sensor", "none"])
    parent_name = tm.get("parent", refs.names[-1] if refs.names else "base")
    parent = refs.index(("tool", "parent"), parent_name, "'base' or a joint name", True)
    R, p = _origin(c, ("tool", "origin"), tm.get("origin"))
    size = _size(c, ("tool", "size"), tm.get("size"), 3)
    if all(x is not None for x in (tname, kind, parent, R)) and size is not False:
        return Tool(tname, kind, parent, R, p, size)
    return None


def _gripper(c: Checker, value, refs: _JointRefs, tool: Tool | None) -> Gripper | None:
    gm = c.mapping(("gripper",), value, ["joint", "open", "closed"], ["joint", "open", "closed"])
    if gm is None or "joint" not in gm:  # (a missing field is reported by the mapping check)
        return None
    gi = refs.index(("gripper", "joint"), gm["joint"], "a joint name", False)
    if gi is None:
        return None
    jo = refs.joints[gi]
    op = c.number(("gripper", "open"), gm["open"], lo=jo.lower, hi=jo.upper) if "open" in gm \
        else None
    cl = c.number(("gripper", "closed"), gm["closed"], lo=jo.lower, hi=jo.upper) \
        if "closed" in gm else None
    if tool is not None and tool.parent >= gi:
        c.add(("tool", "parent"), "a joint before the gripper joint (the tool frame must not "
              "move with the fingers)", refs.names[tool.parent])
    return Gripper(gi, op, cl) if op is not None and cl is not None else None


def _default_torque_max(rotors: list[Rotor], ratio: float) -> np.ndarray:
    """Per-axis torque capacity of the rotors alone (all on one side at f_max, the rest at 0)."""
    f = np.array([r.max_thrust for r in rotors])
    x = np.array([r.position[0] for r in rotors])
    y = np.array([r.position[1] for r in rotors])
    s = np.array([r.spin for r in rotors])
    tx = min((f * y)[y > 0].sum(), -(f * y)[y < 0].sum())
    ty = min((f * x)[x > 0].sum(), -(f * x)[x < 0].sum())
    tz = ratio * min(f[s > 0].sum(), f[s < 0].sum())
    return np.array([tx, ty, tz])


def _merge_bodies(a: Body, b: Body) -> Body:
    """Rigidly combine two bodies expressed in the same frame."""
    m = a.mass + b.mass
    com = (a.mass * a.com + b.mass * b.com) / m

    def shifted(body: Body) -> np.ndarray:
        d = body.com - com
        return body.inertia + body.mass * (np.dot(d, d) * np.eye(3) - np.outer(d, d))

    return Body(a.name, m, com, shifted(a) + shifted(b), size=a.size)
