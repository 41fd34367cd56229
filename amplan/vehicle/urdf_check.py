"""Validation of a URDF arm before Pinocchio reads it: every problem, naming the element.

Pinocchio accepts physically meaningless URDFs (a negative or indefinite inertia, a zero joint
axis, NaN limits) and then fails later with a traceback or NaN results. This pass reads the XML
itself (lxml, with entity expansion, DTDs and network access off) and checks what the vehicle
YAML path checks: names from the identifier alphabet, link masses > 0 and inertias positive
definite with the triangle inequality, finite origins, non-zero finite joint axes, and for every
revolute or prismatic joint finite limits with lower < upper, velocity > 0 and effort > 0.
Each problem names the file, the line and the element (`joint 'elbow' axis.xyz`).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import Problem
from ..schema import IDENTIFIER, IDENTIFIER_WHAT, inertia_problem
from ..yamlio import describe

MAX_URDF_BYTES = 4 * 1024 * 1024
_MOVING = ("revolute", "prismatic", "continuous")


class _Report:
    def __init__(self, file: str):
        self.file = file
        self.problems: list[Problem] = []

    def add(self, el, field: str, expected: str, found: str) -> None:
        self.problems.append(Problem(self.file, getattr(el, "sourceline", None), field,
                                     expected, found))

    def numbers(self, el, attr: str, n: int, where: str, default: str | None = None):
        """Attribute `attr` of `el` as n finite floats, or None (problem recorded)."""
        raw = el.get(attr, default)
        field = f"{where}.{attr}"
        if raw is None:
            self.add(el, field, f"{n} number(s)", "nothing")
            return None
        parts = raw.split()
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            vals = None
        if vals is None or len(vals) != n or not all(math.isfinite(v) for v in vals):
            self.add(el, field, f"{n} finite number(s)", describe(raw))
            return None
        return np.array(vals)


def _read(path: Path, rep: _Report):
    from lxml import etree

    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_URDF_BYTES + 1)
    except OSError as e:
        rep.add(None, "", "a readable URDF file", e.strerror or str(e))
        return None
    if len(data) > MAX_URDF_BYTES:
        rep.add(None, "", f"a URDF of at most {MAX_URDF_BYTES} bytes", "more")
        return None
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                             huge_tree=False, remove_comments=True)
    try:
        root = etree.fromstring(data, parser)
    except etree.XMLSyntaxError as e:
        rep.problems.append(Problem(rep.file, e.lineno, "", "well-formed XML", str(e.msg)))
        return None
    if root.tag != "robot":
        rep.add(root, "", "a <robot> root element", f"<{root.tag}>")
        return None
    return root


def _name(rep: _Report, el, kind: str) -> str:
    name = el.get("name")
    if name is None or not IDENTIFIER.fullmatch(name):
        rep.add(el, f"{kind} name", IDENTIFIER_WHAT, describe(name))
    return name if isinstance(name, str) else "?"


def _check_origin(rep: _Report, el, where: str) -> None:
    origin = el.find("origin")
    if origin is not None:
        rep.numbers(origin, "xyz", 3, f"{where} origin", "0 0 0")
        rep.numbers(origin, "rpy", 3, f"{where} origin", "0 0 0")


def _check_link(rep: _Report, link) -> None:
    name = _name(rep, link, "link")
    inertial = link.find("inertial")
    if inertial is None:
        return
    where = f"link '{name}' inertial"
    _check_origin(rep, inertial, where)
    mass = inertial.find("mass")
    if mass is None:
        rep.add(inertial, f"{where}.mass", "a <mass value=...> element", "nothing")
    else:
        m = rep.numbers(mass, "value", 1, f"{where}.mass")
        if m is not None and not m[0] > 0:
            rep.add(mass, f"{where}.mass.value", "a mass > 0 kg", f"{m[0]:g}")
    el = inertial.find("inertia")
    if el is None:
        rep.add(inertial, f"{where}.inertia", "an <inertia ixx= ... izz=> element", "nothing")
        return
    vals = [rep.numbers(el, k, 1, f"{where}.inertia", "0")
            for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")]
    if any(v is None for v in vals):
        return
    ixx, iyy, izz, ixy, ixz, iyz = (float(v[0]) for v in vals)
    bad = inertia_problem(np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
    if bad is not None:
        rep.add(el, f"{where}.inertia", *bad)


def _check_joint(rep: _Report, joint) -> None:
    name = _name(rep, joint, "joint")
    kind = joint.get("type", "")
    where = f"joint '{name}'"
    _check_origin(rep, joint, where)
    if kind not in _MOVING:
        return
    axis_el = joint.find("axis")
    if axis_el is not None:
        axis = rep.numbers(axis_el, "xyz", 3, f"{where} axis", "1 0 0")
        if axis is not None and float(np.linalg.norm(axis)) < 1e-9:
            rep.add(axis_el, f"{where} axis.xyz", "a non-zero axis", describe(axis_el.get("xyz")))
    lim = joint.find("limit")
    if kind == "continuous":
        return
    if lim is None:
        rep.add(joint, f"{where} limit", "a <limit lower= upper= velocity= effort=> element "
                "(revolute and prismatic joints)", "nothing")
        return
    lo, hi, vel, eff = (rep.numbers(lim, a, 1, f"{where} limit", d)
                        for a, d in (("lower", "0"), ("upper", "0"), ("velocity", None),
                                     ("effort", None)))
    if lo is not None and hi is not None and not lo[0] < hi[0]:
        rep.add(lim, f"{where} limit", "lower < upper", f"lower {lo[0]:g}, upper {hi[0]:g}")
    for label, v in (("velocity", vel), ("effort", eff)):
        if v is not None and not v[0] > 0:
            rep.add(lim, f"{where} limit.{label}", f"a {label} limit > 0", f"{v[0]:g}")


def urdf_problems(path: str | Path) -> list[Problem]:
    """Every problem of the URDF at `path` (an empty list when it is fit for Pinocchio)."""
    rep = _Report(str(path))
    root = _read(Path(path), rep)
    if root is None:
        return rep.problems
    for link in root.findall("link"):
        _check_link(rep, link)
    for joint in root.findall("joint"):
        _check_joint(rep, joint)
    return rep.problems
