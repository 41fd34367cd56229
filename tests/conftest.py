"""Shared test helpers: shipped vehicles, polynomial σ-jets, an independent forward kinematics."""
from __future__ import annotations

from functools import lru_cache
from math import factorial
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / "data"
PLANTS = sorted(p.stem for p in (ROOT / "plants").glob("*.yaml"))
G = 9.80665  # ARCHITECTURE.md, written here on purpose rather than imported


@lru_cache(maxsize=None)
def model(name: str):
    """VehicleModel of plants/<name>.yaml (or a path), cached: building Pinocchio models costs."""
    from amplan.vehicle import VehicleModel, load_vehicle

    path = Path(name) if name.endswith(".yaml") else ROOT / "plants" / f"{name}.yaml"
    return VehicleModel(load_vehicle(path))


def random_poly(rng: np.random.Generator, vm, degree: int = 7, scale: float = 2.0) -> np.ndarray:
    """Random coefficients (degree + 1, 4 + k), ascending powers; joints start mid-range.

    Coefficient j is drawn with spread scale/j!, so every derivative stays O(scale) on [0, 1]
    (far from free fall for scale ≲ 3).
    """
    c = rng.normal(size=(degree + 1, 4 + vm.k)) * scale
    c /= np.array([factorial(j) for j in range(degree + 1)])[:, None]
    c[0, 4:] = 0.5 * (vm.eta_lower + vm.eta_upper)
    return c


def poly_jets(coef: np.ndarray, t):
    """FlatJets of the polynomial σ(t) = Σ coef[j] t^j at times t (N,)."""
    from amplan.dynamics.flatness import FlatJets

    t = np.atleast_1d(np.asarray(t, dtype=float))
    out, c = [], np.asarray(coef, dtype=float)
    for _ in range(5):
        out.append(np.stack([np.polynomial.polynomial.polyval(t, c[:, i])
                             for i in range(c.shape[1])], axis=1))
        c = c[1:] * np.arange(1, c.shape[0])[:, None] if c.shape[0] > 1 else np.zeros_like(c)
    return FlatJets(t, *out)


def axis_rotation(axis, angle: float) -> np.ndarray:
    """Rodrigues: rotation by `angle` about the unit vector `axis`."""
    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def fk(desc, eta):
    """Forward kinematics in B from the description alone (no Pinocchio).

    Returns (frames, coms): frames[i] = (R, p) of joint i's frame after its motion, in B;
    coms[i] = position in B of link i's CoM.
    """
    R, p = np.eye(3), np.zeros(3)
    frames, coms = [], []
    for j, q in zip(desc.joints, eta):
        p = p + R @ j.origin_p
        R = R @ j.origin_R
        if j.kind == "revolute":
            R = R @ axis_rotation(j.axis, q)
        else:
            p = p + R @ (j.axis * q)
        frames.append((R, p))
        coms.append(p + R @ j.link.com)
    return frames, coms


def com_offset(desc, eta) -> np.ndarray:
    """c(η): the whole vehicle's CoM in B, from `fk`."""
    _, coms = fk(desc, eta)
    m = desc.base.mass * desc.base.com + sum(j.link.mass * x for j, x in zip(desc.joints, coms))
    return m / (desc.base.mass + sum(j.link.mass for j in desc.joints))


def tool_pose(desc, eta):
    """(R_bt, p_bt) of the tool frame, from `fk`."""
    frames, _ = fk(desc, eta)
    R, p = (np.eye(3), np.zeros(3)) if desc.tool.parent < 0 else frames[desc.tool.parent]
    return R @ desc.tool.origin_R, p + R @ desc.tool.origin_p


def solid_points(vm, eta, n: int = 1024):
    """Points on the surface of every solid of vm.geometry, in B, at one configuration η, from
    `fk` (not vdyn): a capsule as its two end spheres (n directions each: within ~2π/n of the
    exact extent, amplan's closed form), a disc as the rims of its two faces (4n points), a box
    as its 8 corners (exact). → list of (group index, points (M, 3))."""
    from amplan.vehicle.geometry import CAPSULE, DISC

    frames, _ = fk(vm.desc, eta)
    k = np.arange(n) + 0.5
    polar, azim = np.arccos(1 - 2 * k / n), np.pi * (1 + 5 ** 0.5) * k
    sphere = np.column_stack([np.cos(azim) * np.sin(polar), np.sin(azim) * np.sin(polar),
                              np.cos(polar)])               # a Fibonacci sphere
    a = np.linspace(0, 2 * np.pi, 4 * n, endpoint=False)
    out = []
    for sol in vm.geometry.solids:
        R, p = (np.eye(3), np.zeros(3)) if sol.frame < 0 else frames[sol.frame]
        if sol.kind == CAPSULE:
            pts = np.vstack([x + sol.r * sphere for x in (sol.a, sol.b)])
        elif sol.kind == DISC:
            nrm = sol.M[:, 0]
            u = np.cross(nrm, [1.0, 0, 0] if abs(nrm[0]) < 0.9 else [0, 1.0, 0])
            u /= np.linalg.norm(u)
            v = np.cross(nrm, u)
            rim = sol.r * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * v)
            pts = np.vstack([sol.a + rim + sol.t * nrm, sol.a + rim - sol.t * nrm])
        else:  # a box: its 8 corners (a box's extent along any direction is at a corner)
            corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * 3)).reshape(3, -1).T
            pts = sol.a + corners @ sol.M.T
        out.append((sol.group, p + pts @ R.T))
    return out


def vehicle_bounds(vm, R, p, eta, n: int = 1024):
    """Per solid group, (lo, hi) (G, 3) of the whole vehicle in E at base pose (R, p) and joints
    η, from `solid_points` (independent of amplan.vehicle.geometry's closed forms)."""
    G = len(vm.geometry.groups)
    lo, hi = np.full((G, 3), np.inf), np.full((G, 3), -np.inf)
    for g, pts in solid_points(vm, eta, n):
        w = p + pts @ np.asarray(R).T
        lo[g], hi[g] = np.minimum(lo[g], w.min(axis=0)), np.maximum(hi[g], w.max(axis=0))
    return lo, hi


# Hypothesis profiles of the property tests (tests/test_fuzz.py): "ci" (default, in `make test`:
# a few dozen examples per test, derandomized so CI runs are reproducible) and "fuzz"
# (`make fuzz`: ≥ 2,000 examples per test). Selected with AMPLAN_FUZZ_PROFILE.
WEAK_SHOULDER_ETA0 = [0.0, 0.6, -0.3, 0.0]
WEAK_SHOULDER_MISSION = """\
name: weak shoulder
plant: weak.yaml
rate_hz: 20
start:
  base_position: [0.0, 0.0, 1.5]
  yaw: 0.0
  joints: [0.0, 0.6, -0.3, 0.0]
waypoints:
  - name: reach
    position: [1.0, 0.0, 1.5]
    rpy: [0.0, 0.2, 0.0]
"""


def write_weak_shoulder_mission(tmp: Path) -> Path:
    """In tmp: weak.yaml, the am4dof_camera vehicle whose shoulder cannot even hold the arm at
    hover (effort 0.05 N·m), and weak_mission.yaml, a one-waypoint mission for it."""
    text = (ROOT / "plants" / "am4dof_camera.yaml").read_text()
    old = "limits: {lower: -1.6, upper: 1.6, velocity: 5.5, effort: 6.0}"
    assert text.count(old) == 1
    (tmp / "weak.yaml").write_text(text.replace(old, old.replace("effort: 6.0", "effort: 0.05")))
    path = tmp / "weak_mission.yaml"
    path.write_text(WEAK_SHOULDER_MISSION)
    return path


def short_move_mission(name: str, hold_s: float) -> str:
    """One short camera-arm move (the Case 3 vehicle) for the verify tests."""
    return f"""\
name: {name}
plant: {ROOT / 'plants/am4dof_camera.yaml'}
rate_hz: 20
start:
  base_position: [0.0, 0.0, 1.5]
  yaw: 0.0
  joints: [0.0, 0.6, -0.3, 0.0]
limits:
  base_velocity: 1.5
waypoints:
  - name: ahead
    position: [1.9, 0.5, 1.6]
    rpy: [0.0, 0.3, 0.4]
    hold_s: {hold_s}
"""


def plan_shipped(name: str):
    """tasks/<name>.yaml planned without TOPPRA: (mission, PlanResult, VehicleModel); ok."""
    from amplan.mission import load_missions
    from amplan.plan.planner import plan_mission
    from amplan.vehicle.model import VehicleModel

    m = load_missions(ROOT / "tasks" / f"{name}.yaml")[0]
    res = plan_mission(m, toppra=False)
    assert res.status == "ok", res.error
    return m, res, VehicleModel(m.vehicle)


def plan_to_mcap(folder: Path, key: str, text: str, options=None):
    """Mission text → folder/<key>.yaml, planned (no TOPPRA) and written to folder/<key>.mcap
    (export options: the mission's unless given): (mission, mcap path)."""
    from amplan.export import write_mcap
    from amplan.mission import load_missions
    from amplan.plan.planner import plan_mission
    from amplan.vehicle.model import VehicleModel

    (folder / f"{key}.yaml").write_text(text)
    m = load_missions(folder / f"{key}.yaml")[0]
    res = plan_mission(m, toppra=False)
    assert res.status == "ok", res.error
    return m, write_mcap(res.plan, VehicleModel(m.vehicle), folder / f"{key}.mcap", mission=m,
                         options=options)


def _register_fuzz_profiles() -> str:
    import os

    from hypothesis import HealthCheck, settings

    quiet = [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much]
    settings.register_profile("ci", max_examples=30, deadline=None, derandomize=True,
                              suppress_health_check=quiet)
    settings.register_profile("fuzz", max_examples=2000, deadline=None,
                              suppress_health_check=quiet)
    return os.environ.get("AMPLAN_FUZZ_PROFILE", "ci")


FUZZ_PROFILE = _register_fuzz_profiles()
