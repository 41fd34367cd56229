"""Property-based fuzzing of the mission loader and the planner (issue 8).

1. Random VALID missions on the shipped vehicles (optimal or presolve mode) (positions a short hop apart, orientations
   from each vehicle's feasible task space — Case 1: rpy [0, 0.3, ψ]; Case 2: rpy [0, θ, ψ]
   with θ in the joint range; Case 3: moderate roll and pitch —, hold times, optional
   corridors and box sequences, gripper commands, random limits and planner options) load and
   plan without raising: either status ok (every dense-sample margin ≥ 0, finite plan,
   waypoints reached) or infeasible naming a Table I constraint (or 'orientation' /
   'corridor') with a detail.
2. Random INVALID single-field edits of such missions (NaN, ±inf, wrong type, negative or
   zero, empty or wrong-length lists, non-unit quaternions, joints beyond their limits,
   reversed/narrow/disjoint boxes, typo'd keys, missing required fields, …) raise MissionError
   with a problem on the edited field path, as `file:line: field: expected …, found …`.
   (tests/test_mission.py has the fixed-mission version of this property; this one edits
   random missions of every shipped vehicle.)

Example counts come from the Hypothesis profile selected in conftest.py: "ci" by default (in
`make test`), "fuzz" with AMPLAN_FUZZ_PROFILE=fuzz (`make fuzz`, ≥ 2,000 examples per test).
"""
from __future__ import annotations

import copy
import math
from functools import lru_cache

import numpy as np
import pytest
import yaml
from hypothesis import event, given, settings
from hypothesis import strategies as st

from amplan.plan.constraints import NAMES, TOL, SegmentConstraints, control_samples
from amplan.errors import InfeasibleError, MissionError
from amplan.mission import parse_missions, quat_from_rpy
from amplan.plan.planner import plan_mission
from amplan.plan.temporal import DENSE, MIN_DENSE_SAMPLES
from amplan.vehicle import VehicleModel
from amplan.yamlio import parse_yaml
from conftest import FUZZ_PROFILE, ROOT

PROFILE = settings.get_profile(FUZZ_PROFILE)
FILE = str(ROOT / "tests" / "fuzz_mission.yaml")  # never written: plant paths are absolute
ALLOWED_CONSTRAINTS = set(NAMES) | {"orientation", "corridor"}
RATE_LIMITS = {"tilt", "base_velocity", "body_rate", "joint_velocity"}

# Per shipped vehicle: start joints (each a (lo, hi) range, or a tuple of choices) and the
# reachable tool orientations as (roll, pitch) ranges; yaw is free for every vehicle.
VEHICLES = {
    "quad_boom": dict(joints=(), roll=(0.0, 0.0), pitch=(0.3, 0.3),
                      limits=()),
    "quad_1dof": dict(joints=((-0.8, 1.0),), roll=(0.0, 0.0), pitch=(-1.2, 1.4),
                      limits=((-1.2, 1.4),)),
    "am4dof_camera": dict(joints=((-0.4, 0.4), (0.2, 1.0), (-0.8, 0.2), (-0.5, 0.5)),
                          roll=(-0.6, 0.6), pitch=(-0.6, 1.0),
                          limits=((-1.6, 1.6), (-2.0, 2.0), (-1.8, 1.8), (-2.6, 2.6))),
    "am3dof_gripper": dict(joints=((0.8, 1.6), (-0.2, 0.6), (-0.5, 0.5), (0.005, 0.04, 0.02)),
                           roll=(-0.6, 0.6), pitch=(0.0, 1.57),
                           limits=((-0.5, 2.0), (-2.2, 2.2), (-2.6, 2.6), (0.0, 0.04))),
}
MARGIN = 1.3  # m: corridor boxes extend this far around the points they must contain


@lru_cache(maxsize=None)
def clearance(vehicle: str):
    """(lower, upper, width) of the vehicle's base at hover (the loader's corridor minimum)."""
    from amplan.vehicle import load_vehicle
    from amplan.vehicle.geometry import base_clearance

    return base_clearance(load_vehicle(ROOT / "plants" / f"{vehicle}.yaml"))


def _num(lo: float, hi: float, digits: int = 3):
    if lo == hi:
        return st.just(lo)
    return st.floats(lo, hi, allow_nan=False).map(lambda x: min(max(round(x, digits), lo), hi))


def _box(points, margin=MARGIN) -> dict:
    p = np.array(points, dtype=float)
    return {"lo": [round(float(v), 3) for v in p.min(axis=0) - margin],
            "hi": [round(float(v), 3) for v in p.max(axis=0) + margin]}


@st.composite
def _orientation(draw, spec, anywhere: bool = False) -> dict:
    """A tool orientation in the vehicle's task space (anywhere: possibly unreachable)."""
    if anywhere:
        rpy = [draw(_num(-math.pi, math.pi)), draw(_num(-1.5, 1.5)), draw(_num(-math.pi, math.pi))]
    else:
        rpy = [draw(_num(*spec["roll"])), draw(_num(*spec["pitch"])),
               draw(_num(-math.pi, math.pi))]
    if draw(st.booleans()):
        return {"rpy": rpy}
    return {"quaternion": [float(x) for x in quat_from_rpy(rpy)]}


@st.composite
def valid_missions(draw, vehicle: str | None = None, stress: bool | None = None) -> tuple[str, dict]:
    """(vehicle name, mission data) of a valid 1–2 waypoint mission (plain YAML data).

    One mission in four (stress None: drawn) is a "stress" mission: possibly unreachable
    orientations, corridor boxes only just wider than the loader's minimum (the base with its
    rotors), a small tilt limit — valid input that may well be infeasible (the planner must then
    name why). The others are feasible by construction: reachable orientations a short hop apart,
    boxes 1.3 m around the path, limits a slow enough flight meets."""
    vehicle = vehicle or draw(st.sampled_from(sorted(VEHICLES)))
    spec = VEHICLES[vehicle]
    if stress is None:
        stress = draw(st.integers(0, 3)) == 0
    margin = draw(_num(0.6, MARGIN)) if stress else MARGIN

    def orientation():
        return draw(_orientation(spec, anywhere=stress and draw(st.integers(0, 2)) == 0))
    data: dict = {"name": draw(st.from_regex(r"[A-Za-z][A-Za-z0-9 _.-]{0,12}", fullmatch=True)),
                  "plant": str(ROOT / "plants" / f"{vehicle}.yaml")}
    if draw(st.booleans()):
        data["rate_hz"] = draw(st.one_of(st.sampled_from([10, 20, 25]), _num(8.0, 40.0, 1)))
    anchor = [draw(_num(-1.0, 1.0)), draw(_num(-1.0, 1.0)), draw(_num(1.2, 2.5))]
    if draw(st.integers(0, 3)) > 0:  # (a) base position, yaw, joints
        start: dict = {"base_position": anchor}
        if draw(st.booleans()):
            start["yaw"] = draw(_num(-math.pi, math.pi))
        if spec["joints"]:
            start["joints"] = [draw(st.sampled_from(j)) if len(j) == 3 else draw(_num(*j))
                               for j in spec["joints"]]
    else:  # (b) a start tool pose solved by IK
        start = {"tool": {"position": anchor, **orientation()}}
    data["start"] = start
    points = [anchor]
    waypoints = []
    for i in range(draw(st.integers(1, 2))):
        step = [draw(st.one_of(st.just(0.0), _num(-1.0, 1.0))) for _ in range(2)] + \
               [draw(st.one_of(st.just(0.0), _num(-0.4, 0.4)))]
        pos = [round(a + d, 3) for a, d in zip(points[-1], step)]
        wp: dict = {"name": f"wp{i}", "position": pos}
        if i and draw(st.integers(0, 4)) == 0:  # the same pose twice: a zero-length segment
            wp["position"] = list(points[-1])
            wp.update({k: v for k, v in waypoints[-1].items() if k in ("rpy", "quaternion")})
        else:
            wp.update(orientation())
        if draw(st.booleans()):
            wp["hold_s"] = draw(st.one_of(st.just(0.0), _num(0.0, 1.5, 2)))
        if vehicle == "am3dof_gripper" and draw(st.booleans()):
            wp["gripper"] = draw(st.sampled_from(["open", "closed"]))
        kind = draw(st.sampled_from(["none", "none", "box", "sequence"]))
        if kind == "box":
            wp["corridor"] = _box([points[-1], wp["position"]], margin)
        elif kind == "sequence":  # an L-shaped pair of boxes through a corner point
            a, b = points[-1], wp["position"]
            corner = [b[0], a[1], a[2]]
            wp["corridor"] = [_box([a, corner], margin), _box([corner, b], margin)]
        points.append(wp["position"])
        waypoints.append(wp)
    data["waypoints"] = waypoints
    limits: dict = {}
    if draw(st.booleans()):
        limits["corridor"] = _box(points, margin)
    if draw(st.booleans()):
        limits["tilt"] = draw(_num(0.05, 0.2) if stress else _num(0.2, 0.8))
    if draw(st.booleans()):
        limits["base_velocity"] = draw(st.one_of(_num(0.4, 2.0), st.lists(_num(0.4, 2.0),
                                                                          min_size=3, max_size=3)))
    if draw(st.booleans()):
        limits["body_rate"] = draw(st.one_of(_num(0.8, 3.0), st.lists(_num(0.8, 3.0),
                                                                      min_size=3, max_size=3)))
    if limits:
        data["limits"] = limits
    if draw(st.booleans()):
        order = draw(st.integers(9, 11))
        planner = {"mode": draw(st.sampled_from(["optimal", "presolve"])), "order": order,
                   "hover_derivatives": draw(st.integers(4, (order - 1) // 2))}
        if draw(st.booleans()):
            planner["weights"] = {"position": draw(_num(0.2, 2.0)), "yaw": draw(_num(0.05, 1.0)),
                                  "joints": draw(_num(0.1, 2.0))}
        data["planner"] = planner
    return vehicle, data


def _dump(data) -> str:
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True)


def _load(data):
    return parse_missions(parse_yaml(_dump(data), FILE))


def _finite(obj, where: str) -> None:
    for name, v in vars(obj).items():
        if isinstance(v, np.ndarray) and v.dtype.kind == "f":
            assert np.all(np.isfinite(v)), f"{where}.{name} has NaN/inf"


# ---------------------------------------------------------------------------------- valid

@pytest.mark.parametrize("vehicle", sorted(VEHICLES))
@settings(PROFILE)
@given(st.data())
def test_random_valid_missions_plan_or_name_the_binding_constraint(vehicle, drawing):
    """A mission feasible by construction must plan (a planner that wrongly rejected it would
    pass a weaker property); a stress mission plans or names a constraint that no slower flight
    can meet: never a rate limit (velocities, body rates and tilt vanish as T grows; T_MAX =
    600 s is far slower than any limit drawn here)."""
    stress = drawing.draw(st.integers(0, 3), label="stress") == 0
    _, data = drawing.draw(valid_missions(vehicle, stress), label="mission")
    (m,) = _load(data)  # a valid mission: loading must not raise
    res = plan_mission(m, toppra=False)  # must not raise either: infeasibility is a status
    names = [w.name for w in m.waypoints]
    if res.status == "ok":
        event("ok")
        assert res.error is None and res.plan is not None
        for s in res.segments:
            assert s.T >= 0 and math.isfinite(s.T) and s.hold_s >= 0
            assert s.T <= s.T_presolve + 1e-9, s.name  # never longer than the presolve
            assert s.end.position_error_m < 1e-6 and s.end.orientation_error_rad < 1e-5, s.name
            if s.evaluation is not None:
                bad = {n: g for n, g in s.evaluation.margins.items() if not g.value >= -TOL}
                assert not bad, f"{s.name}: violated margins {bad}"
        vm = VehicleModel(m.vehicle)
        for s in res.segments:  # independently: every dense sample, not only the refined ones
            if s.path is not None:
                # the numpy reference: independent of the compiled map the search used
                # (the corridor box of each piece: an optimal path has more pieces than boxes)
                sc = SegmentConstraints(vm, m.limits, s.piece_boxes or None, backend="numpy")
                dense = np.union1d(control_samples(s.T, m.rate_hz, DENSE),
                                   np.linspace(0.0, 1.0, MIN_DENSE_SAMPLES))
                full = sc.evaluate(s.path, s.T, dense)
                assert full.feasible, f"{s.name}: dense samples violate {full.violations()}"
        plan = res.plan
        assert np.all(np.isfinite(plan.t)) and np.all(np.diff(plan.t) > 0)
        _finite(plan.kin, "kin")
        _finite(plan.inp, "inp")
        for arr in (plan.base_jerk, plan.tool_position, plan.tool_quat):
            assert np.all(np.isfinite(arr))
        total = sum(s.T + s.hold_s for s in res.segments)
        assert plan.t[-1] == pytest.approx(total, abs=1.0 / m.rate_hz + 1e-9)
    else:
        err = res.error
        event(f"infeasible ({err.constraint})")
        assert stress, f"a feasible mission was rejected: {err}"
        assert res.status == "infeasible" and isinstance(err, InfeasibleError)
        assert err.constraint in ALLOWED_CONSTRAINTS, str(err)
        assert err.constraint not in RATE_LIMITS, str(err)
        assert err.detail.strip(), str(err)
        assert err.waypoint in names or err.waypoint == "start" or \
            err.waypoint.split("/gripper_")[0] in names, str(err)


# ---------------------------------------------------------------------------------- invalid

_BAD_FLOAT = st.sampled_from([float("nan"), float("inf"), float("-inf")])
_WRONG_TYPE = st.one_of(st.text(min_size=1, max_size=6), st.booleans(), st.none(),
                        st.dictionaries(st.sampled_from(["a", "b"]), st.integers(), max_size=2))
_LIST = st.lists(_num(0.1, 2.0), max_size=5)


def _positive():
    return st.one_of(_BAD_FLOAT, st.floats(max_value=0, allow_nan=False), _WRONG_TYPE,
                     _LIST.filter(lambda v: len(v) != 3))


def _bad_vec(n: int):
    """A list that is not n finite numbers, or not a list at all."""
    bad_item = st.one_of(_BAD_FLOAT, st.text(max_size=3), st.booleans(), st.none())
    return st.one_of(
        st.lists(_num(-3.0, 3.0), max_size=n + 2).filter(lambda v: len(v) != n),
        st.tuples(st.lists(_num(-3.0, 3.0), min_size=n, max_size=n), st.integers(0, n - 1),
                  bad_item).map(lambda t: [t[2] if i == t[1] else x for i, x in enumerate(t[0])]),
        st.one_of(_num(-3.0, 3.0), st.text(max_size=4), st.booleans(), st.none()))


def _bad_quat():
    return st.one_of(_bad_vec(4), st.just([0.0, 0.0, 0.0, 0.0]),
                     st.lists(_num(-2.0, 2.0), min_size=4, max_size=4).filter(
                         lambda q: abs(math.sqrt(sum(x * x for x in q)) - 1) > 1e-3))


def _typo(key: str):
    """One-character edits of `key` (deletion, transposition, substitution)."""
    n = len(key)
    return st.one_of(
        st.integers(0, n - 1).map(lambda i: key[:i] + key[i + 1:]),
        st.integers(0, max(n - 2, 0)).map(lambda i: key[:i] + key[i + 1:i + 2] + key[i:i + 1]
                                          + key[i + 2:]),
        st.tuples(st.integers(0, n - 1), st.sampled_from("aeioux")).map(
            lambda t: key[:t[0]] + t[1] + key[t[0] + 1:]))


def _allowed_keys():
    from amplan.mission import loader as L
    return {"": L.MISSION_KEYS, "start": L.START_KEYS, "limits": L.LIMIT_KEYS,
            "planner": L.PLANNER_KEYS, "weights": L.WEIGHT_KEYS, "verify": L.VERIFY_KEYS,
            "waypoint": L.WAYPOINT_KEYS, "tool": ["position", "rpy", "quaternion"],
            "box": ["lo", "hi"]}


def _get(data, path):
    for p in path:
        data = data[p]
    return data


def _set(data, path, value) -> None:
    for p in path[:-1]:
        if isinstance(p, str) and p not in data:
            data[p] = {}
        data = data[p]
    data[path[-1]] = value


def _fmt(path) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


@st.composite
def invalid_edits(draw, vehicle: str | None = None):
    """(vehicle, data, edited path, description, text expected in the problem or None)."""
    vehicle, data = draw(valid_missions(vehicle))
    data = copy.deepcopy(data)
    spec = VEHICLES[vehicle]
    keys = _allowed_keys()
    wps = data["waypoints"]
    start = data["start"]
    edits = []  # (weight-free) candidate edits: (path, kind)
    for path in [("rate_hz",), ("limits", "base_velocity"), ("limits", "body_rate"),
                 ("planner", "weights", "yaw"), ("planner", "weights", "position"),
                 ("verify", "tool_rms_m"), ("verify", "base_max_m"),
                 ("verify", "final_tool_error_m")]:
        edits.append((path, "positive"))
    edits += [(("limits", "tilt"), "tilt"), (("rate_hz",), "rate_high"),
              (("planner", "mode"), "choice"), (("verify", "feedforward"), "choice"),
              (("planner", "order"), "order"), (("planner", "hover_derivatives"), "hover"),
              (("verify",), "rms_above_max"), (("name",), "mission_name"), (("plant",), "plant"),
              (("waypoints",), "waypoints"), (("limits", "corridor"), "box_value"),
              (("limits", "corridor"), "box_narrow")]
    for key in ("name", "plant", "start", "waypoints"):
        edits.append(((key,), "delete"))
    for where, mapping in [((), data), (("start",), start), (("limits",), data.get("limits")),
                           (("planner",), data.get("planner")), (("waypoints", 0), wps[0])]:
        if mapping is not None:
            edits.append((where, "typo"))
    if "base_position" in start:
        edits += [(("start", "base_position"), "vec3"), (("start", "yaw"), "number"),
                  (("start", "tool"), "both_forms"), (("start", "base_position"), "delete")]
        if spec["joints"]:
            edits += [(("start", "joints"), "joints_length"), (("start", "joints"), "joint_limit"),
                      (("start", "joints"), "delete"), (("planner", "weights", "joints"),
                                                        "weights_length")]
        else:
            edits.append((("start", "joints"), "joints_k0"))
        if "corridor" in data.get("limits", {}):
            edits.append((("start", "base_position"), "outside_corridor"))
    else:
        tp = ("start", "tool", "position")
        edits += [(tp, "vec3"), (tp, "delete"), (("start", "tool"), "typo")]
        orient = "rpy" if "rpy" in start["tool"] else "quaternion"
        edits.append((("start", "tool", orient), "vec3" if orient == "rpy" else "quat"))
    for i, wp in enumerate(wps):
        w = ("waypoints", i)
        edits += [(w + ("position",), "vec3"), (w + ("hold_s",), "nonneg"),
                  (w + ("name",), "wp_name"), (w + ("position",), "delete"),
                  (w + ("name",), "delete"), (w + ("orientation",), "delete_orientation"),
                  (w + ("quaternion",), "both_orientations"), (w + ("corridor",), "box_value"),
                  (w + ("gripper",), "gripper")]
        edits.append((w + ("rpy",), "vec3") if "rpy" in wp else (w + ("quaternion",), "quat"))
        if "rpy" in wp:
            edits.append((w + ("quaternion",), "quat_replaces_rpy"))
        if isinstance(wp.get("corridor"), dict):
            edits += [(w + ("corridor",), "box_reversed"), (w + ("corridor", "hi"), "vec3")]
        if isinstance(wp.get("corridor"), list):
            edits += [(w + ("corridor", 1), "box_gap"), (w + ("corridor", 0), "box_reversed")]
        if i:
            edits.append((w + ("name",), "duplicate_name"))
    if "corridor" in data.get("limits", {}):
        edits += [(("limits", "corridor"), "box_reversed"), (("limits", "corridor", "lo"), "vec3"),
                  (("limits", "corridor", "hi"), "delete")]
    kind = draw(st.sampled_from(sorted({k for _, k in edits})))  # kinds equally likely
    path = draw(st.sampled_from([p for p, k in edits if k == kind]))
    want, expect = path, None
    if kind == "positive":
        value = draw(_positive())
    elif kind == "nonneg":
        value = draw(st.one_of(_BAD_FLOAT, st.floats(max_value=-1e-6, allow_nan=False),
                               _WRONG_TYPE, _LIST))
    elif kind == "tilt":
        value = draw(st.one_of(_positive(), st.floats(min_value=math.pi / 2, max_value=100)))
        expect = "finite" if isinstance(value, float) and not math.isfinite(value) else None
    elif kind == "rate_high":
        value = draw(st.floats(min_value=1000.001, max_value=1e9))
        expect = "(0, 1000] Hz"
    elif kind == "number":
        value = draw(st.one_of(_BAD_FLOAT, _WRONG_TYPE, _LIST))
    elif kind == "vec3":
        value = draw(_bad_vec(3))
    elif kind == "quat":
        value = draw(_bad_quat())
    elif kind == "quat_replaces_rpy":
        del _get(data, path[:-1])["rpy"]
        value = draw(_bad_quat())
    elif kind == "choice":
        options = ["optimal", "presolve"] if path[-1] == "mode" else ["none", "velocity", "full"]
        word = draw(st.sampled_from(options))
        value = draw(st.one_of(_typo(word).filter(lambda s: s not in options),
                               st.text(max_size=8).filter(lambda s: s not in options),
                               st.integers(), st.none(), st.booleans()))
    elif kind == "order":
        value = draw(st.one_of(st.integers(max_value=8), st.integers(min_value=21),
                               _num(9.1, 19.9).filter(lambda x: x != int(x)), _WRONG_TYPE))
    elif kind == "hover":
        value = draw(st.one_of(st.integers(max_value=3), st.integers(min_value=10), _WRONG_TYPE,
                               st.just(5)))
        if value == 5:  # ≤ (order − 1)/2 fails for order < 11
            data.setdefault("planner", {})["order"] = draw(st.integers(9, 10))
            expect = "(order − 1)/2"
    elif kind == "rms_above_max":
        mx = draw(_num(0.02, 0.3))
        value = {"tool_max_m": mx, "tool_rms_m": round(mx * 1.5 + 0.001, 4)}
        want, expect = ("verify", "tool_rms_m"), "≤ tool_max_m"
    elif kind == "mission_name":
        value = draw(st.one_of(st.sampled_from(["", "  ", "...", ".", "x" * 201]), st.integers(),
                               st.none(), st.booleans()))
    elif kind == "plant":
        value = draw(st.one_of(st.integers(), st.sampled_from(["", str(ROOT / "plants" / "no.yaml"),
                                                                str(ROOT / "plants")])))
    elif kind == "waypoints":
        value = draw(st.one_of(st.just([]), _WRONG_TYPE, st.lists(st.integers(), min_size=1,
                                                                   max_size=2)))
    elif kind == "box_value":
        value = draw(st.one_of(st.text(min_size=1, max_size=6), st.booleans(), st.integers(),
                               st.just({"lo": [0, 0, 0]}),
                               st.just({"lo": [0, 0, 0], "hi": [5, 5, 5], "mid": 1}),
                               st.just([])))
    elif kind == "box_narrow":
        b = data.get("limits", {}).get("corridor") or _box([start.get("base_position") or
                                                             start["tool"]["position"]])
        axis = draw(st.integers(0, 2))
        lo = list(b["lo"])
        hi = list(b["hi"])
        hi[axis] = round(lo[axis] + draw(_num(0.05, 0.95)) * float(clearance(vehicle)[2][axis]), 3)
        value, expect = {"lo": lo, "hi": hi}, "must fit at hover"
    elif kind == "box_reversed":
        b = _get(data, path)
        value = {"lo": b["hi"], "hi": b["lo"]}
        want, expect = path + ("hi",), "lo < hi"
    elif kind == "box_gap":
        a, b = _get(data, path[:-1] + (0,)), _get(data, path)
        axis = draw(st.integers(0, 2))
        gap = draw(_num(0.1, 1.0))
        lo, hi = list(b["lo"]), list(b["hi"])
        width = hi[axis] - lo[axis]
        lo[axis] = round(a["hi"][axis] + gap, 3)
        hi[axis] = round(lo[axis] + width, 3)
        value = {"lo": lo, "hi": hi}
    elif kind == "delete":
        del _get(data, path[:-1])[path[-1]]
        value = None
        expect = "required"
    elif kind == "delete_orientation":
        wp = _get(data, path[:-1])
        wp.pop("rpy", None)
        wp.pop("quaternion", None)
        value, want, expect = None, path[:-1] + ("rpy",), "orientation"
    elif kind == "both_orientations":
        wp = _get(data, path[:-1])
        wp["rpy"], wp["quaternion"] = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]
        value, expect = None, "exactly one"
    elif kind == "both_forms":
        value = {"position": [0.0, 0.0, 1.0], "rpy": [0.0, 0.0, 0.0]}
        want, expect = ("start", "base_position"), "not both"
    elif kind == "joints_length":
        k = len(spec["joints"])
        value = draw(st.lists(_num(-0.1, 0.1), max_size=k + 2).filter(lambda v: len(v) != k))
        expect = f"{k} joint"
    elif kind == "joint_limit":
        i = draw(st.integers(0, len(spec["joints"]) - 1))
        lo, hi = spec["limits"][i]
        excess = draw(st.one_of(_num(1e-3, 5.0), st.just(1e-6)))
        value = list(start["joints"])
        value[i] = lo - excess if draw(st.booleans()) else hi + excess
        want, expect = ("start", "joints", i), "within its limits"
    elif kind == "joints_k0":
        value = draw(st.lists(_num(-0.1, 0.1), min_size=1, max_size=3))
    elif kind == "weights_length":
        k = len(spec["joints"])
        value = draw(st.lists(_num(0.1, 1.0), min_size=1, max_size=k + 2).filter(
            lambda v: len(v) != k))
    elif kind == "outside_corridor":
        c = data["limits"]["corridor"]
        axis = draw(st.integers(0, 2))
        value = list(start["base_position"])
        value[axis] = round(c["hi"][axis] + draw(_num(-float(clearance(vehicle)[1][axis]) + 0.01, 2.0)),
                            3)
        expect = "mission corridor"
    elif kind == "wp_name":
        value = draw(st.one_of(st.sampled_from(["", "   "]), st.integers(), st.none(),
                               st.booleans(), st.lists(st.integers(), max_size=2)))
    elif kind == "duplicate_name":
        value, expect = wps[0]["name"], "unique waypoint names"
    elif kind == "gripper":
        if vehicle == "am3dof_gripper":
            value = draw(st.one_of(_typo("closed").filter(lambda s: s not in ("open", "closed")),
                                   st.integers(), st.none(), st.booleans()))
        else:
            value, expect = draw(st.sampled_from(["open", "closed"])), "no gripper"
    elif kind == "typo":
        mapping = _get(data, path)
        level = ("waypoint" if path[:1] == ("waypoints",) else
                 "tool" if path[-1:] == ("tool",) else (path[-1] if path else ""))
        orig = draw(st.sampled_from(sorted(mapping)))
        key = draw(_typo(orig).filter(lambda s: s and s not in keys[level]))
        mapping[key] = mapping.pop(orig)
        # difflib's 0.6 cutoff: one edit of a key of ≥ 3 characters always gets a hint
        value, want = None, path + (key,)
        expect = "did you mean" if len(orig) >= 3 else "unknown key"
    else:  # pragma: no cover - a kind without a value strategy is a bug of this test
        raise AssertionError(kind)
    if kind not in ("delete", "delete_orientation", "both_orientations", "typo"):
        if kind == "quat_replaces_rpy":
            _set(data, path, value)
        elif kind == "rms_above_max":
            data["verify"] = value
        else:
            _set(data, path, value)
    if isinstance(value, float) and not math.isfinite(value) and expect is None:
        expect = "finite"
    return vehicle, data, want, f"{kind} {_fmt(path)} = {value!r}", expect


@pytest.mark.parametrize("vehicle", sorted(VEHICLES))
@settings(PROFILE)
@given(st.data())
def test_random_invalid_edit_of_a_random_mission_names_its_field(vehicle, drawing):
    _, data, path, what, expect = drawing.draw(invalid_edits(vehicle), label="edit")
    text = _dump(data)
    event(f"{what.split()[0]}")
    with pytest.raises(MissionError) as ei:
        parse_missions(parse_yaml(text, FILE))
    err = ei.value
    want = _fmt(path)
    hits = [p for p in err.problems
            if p.field == want or p.field.startswith(want + ".") or p.field.startswith(want + "[")]
    assert hits, f"{vehicle}: edit {what}: no problem on {want}; got\n{err}"
    if expect is not None:
        assert any(expect in p.expected + " " + p.found for p in hits), \
            f"{vehicle}: edit {what}: {expect!r} not in\n" + "\n".join(map(str, hits))
    n_lines = text.count("\n") + 1
    plant_file = data.get("plant") if isinstance(data.get("plant"), str) else None
    for p in err.problems:
        assert p.line is None or 1 <= p.line, str(p)
        if p.file == FILE:
            assert p.line is not None and p.line <= n_lines, str(p)
        else:  # a problem of the vehicle file is reported with that file's own name
            assert plant_file is not None and p.file.endswith(".yaml"), str(p)
        line = f"{p.file}:{p.line}: " if p.line else f"{p.file}: "
        assert str(p).startswith(f"{line}{p.field or '(document)'}: expected "), str(p)
        assert ", found " in str(p) and "\n" not in str(p)


# ---------------------------------------------------------------------------------- untrusted text
# (issue 14) Names and numbers from files somebody sent: every generated name either passes the
# identifier alphabet or is refused naming its field, and the encoders that carry text into C,
# XML and the terminal are exact for any string.

ANY_TEXT = st.text(st.characters(blacklist_categories=("Cs",)), max_size=80)
NAME_FIELDS = {  # field path -> (line of am4dof_camera.yaml, template for the new value)
    "name": ("name: am4dof_camera\n", "name: {}\n"),
    "arm.joints[1].name": ("- name: elbow_pitch\n", "- name: {}\n"),
    "arm.joints[1].link.name": ("{name: forearm,", "{{name: {},"),
    "tool.name": ("  name: camera\n", "  name: {}\n"),
}
CAMERA_TEXT = (ROOT / "plants" / "am4dof_camera.yaml").read_text()


def _decode_c_literal(lit: str) -> bytes:
    """Bytes of a literal made of printable ASCII and 3-digit octal escapes (the encoder's
    output form), or an AssertionError when it holds anything else."""
    assert lit[0] == lit[-1] == '"'
    body, out, i = lit[1:-1], bytearray(), 0
    while i < len(body):
        ch = body[i]
        assert 0x20 <= ord(ch) < 0x7F and ch not in '"?', (lit, i)
        if ch == "\\":
            digits = body[i + 1:i + 4]
            assert len(digits) == 3 and all(d in "01234567" for d in digits), (lit, i)
            out.append(int(digits, 8))
            i += 4
        else:
            out.append(ord(ch))
            i += 1
    return bytes(out)


@settings(PROFILE)
@given(ANY_TEXT)
def test_text_encoders_are_exact_for_any_string(s):
    import xml.etree.ElementTree as ET

    from amplan.text import c_string_literal, printable, xml_text

    assert _decode_c_literal(c_string_literal(s)) == s.encode("utf-8")
    attr = xml_text(s)
    assert ET.fromstring(ET.tostring(ET.Element("a", {"v": attr}))).get("v") == attr
    assert len(attr) == len(s) and all(a == b or a == "\ufffd" for a, b in zip(attr, s))
    shown = printable(s)
    assert shown.isprintable() and (shown == s) == s.isprintable()


@settings(PROFILE)
@given(st.sampled_from(sorted(NAME_FIELDS)), ANY_TEXT)
def test_generated_names_are_identifiers_or_refused_naming_the_field(field, name):
    from amplan.errors import VehicleError
    from amplan.schema import IDENTIFIER
    from amplan.vehicle.loader import parse_vehicle

    old, template = NAME_FIELDS[field]
    value = yaml.safe_dump(name, default_style='"', width=10 ** 6).strip()
    text = CAMERA_TEXT.replace(old, template.format(value), 1)
    try:
        desc = parse_vehicle(parse_yaml(text.encode(), "v.yaml"))
    except VehicleError as e:
        fields = [p.field for p in e.problems]
        assert IDENTIFIER.fullmatch(name) is None or fields != [field], fields
        assert field in fields, [str(p) for p in e.problems]
        event("refused")
        return
    got = {"name": desc.name, "arm.joints[1].name": desc.joints[1].name,
           "arm.joints[1].link.name": desc.joints[1].link.name, "tool.name": desc.tool.name}
    assert got[field] == name and IDENTIFIER.fullmatch(name)
    event("accepted")


# ---------------------------------------------------------------------------------- URDF arms

_BROKEN = st.one_of(_num(-1.0, 1.0, 4).map(repr), st.sampled_from(
    ["0", "-0", "-1e-4", "nan", "inf", "-inf", "1e400", "abc", "", "1 2", "0x1"]))


@st.composite
def _urdf(draw) -> str:
    """A two-joint arm URDF: each number sane, or (one draw in 15, a middle value so that
    Hypothesis's preference for bounds does not favour it) drawn from broken values."""
    def num(sane):
        return draw(_BROKEN) if draw(st.integers(1, 15)) == 7 else draw(sane)

    pos = _num(4e-4, 6e-4, 6).map(repr)  # principal moments that satisfy the triangle rule
    zero = st.just("0")

    def inertia():
        vals = [num(pos) for _ in range(3)] + [num(zero) for _ in range(3)]
        return " ".join(f'{k}="{v}"' for k, v in zip(("ixx", "iyy", "izz", "ixy", "ixz", "iyz"),
                                                      vals))

    links = "".join(
        f'<link name="{n}"><inertial><origin xyz="0.1 0 0"/>'
        f'<mass value="{num(_num(0.05, 0.5, 3).map(repr))}"/><inertia {inertia()}/></inertial>'
        f'</link>' for n in ("r", "a", "b"))
    joints = ""
    axes = st.sampled_from(["0 1 0", "1 0 0", "0 0 1", "0.6 0 -0.8", "0 -2 0"])
    for n, (p, c) in zip(("j1", "j2"), (("r", "a"), ("a", "b"))):
        axis = draw(st.sampled_from(["0 0 0", "0 0 1e-12", "nan 0 1", "0 1"])) \
            if draw(st.integers(1, 15)) == 7 else draw(axes)
        lim = {"lower": num(st.just("-1")), "upper": num(st.just("1")),
               "velocity": num(st.just("2")), "effort": num(st.just("3"))}
        limit = " ".join(f'{k}="{v}"' for k, v in lim.items())
        joints += (f'<joint name="{n}" type="{draw(st.sampled_from(["revolute", "prismatic"]))}">'
                   f'<parent link="{p}"/><child link="{c}"/><origin xyz="0.1 0 0"/>'
                   f'<axis xyz="{axis}"/><limit {limit}/></joint>')
    return f'<?xml version="1.0"?><robot name="arm">{links}{joints}</robot>'


@settings(PROFILE)
@given(_urdf())
def test_malformed_urdf_arms_load_sound_or_are_refused_naming_the_file(tmp_path_factory, urdf):
    """Every URDF either gives an arm with finite unit axes, physical inertias and sound limits
    (and a finite hover: no NaN downstream), or a VehicleError whose every problem names the
    URDF file; nothing else (no traceback, no NaN)."""
    from amplan.errors import VehicleError
    from amplan.schema import inertia_problem
    from amplan.vehicle.loader import load_vehicle

    d = tmp_path_factory.mktemp("urdf")
    (d / "arm.urdf").write_text(urdf)
    (d / "v.yaml").write_text((ROOT / "plants" / "quad_boom.yaml").read_text().replace(
        "tool:\n", "arm:\n  urdf: arm.urdf\ntool:\n").replace("parent: base", "parent: j2"))
    try:
        desc = load_vehicle(d / "v.yaml")
    except VehicleError as e:
        assert e.problems and all(p.file == str(d / "arm.urdf") for p in e.problems), str(e)
        event("refused")
        return
    for j in desc.joints:
        assert np.isfinite(j.axis).all() and abs(np.linalg.norm(j.axis) - 1) < 1e-9
        assert j.lower < j.upper and j.velocity > 0 and j.effort > 0
        assert j.link.mass > 0 and inertia_problem(j.link.inertia) is None
    from amplan.dynamics.flatness import hover_inputs

    vm = VehicleModel(desc)
    h = hover_inputs(vm, np.clip(np.zeros(vm.k), vm.eta_lower, vm.eta_upper))
    assert np.isfinite(h.rotor_thrust).all() and np.isfinite(h.tau_eta).all()
    event("loaded")
