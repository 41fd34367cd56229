"""Mission files: YAML → validated, frozen `Mission` objects.

Mission file format
===================

A mission file holds ONE mission (the top-level mapping is the mission) or SEVERAL under
``missions:``. World frame E is ENU (x east, y north, z up), SI units, angles in radians,
quaternions in ROS order (x, y, z, w), Euler angles ZYX: R = Rz(yaw)·Ry(pitch)·Rx(roll).

.. code-block:: yaml

    name: recon_4dof                 # required, non-empty string (≤ 200 characters)
    plant: ../plants/am4dof_camera.yaml   # required: vehicle file, relative to this file
    rate_hz: 20                      # > 0 and ≤ 1000; setpoint rate and constraint sampling; default 20
    start:                           # required, exactly one of two forms:
      base_position: [0, 0, 1.5]     #  (a) base position (m, E),
      yaw: 0.0                       #      yaw (rad, default 0),
      joints: [0.0, 0.6, -0.3, 0.0]  #      k joint values in the vehicle's joint order, inside
                                     #      the joint limits (may be omitted when k = 0)
      # tool:                        #  (b) a start tool pose; IK chooses base, yaw and joints
      #   position: [x, y, z]
      #   rpy: [roll, pitch, yaw]    #      or quaternion: [x, y, z, w] (exactly one)
    limits:                          # optional
      corridor: {lo: [x, y, z], hi: [x, y, z]}   # optional mission-wide box (m); absent = unbounded
      base_velocity: 1.0             # m/s, > 0, scalar or [vx, vy, vz]; default 1.0
      body_rate: [2.0, 2.0, 1.0]     # rad/s, > 0, scalar or 3-vector; default [2, 2, 1]
      tilt: 0.35                     # rad, |roll|, |pitch| ≤ tilt, in (0, π/2); default 0.35
    planner:                         # optional
      mode: optimal                  # optimal | presolve; default optimal
      order: 9                       # polynomial order m, integer in [9, 20]; default 9
      hover_derivatives: 4           # integer ≥ 4, ≤ (order − 1) / 2; default 4
      objective:                     # optimal mode: J = T + kinetic_energy·∫σ̇ᵀWσ̇ dt
        kinetic_energy: 0.01         #   ≥ 0 (s²/m² for weight 1); default 0.01
      weights:                       # diagonal of W = [wx, wy, wz, wψ, wη1 … wηk], all > 0
        position: 1.0                #   scalar or 3-list; default 1
        yaw: 0.1                     #   scalar; default 0.1
        joints: 0.5                  #   scalar or k-list; default 0.5
    verify:                          # optional; tolerances (m, > 0) of `amplan verify`
      feedforward: full              # none | velocity | full; default full
      tool_rms_m: 0.05               # default 0.05, ≤ tool_max_m
      tool_max_m: 0.15               # default 0.15
      base_rms_m: 0.05               # default 0.05, ≤ base_max_m
      base_max_m: 0.15               # default 0.15
      final_tool_error_m: 0.05       # default 0.05
    export:                          # optional; how plan.mcap frames the mission for PX4
      lead_in_s: 3.0                 # hover at the start pose with the offboard heartbeat before
                                     # the mission (time to switch to Offboard), s in [0, 3600]
      tail_s: 3.0                    # hold at the final pose after the mission, s in [0, 3600]
      px4: v1.16                     # v1.14 | v1.15 | v1.16 (v1.16 also for v1.17, v1.18, main): px4_msgs layout
      px4_timestamp: zero            # zero (PX4 stamps on arrival) | stamp (header stamp in µs)
    waypoints:                       # required, at least 1; visited in order
      - name: north_face             # required, unique within the mission
        position: [x, y, z]          # required: tool position in E (m)
        rpy: [roll, pitch, yaw]      # tool orientation: rpy OR quaternion: [x, y, z, w] (exactly one)
        hold_s: 2.0                  # hover time at the waypoint (s), ≥ 0; default 0
        gripper: open                # open | closed: command in force during this waypoint's
                                     # hold; only for a vehicle with a gripper; absent = unchanged
        corridor:                    # optional: one box {lo, hi}, or a list of boxes that the
          - {lo: [..], hi: [..]}     # segment reaching this waypoint passes through, in order;
          - {lo: [..], hi: [..]}     # absent = the mission corridor

Several missions in one file::

    defaults:                        # optional, merged under every mission (mappings are merged
      plant: ../plants/x.yaml        # key by key, recursively; lists and scalars are replaced)
      limits: {tilt: 0.3}
    missions:
      - {name: a, start: ..., waypoints: [...]}
      - {name: b, ...}

Corridors. A box is ``{lo: [x, y, z], hi: [x, y, z]}`` with lo < hi on every axis. The whole
vehicle must stay inside (the planner checks its every solid, amplan.vehicle.geometry). Whatever
the arm does, the base with its rotors must fit at hover, at its best yaw
(geometry.base_clearance: reach below and above the base origin per axis, and the narrowest
width). Hence, when the vehicle is known, the loader requires: every box (the mission corridor
and each waypoint box, clipped to the mission corridor) at least that wide on every axis; each
waypoint box intersecting the mission corridor; consecutive boxes of a waypoint's sequence
overlapping, with an overlap at least that wide; a start ``base_position`` inside the mission
corridor and inside the first box of the first waypoint's corridor, shrunk by the base's reach. Waypoint boxes are
stored clipped to the mission corridor (``Box`` ∩ ``limits.corridor``).

Names. ``safe_name`` (the output folder) is ``name`` with every character outside
``[A-Za-z0-9._-]`` replaced by ``_`` and leading dots stripped; a name whose safe name is empty is
an error, as are two missions of one file with the same name or the same safe name.

Every problem of the file is reported at once (``MissionError.problems``), each as
``file:line: field.path: expected …, found …``; problems of the vehicle file are re-reported with
the vehicle file's own file:line.
"""
from __future__ import annotations

import hashlib
import logging
import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, MissionError, Problem, VehicleError
from ..rotations import quat_from_rpy
from ..schema import Checker
from ..vehicle.loader import load_vehicle
from ..vehicle.types import VehicleDescription
from ..yamlio import Doc, Path_, describe, describe_document, fmt_path, load_yaml
from .types import (DEFAULT_KINETIC_ENERGY_WEIGHT, MAX_FRAME_S, PX4_TIMESTAMPS, PX4_VERSIONS,
                    Box, ExportOptions, Limits, Mission, Objective, PlannerOptions, StartState,
                    VerifyOptions, Waypoint)

log = logging.getLogger(__name__)

__all__ = ["load_missions", "parse_missions", "safe_name"]

MISSION_KEYS = ["name", "plant", "rate_hz", "start", "limits", "planner", "verify", "export",
                "waypoints"]
START_KEYS = ["base_position", "yaw", "joints", "tool"]
LIMIT_KEYS = ["corridor", "base_velocity", "body_rate", "tilt"]
PLANNER_KEYS = ["mode", "order", "hover_derivatives", "weights", "objective"]
OBJECTIVE_KEYS = ["kinetic_energy"]
WEIGHT_KEYS = ["position", "yaw", "joints"]
VERIFY_KEYS = ["feedforward", "tool_rms_m", "tool_max_m", "base_rms_m", "base_max_m",
               "final_tool_error_m"]
EXPORT_KEYS = ["lead_in_s", "tail_s", "px4", "px4_timestamp"]
WAYPOINT_KEYS = ["name", "position", "rpy", "quaternion", "hold_s", "gripper", "corridor"]

DEFAULT_RATE_HZ = 20.0
MAX_RATE_HZ = 1000.0
DEFAULT_BASE_VELOCITY = (1.0, 1.0, 1.0)
DEFAULT_BODY_RATE = (2.0, 2.0, 1.0)
DEFAULT_TILT = 0.35
DEFAULT_WEIGHTS = {"position": 1.0, "yaw": 0.1, "joints": 0.5}
MAX_NAME = 200
_AXES = "xyz"


# ---------------------------------------------------------------------------------- helpers

def safe_name(name: str) -> str:
    """Folder name for a mission: chars outside [A-Za-z0-9._-] → '_', leading dots stripped.

    May return '' (callers report that); never returns '.' or '..'.
    """
    return re.sub(r"[^A-Za-z0-9._-]", "_", name).lstrip(".")


class _MissionDoc:
    """One mission of a file, seen through mission-relative field paths.

    `origin` maps a mission-relative path to the path where that value was written in the file
    (under ``missions[i]`` or ``defaults``), so problems name the field and line the user wrote.
    """

    def __init__(self, doc: Doc, origin: dict):
        self.doc, self.origin, self.file = doc, origin, doc.file

    def source(self, path: Path_) -> tuple:
        path = tuple(path)
        for n in range(len(path), -1, -1):
            if path[:n] in self.origin:
                return self.origin[path[:n]] + path[n:]
        return path

    def line(self, path: Path_) -> int | None:
        return self.doc.line(self.source(path))

    def problem(self, path: Path_, expected: str, found: str) -> Problem:
        src = self.source(path)
        return Problem(self.doc.file, self.doc.line(src), fmt_path(src), expected, found)


def _merge(default: Any, dsrc: tuple, value: Any, vsrc: tuple, rel: tuple, origin: dict) -> Any:
    """Merge `value` over `default` (mappings key by key, recursively), recording origins: a
    value taken whole from one side is recorded at its root only (`_MissionDoc.source` appends
    the rest of a path below it)."""
    origin[rel] = vsrc
    if not (isinstance(default, dict) and isinstance(value, dict)):
        return value
    out = {}
    for k, v in value.items():
        if k in default:
            out[k] = _merge(default[k], dsrc + (k,), v, vsrc + (k,), rel + (k,), origin)
        else:
            origin[rel + (k,)] = vsrc + (k,)
            out[k] = v
    for k, v in default.items():
        if k not in value:
            origin[rel + (k,)] = dsrc + (k,)
            out[k] = v
    return out


def _fmt(v) -> str:
    return "[" + ", ".join(f"{x:g}" for x in v) + "]"


# ---------------------------------------------------------------------------------- fields

def _scalar_or_vector(c: Checker, path: tuple, value: Any, n: int, unit: str) -> np.ndarray | None:
    """A positive number (same on every axis) or a list of n positive numbers → shape (n,)."""
    if isinstance(value, list):
        return c.vector(path, value, n, positive=True)
    v = c.number(path, value, positive=True,
                 what=f"a number > 0 or a list of {n} numbers > 0 ({unit})")
    return None if v is None else np.full(n, float(v))


def _orientation(c: Checker, path: tuple, m: dict) -> np.ndarray | None:
    """`rpy` or `quaternion` (exactly one) of mapping m at path → quaternion (x, y, z, w)."""
    has_rpy, has_q = "rpy" in m, "quaternion" in m
    if has_rpy and has_q:
        c.add(path + ("quaternion",), "exactly one of rpy or quaternion", "both")
        return None
    if has_rpy:
        rpy = c.vector(path + ("rpy",), m["rpy"], 3)
        return None if rpy is None else quat_from_rpy(rpy)
    if has_q:
        return c.quaternion(path + ("quaternion",), m["quaternion"])
    c.add(path + ("rpy",), "a tool orientation: rpy [roll, pitch, yaw] or quaternion [x, y, z, w]",
          "nothing")
    return None


def _box(c: Checker, path: tuple, value: Any) -> Box | None:
    m = c.mapping(path, value, ["lo", "hi"], ["lo", "hi"])
    if m is None:
        return None
    lo = c.vector(path + ("lo",), m["lo"], 3) if "lo" in m else None
    hi = c.vector(path + ("hi",), m["hi"], 3) if "hi" in m else None
    if lo is None or hi is None:
        return None
    bad = [a for a in range(3) if lo[a] >= hi[a]]
    if bad:
        a = bad[0]
        c.add(path + ("hi",), "a box with lo < hi on every axis",
              f"lo.{_AXES[a]} = {lo[a]:g} ≥ hi.{_AXES[a]} = {hi[a]:g}")
        return None
    return Box(lo, hi)


def _intersect(a: Box, b: Box) -> tuple[np.ndarray, np.ndarray]:
    return np.maximum(a.lo, b.lo), np.minimum(a.hi, b.hi)


def _clearance(veh: VehicleDescription | None):
    """(lower, upper, width) of the vehicle's base at hover (geometry.base_clearance), or None
    when the vehicle is unknown."""
    if veh is None:
        return None
    key = (veh.sha256, veh.file)
    if key not in _CLEARANCE:
        from ..vehicle.geometry import base_clearance

        _CLEARANCE[key] = base_clearance(veh)
    return _CLEARANCE[key]


_CLEARANCE: dict = {}
_BASE_FITS = "(the base with its rotors must fit at hover, at its best yaw)"


def _check_width(c: Checker, path: tuple, lo, hi, clr, what: str) -> bool:
    width = hi - lo
    narrow = [a for a in range(3) if width[a] < clr[2][a] - 1e-12]
    if narrow:
        a = narrow[0]
        c.add(path, f"{what} at least {_fmt(clr[2])} m wide on x, y, z {_BASE_FITS}",
              f"width {width[a]:g} m on {_AXES[a]}")
        return False
    return True


def _check_point_in(c: Checker, path: tuple, p: np.ndarray, box_lo, box_hi, clr, what: str) -> None:
    """p must lie in [lo + lower, hi − upper] (clr: _clearance; None when the vehicle is
    unknown)."""
    lower, upper = (clr[0], clr[1]) if clr is not None else (np.zeros(3), np.zeros(3))
    lo, hi = box_lo + lower, box_hi - upper
    out = [a for a in range(3) if not (lo[a] - 1e-9 <= p[a] <= hi[a] + 1e-9)]
    if out:
        a = out[0]
        margin = " shrunk by the base's reach at hover" if clr is not None else ""
        c.add(path, f"a base position inside {what}{margin}: {_AXES[a]} in [{lo[a]:g}, {hi[a]:g}]",
              f"{_fmt(p)}")


# ---------------------------------------------------------------------------------- sections

def _start(c: Checker, value: Any, veh: VehicleDescription | None) -> StartState | None:
    path = ("start",)
    m = c.mapping(path, value, START_KEYS)
    if m is None:
        return None
    form_a = [k for k in ("base_position", "yaw", "joints") if k in m]
    if "tool" in m:
        if form_a:
            c.add(path + (form_a[0],), "either base_position/yaw/joints or tool (IK), not both",
                  f"both '{form_a[0]}' and 'tool'")
            return None
        tp = path + ("tool",)
        tm = c.mapping(tp, m["tool"], ["position", "rpy", "quaternion"], ["position"])
        if tm is None:
            return None
        pos = c.vector(tp + ("position",), tm["position"], 3) if "position" in tm else None
        quat = _orientation(c, tp, tm)
        if pos is None or quat is None:
            return None
        return StartState(None, None, None, pos, quat)
    if "base_position" not in m:
        c.add(path + ("base_position",), "this required field (or a start tool pose 'tool')", "nothing")
        base = None
    else:
        base = c.vector(path + ("base_position",), m["base_position"], 3)
    yaw = c.number(path + ("yaw",), m.get("yaw", 0.0))
    joints = None
    jp = path + ("joints",)
    if "joints" not in m:
        if veh is not None and veh.k == 0:
            joints = np.zeros(0)
        elif veh is not None:  # (without a vehicle its joint count is unknown: not reported)
            c.add(jp, f"this required field (one value per joint {veh.joint_names})", "nothing")
    elif veh is None:
        seq = c.sequence(jp, m["joints"])
        if seq is not None:
            vals = [c.number(jp + (i,), v) for i, v in enumerate(seq)]
            joints = None if any(v is None for v in vals) else np.array(vals, dtype=float)
    else:
        if not isinstance(m["joints"], list) or len(m["joints"]) != veh.k:
            c.add(jp, f"a list of {veh.k} joint values {veh.joint_names}", describe(m["joints"]))
        else:
            joints = c.vector(jp, m["joints"], veh.k)
            if joints is not None:
                outside = [(i, q, j) for i, (q, j) in enumerate(zip(joints, veh.joints))
                           if not (j.lower <= q <= j.upper)]
                for i, q, j in outside:
                    c.add(jp + (i,), f"joint '{j.name}' within its limits "
                          f"[{j.lower:g}, {j.upper:g}]", f"{q:g}")
                if outside:
                    joints = None
    if base is None or yaw is None or joints is None:
        return None
    return StartState(base, yaw, joints, None, None)


def _limits(c: Checker, value: Any, veh: VehicleDescription | None
            ) -> tuple[Limits | None, Box | None]:
    """→ (limits or None when any field is bad, the mission corridor box when it is valid)."""
    path = ("limits",)
    m = c.mapping(path, {} if value is None else value, LIMIT_KEYS)
    if m is None:
        return None, None
    corridor = None
    corridor_ok = True
    if m.get("corridor") is not None:
        corridor = _box(c, path + ("corridor",), m["corridor"])
        corridor_ok = corridor is not None
        if corridor is not None and veh is not None:
            corridor_ok = _check_width(c, path + ("corridor",), corridor.lo, corridor.hi,
                                       _clearance(veh), "a corridor")
    vel = _scalar_or_vector(c, path + ("base_velocity",),
                            m.get("base_velocity", list(DEFAULT_BASE_VELOCITY)), 3, "m/s")
    rate = _scalar_or_vector(c, path + ("body_rate",),
                             m.get("body_rate", list(DEFAULT_BODY_RATE)), 3, "rad/s")
    tilt = c.number(path + ("tilt",), m.get("tilt", DEFAULT_TILT), positive=True,
                    what="a tilt angle in (0, π/2) rad")
    if tilt is not None and tilt >= math.pi / 2:
        c.add(path + ("tilt",), "a tilt angle in (0, π/2) rad", describe(tilt))
        tilt = None
    if not corridor_ok:  # reported once: nothing is checked against a corridor that is wrong
        return None, None
    if vel is None or rate is None or tilt is None:
        return None, corridor
    return Limits(corridor, vel, rate, tilt), corridor


_HOVER_WHY = ("a hover end needs σ̇ = σ̈ = σ⁽³⁾ = σ⁽⁴⁾ = 0: body rates depend on the jerk, "
              "angular accelerations on the snap")


def _planner(c: Checker, value: Any, veh: VehicleDescription | None) -> PlannerOptions | None:
    path = ("planner",)
    m = c.mapping(path, {} if value is None else value, PLANNER_KEYS)
    if m is None:
        return None
    mode = c.choice(path + ("mode",), m.get("mode", "optimal"), ["optimal", "presolve"])
    order = c.number(path + ("order",), m.get("order", 9), integer=True, lo=9, hi=20,
                     what=f"an integer in [9, 20] (the hover ends fix 2·(4 + 1) = 10 "
                     f"coefficients: {_HOVER_WHY})")
    hover = c.number(path + ("hover_derivatives",), m.get("hover_derivatives", 4),
                     integer=True, lo=4, what=f"an integer ≥ 4 ({_HOVER_WHY}; the paper's "
                     f"Lemma 1 zeroes only σ̇ and σ̈, which leaves the body rates and torques "
                     f"jumping at the ends)")
    if order is not None and hover is not None and hover > (order - 1) // 2:
        c.add(path + ("hover_derivatives",),
              f"at most (order − 1)/2 = {(order - 1) // 2} for order {order} (the 2·(h + 1) "
              f"endpoint conditions must fit the order + 1 coefficients)", repr(hover))
        hover = None
    wp = path + ("weights",)
    wm = c.mapping(wp, m.get("weights", {}), WEIGHT_KEYS)
    weights = None
    if wm is not None:
        w_pos = _scalar_or_vector(c, wp + ("position",), wm.get("position", DEFAULT_WEIGHTS["position"]),
                                  3, "dimensionless")
        w_yaw = c.number(wp + ("yaw",), wm.get("yaw", DEFAULT_WEIGHTS["yaw"]), positive=True)
        jv = wm.get("joints", DEFAULT_WEIGHTS["joints"])
        w_j = None
        if isinstance(jv, list) and veh is None:
            seq = c.sequence(wp + ("joints",), jv)
            vals = [c.number(wp + ("joints", i), v, positive=True) for i, v in enumerate(seq or [])]
        elif isinstance(jv, list):
            if len(jv) != veh.k:
                c.add(wp + ("joints",), f"a number > 0 or a list of {veh.k} numbers > 0 "
                      f"{veh.joint_names}", describe(jv))
            else:
                w_j = c.vector(wp + ("joints",), jv, veh.k, positive=True)
        else:
            s = c.number(wp + ("joints",), jv, positive=True,
                         what="a number > 0 or a list of k numbers > 0 (one per joint)")
            if s is not None and veh is not None:
                w_j = np.full(veh.k, s)
        if w_pos is not None and w_yaw is not None and w_j is not None:
            weights = np.concatenate([w_pos, [w_yaw], w_j])
    op = path + ("objective",)
    om = c.mapping(op, m.get("objective", {}), OBJECTIVE_KEYS)
    w_e = None
    if om is not None:
        w_e = c.number(op + ("kinetic_energy",),
                       om.get("kinetic_energy", DEFAULT_KINETIC_ENERGY_WEIGHT), nonneg=True)
    if mode is None or order is None or hover is None or weights is None or w_e is None:
        return None
    return PlannerOptions(mode=mode, order=order, hover_derivatives=hover, weights=weights,
                          objective=Objective(float(w_e)))


def _verify(c: Checker, value: Any) -> VerifyOptions | None:
    path = ("verify",)
    m = c.mapping(path, {} if value is None else value, VERIFY_KEYS)
    if m is None:
        return None
    d = VerifyOptions()
    ff = c.choice(path + ("feedforward",), m.get("feedforward", d.feedforward),
                  ["none", "velocity", "full"])
    vals = {k: c.number(path + (k,), m.get(k, getattr(d, k)), positive=True)
            for k in VERIFY_KEYS[1:]}
    for rms, mx in (("tool_rms_m", "tool_max_m"), ("base_rms_m", "base_max_m")):
        if vals[rms] is not None and vals[mx] is not None and vals[rms] > vals[mx]:
            c.add(path + (rms,), f"{rms} ≤ {mx} = {vals[mx]:g}", describe(vals[rms]))
            vals[rms] = None
    if ff is None or any(v is None for v in vals.values()):
        return None
    return VerifyOptions(feedforward=ff, **vals)


def _export(c: Checker, value: Any) -> ExportOptions | None:
    path = ("export",)
    m = c.mapping(path, {} if value is None else value, EXPORT_KEYS)
    if m is None:
        return None
    d = ExportOptions()
    vals = {k: c.number(path + (k,), m.get(k, getattr(d, k)), lo=0.0, hi=MAX_FRAME_S)
            for k in ("lead_in_s", "tail_s")}
    vals["px4"] = c.choice(path + ("px4",), m.get("px4", d.px4), PX4_VERSIONS)
    vals["px4_timestamp"] = c.choice(path + ("px4_timestamp",),
                                     m.get("px4_timestamp", d.px4_timestamp), PX4_TIMESTAMPS)
    if any(v is None for v in vals.values()):
        return None
    return ExportOptions(**vals)


def _corridor_seq(c: Checker, path: tuple, value: Any, mission_box: Box | None,
                  clr) -> tuple[Box, ...] | None:
    """A waypoint's corridor: one box or a list of boxes → boxes clipped to the mission box."""
    if isinstance(value, list):
        seq = c.sequence(path, value, min_len=1)
        items = [(path + (j,), v) for j, v in enumerate(seq or [])]
        if seq is None:
            return None
    else:
        items = [(path, value)]
    boxes: list[Box | None] = []
    for bp, bv in items:
        b = _box(c, bp, bv)
        if b is not None and mission_box is not None:
            lo, hi = _intersect(b, mission_box)
            if np.any(lo >= hi):
                a = int(np.argmax(lo >= hi))
                c.add(bp, "a box that intersects the mission corridor limits.corridor "
                      f"({_fmt(mission_box.lo)} .. {_fmt(mission_box.hi)})",
                      f"no overlap on {_AXES[a]} (box {_fmt(b.lo)} .. {_fmt(b.hi)})")
                b = None
            else:
                b = Box(lo, hi)
        if b is not None and clr is not None:
            what = "a box (clipped to the mission corridor)" if mission_box is not None else "a box"
            if not _check_width(c, bp, b.lo, b.hi, clr, what):
                b = None
        boxes.append(b)
    ok = all(b is not None for b in boxes)
    for j in range(len(boxes) - 1):
        a, b = boxes[j], boxes[j + 1]
        if a is None or b is None:
            continue
        lo, hi = _intersect(a, b)
        bp = items[j + 1][0]
        if np.any(lo >= hi):
            ax = int(np.argmax(lo >= hi))
            c.add(bp, f"a box that overlaps the previous box [{j}] of the sequence",
                  f"a gap on {_AXES[ax]}: [{a.lo[ax]:g}, {a.hi[ax]:g}] then [{b.lo[ax]:g}, {b.hi[ax]:g}]")
            ok = False
        elif clr is not None and np.any(hi - lo < clr[2] - 1e-12):
            ax = int(np.argmax(hi - lo < clr[2] - 1e-12))
            c.add(bp, f"an overlap with the previous box [{j}] at least {_fmt(clr[2])} m wide on "
                  f"x, y, z (the base must pass from one box to the next inside both)",
                  f"overlap {hi[ax] - lo[ax]:g} m wide on {_AXES[ax]}")
            ok = False
    return tuple(boxes) if ok else None


def _waypoints(c: Checker, value: Any, veh: VehicleDescription | None,
               mission_box: Box | None) -> list[Waypoint] | None:
    path = ("waypoints",)
    seq = c.sequence(path, value, min_len=1)
    if seq is None:
        return None
    out: list[Waypoint | None] = []
    seen: dict[str, int] = {}
    clr = _clearance(veh)
    for i, wv in enumerate(seq):
        wp = path + (i,)
        m = c.mapping(wp, wv, WAYPOINT_KEYS, ["name", "position"])
        if m is None:
            out.append(None)
            continue
        name = c.string(wp + ("name",), m["name"]) if "name" in m else None
        if name is not None:
            if name in seen:
                c.add(wp + ("name",), "unique waypoint names within the mission",
                      f"'{name}' again (first at waypoints[{seen[name]}])")
                name = None
            else:
                seen[name] = i
        pos = c.vector(wp + ("position",), m["position"], 3) if "position" in m else None
        quat = _orientation(c, wp, m)
        hold = c.number(wp + ("hold_s",), m.get("hold_s", 0.0), nonneg=True)
        grip, grip_ok = None, True
        if "gripper" in m:
            grip = c.choice(wp + ("gripper",), m["gripper"], ["open", "closed"])
            grip_ok = grip is not None
            if grip is not None and veh is not None and veh.gripper is None:
                c.add(wp + ("gripper",), f"no gripper command (vehicle '{veh.name}' has no gripper)",
                      f"gripper: {grip}")
                grip_ok = False
        corridor: tuple[Box, ...] | None = ()
        if m.get("corridor") is not None:
            corridor = _corridor_seq(c, wp + ("corridor",), m["corridor"], mission_box, clr)
        if any(x is None for x in (name, pos, quat, hold, corridor)) or not grip_ok:
            out.append(None)
            continue
        out.append(Waypoint(name=name, position=pos, quat=quat, hold_s=hold, corridor=corridor,
                            gripper=grip, line=c.doc.line(wp)))
    if any(w is None for w in out):
        return None
    return out


# ---------------------------------------------------------------------------------- missions

class _Plants:
    """Vehicle files loaded once per mission file; their problems are reported once."""

    def __init__(self):
        self.cache: dict[str, tuple[VehicleDescription | None, list[Problem], str]] = {}

    def get(self, path: str) -> tuple[VehicleDescription | None, list[Problem], str, bool]:
        first = path not in self.cache
        if first:
            try:
                self.cache[path] = (load_vehicle(path), [], "")
            except VehicleError as e:
                self.cache[path] = (None, list(e.problems), f"an invalid vehicle file "
                                    f"({len(e.problems)} problem(s), listed with their own file:line)")
            except InputError as e:
                why = "; ".join(p.found for p in e.problems) or str(e)
                self.cache[path] = (None, [p for p in e.problems if p.line is not None],
                                    f"{why} ({path})")
        veh, probs, found = self.cache[path]
        return veh, probs, found, first


def _mission(c: Checker, data: Any, doc: Doc, plants: _Plants) -> Mission | None:
    top = c.mapping((), data, MISSION_KEYS, ["name", "plant", "start", "waypoints"])
    if top is None:
        return None
    name = sname = None
    if "name" in top:
        name = c.string(("name",), top["name"])
        if name is not None and len(name) > MAX_NAME:
            c.add(("name",), f"a name of at most {MAX_NAME} characters", f"{len(name)} characters")
            name = None
        if name is not None:
            sname = safe_name(name)
            if not sname:
                c.add(("name",), "a name with at least one character of [A-Za-z0-9_-] "
                      "(it names the output folder)", describe(name))
                name = None
    veh = None
    plant_path = None
    if "plant" in top:
        plant = c.string(("plant",), top["plant"], what="a vehicle file path (string)")
        if plant is not None:
            plant_path = os.path.normpath(str(Path(doc.file).parent / plant))
            veh, vprobs, found, first = plants.get(plant_path)
            if veh is None:
                c.add(("plant",), "a readable, valid vehicle file", found)
                if first:
                    c.problems.extend(vprobs)
    rate = c.number(("rate_hz",), top.get("rate_hz", DEFAULT_RATE_HZ), positive=True,
                    what=f"a rate in (0, {MAX_RATE_HZ:g}] Hz")
    if rate is not None and rate > MAX_RATE_HZ:
        c.add(("rate_hz",), f"a rate in (0, {MAX_RATE_HZ:g}] Hz", describe(rate))
        rate = None
    limits, mission_box = _limits(c, top.get("limits"), veh)
    start = _start(c, top["start"], veh) if "start" in top else None
    planner = _planner(c, top.get("planner"), veh)
    verify = _verify(c, top.get("verify"))
    export = _export(c, top.get("export"))
    waypoints = _waypoints(c, top["waypoints"], veh, mission_box) if "waypoints" in top else None

    # Start base position: inside the mission corridor and the first segment's first box.
    if start is not None and start.base_position is not None:
        d = _clearance(veh)
        if mission_box is not None:
            _check_point_in(c, ("start", "base_position"), start.base_position,
                            mission_box.lo, mission_box.hi, d, "the mission corridor limits.corridor")
        if waypoints and waypoints[0].corridor:
            b0 = waypoints[0].corridor[0]
            _check_point_in(c, ("start", "base_position"), start.base_position, b0.lo, b0.hi, d,
                            f"the first corridor box of waypoint '{waypoints[0].name}'")
    if c.problems or veh is None:
        return None
    return Mission(name=name, safe_name=sname, file=doc.file, line=c.doc.line(()),
                   plant_path=plant_path, vehicle=veh, rate_hz=rate, start=start, limits=limits,
                   planner=planner, verify=verify, waypoints=tuple(waypoints), text=doc.text,
                   sha256=hashlib.sha256(doc.text).hexdigest(), export=export)


def parse_missions(doc: Doc) -> list[Mission]:
    """Validate a loaded mission document (see the module docstring for the format).

    Plant paths are resolved relative to the directory of ``doc.file``. Raises MissionError
    listing every problem of every mission of the file.
    """
    problems: list[Problem] = []
    top_c = Checker(doc, MissionError)
    data = doc.data
    entries: list[tuple[Any, dict]] = []  # (mission data, origin)
    if isinstance(data, dict) and "missions" in data:
        top_c.mapping((), data, ["missions", "defaults"])
        defaults = data.get("defaults")
        if defaults is not None and not isinstance(defaults, dict):
            top_c.add(("defaults",), "a mapping of mission fields", describe(defaults))
            defaults = None
        seq = top_c.sequence(("missions",), data["missions"], min_len=1)
        for i, entry in enumerate(seq or []):
            src = ("missions", i)
            if not isinstance(entry, dict):
                top_c.add(src, "a mission (a mapping)", describe(entry))
                continue
            origin: dict = {}
            merged = _merge(defaults or {}, ("defaults",), entry, src, (), origin)
            entries.append((merged, origin))
    elif isinstance(data, dict):
        if "defaults" in data:
            top_c.add(("defaults",), "defaults only together with a missions: list",
                      "defaults in a single-mission file")
        entries.append(({k: v for k, v in data.items() if k != "defaults"}, {(): ()}))
    else:
        top_c.add((), "a mission (a mapping) or a mapping with a missions: list",
                  describe_document(data))
    problems.extend(top_c.problems)

    plants = _Plants()
    missions: list[Mission] = []
    names: dict[str, tuple] = {}
    folders: dict[str, tuple] = {}
    for data_i, origin in entries:
        view = _MissionDoc(doc, origin)
        c = Checker(view, MissionError)  # type: ignore[arg-type]
        mission = _mission(c, data_i, doc, plants)
        nm = data_i.get("name") if isinstance(data_i, dict) else None
        if isinstance(nm, str) and nm.strip():
            where = view.source(())
            folder = safe_name(nm)
            if nm in names:
                c.add(("name",), "unique mission names within the file",
                      f"'{nm}' again (first at {fmt_path(names[nm])})")
            elif folder and folder in folders:
                c.add(("name",), "mission names giving distinct output folders",
                      f"'{nm}' → outputs/{folder}, as {fmt_path(folders[folder])}")
            names.setdefault(nm, where)
            if folder:
                folders.setdefault(folder, where)
        problems.extend(c.problems)
        if mission is not None:
            missions.append(mission)
    problems = list(dict.fromkeys(problems))  # defaults shared by missions: report once
    if problems:
        raise MissionError(problems)
    log.debug("loaded %d mission(s) from %s", len(missions), doc.file)
    return missions


def load_missions(path: str | Path) -> list[Mission]:
    """Load and validate a mission file; raises MissionError (exit code 2) listing every problem."""
    try:
        doc = load_yaml(path, "mission file")
    except MissionError:
        raise
    except InputError as e:
        raise MissionError(e.problems or str(e)) from None
    return parse_missions(doc)
