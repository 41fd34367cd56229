"""Shared helpers of the benchmarks: timing, the machine, generated vehicles and missions.

The machine may be shared with other work: every timing is a median of repeated runs, and every
comparison is a ratio of numbers measured in the same run (interleaved where possible).
"""
from __future__ import annotations

import math
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# the planner mode of the scaling, --jobs and memory benchmarks: the product default, or the
# presolve in a quick smoke run (run.py --quick), where the optimal mode's cost would dominate
MODE = {"value": "optimal"}
TASKS = sorted((ROOT / "tasks").glob("*.yaml"))
PLANTS = ROOT / "plants"


def median(xs) -> float | None:
    xs = [float(x) for x in xs if x is not None and math.isfinite(x)]
    return statistics.median(xs) if xs else None


def timed(f, *args, **kwargs):
    """(result, seconds) of one call."""
    t = time.perf_counter()
    out = f(*args, **kwargs)
    return out, time.perf_counter() - t


def machine() -> dict:
    """CPU model (lscpu), cores, load average, versions."""
    model = platform.processor() or ""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        for line in out.splitlines():
            if line.lower().startswith("model name"):
                model = line.split(":", 1)[1].strip()
    except OSError:
        pass
    import numpy
    import pinocchio
    import scipy

    return {"cpu": model, "cores": os.cpu_count(), "load_average": list(os.getloadavg()),
            "python": platform.python_version(), "numpy": numpy.__version__,
            "scipy": scipy.__version__, "pinocchio": pinocchio.__version__,
            "platform": platform.platform()}


def load(path):
    from amplan.mission import load_missions

    (m,) = load_missions(path)
    return m


def moving(res):
    return [s for s in res.segments if s.path is not None]


def with_order(mission, order: int, hover: int):
    """The mission with another polynomial order m and number of hover derivatives h."""
    from dataclasses import replace

    return replace(mission, planner=replace(mission.planner, order=order,
                                            hover_derivatives=hover))


def toppra_T(vm, mission, seg):
    """TOPPRA's time-optimal duration of a planned segment's path with the mission's limits
    (amplan.plan.toppra_bound.toppra_duration; None on failure): the reference of
    duration_over_toppra."""
    from amplan.plan.toppra_bound import toppra_duration

    return toppra_duration(vm, seg.path, mission.limits.tilt, limits=mission.limits)


def over_toppra(rows) -> dict:
    """duration_over_toppra statistics of rows (label, T, T_toppra): median and max of
    T / T_toppra over the segments TOPPRA solved, and the labels of those it did not."""
    ratios = [T / Tt for _, T, Tt in rows if Tt]
    return {"median": median(ratios), "max": max(ratios) if ratios else None,
            "segments": len(ratios), "toppra_failed": [lab for lab, _, Tt in rows if not Tt]}


# ------------------------------------------------------------------ generated vehicles

def synthetic_plant(k: int) -> str:
    """A quadrotor (am4dof_camera's base and rotors) with a k-joint revolute arm: joints
    alternate pitch (y) and roll (x) axes, 0.08 m links of 0.08 kg, the tool after the last."""
    joints = []
    for j in range(k):
        axis = [0, 1, 0] if j % 2 == 0 else [1, 0, 0]
        xyz = [0.05, 0.0, -0.08] if j == 0 else [0.08, 0.0, 0.0]
        joints.append(f"""
    - name: j{j}
      type: revolute
      axis: {axis}
      origin: {{xyz: {xyz}}}
      limits: {{lower: -1.2, upper: 1.2, velocity: 3.0, effort: 8.0}}
      link: {{mass: 0.08, com: [0.04, 0, 0], inertia: [2.0e-5, 6.0e-5, 6.0e-5]}}""")
    arm = ("arm:\n  joints:" + "".join(joints) + "\n") if k else ""
    parent = f"j{k - 1}" if k else "base"
    return f"""name: synth_k{k}
description: generated benchmark vehicle, {k}-joint arm
base: {{mass: 2.7, inertia: [0.030, 0.030, 0.052], com: [-0.02, 0.0, 0.0]}}
rotors: {{layout: x, count: 4, arm_length: 0.25, max_thrust: 18.0, moment_ratio: 0.016,
          time_constant: 0.03}}
body_torque_max: [1.5, 1.5, 0.15]
{arm}tool: {{name: camera, kind: camera, parent: {parent}, origin: {{xyz: [0.05, 0.0, 0.0]}}}}
d_am: [0.5, 0.5, 0.3]
"""


def _rpy(R: np.ndarray) -> list[float]:
    from scipy.spatial.transform import Rotation

    yaw, pitch, roll = Rotation.from_matrix(R).as_euler("ZYX")
    return [float(roll), float(pitch), float(yaw)]


def generated_mission(plant: Path, n_waypoints: int, name: str, order: int = 9,
                      hover: int = 4, seed: int = 0) -> str:
    """A mission for `plant` with n waypoints whose tool poses come from forward kinematics of
    hover configurations (base on a loop of radius 2 m, yaw and joints varying), so every one
    is reachable; one wide mission corridor."""
    from amplan.vehicle import VehicleModel, load_vehicle

    vm = VehicleModel(load_vehicle(plant))
    rng = np.random.default_rng(seed)
    lo, hi = vm.eta_lower, vm.eta_upper
    mid = np.clip(np.zeros(vm.k), lo, hi)
    wps = []
    for i in range(n_waypoints):
        th = 2 * math.pi * (i + 1) / max(n_waypoints, 4)
        base = np.array([2.0 * math.cos(th) - 2.0, 2.0 * math.sin(th),
                         1.6 + 0.2 * math.sin(3 * th)])
        psi = 0.5 * math.sin(2 * th)
        eta = np.clip(mid + 0.35 * (hi - lo) / 2 * rng.uniform(-1, 1, vm.k), lo, hi)
        R_bt, p_bt = vm.tool_in_body(eta)
        c, s = math.cos(psi), math.sin(psi)
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        pos = base + Rz @ p_bt
        wps.append(f"""  - name: wp{i + 1}
    position: {np.round(pos, 6).tolist()}
    rpy: {np.round(_rpy(Rz @ R_bt), 9).tolist()}
    hold_s: 0.5""")
    joints = f"\n  joints: {mid.tolist()}" if vm.k else ""
    return f"""name: {name}
plant: {plant}
rate_hz: 20
start:
  base_position: [0.0, 0.0, 1.6]
  yaw: 0.0{joints}
limits:
  corridor: {{lo: [-6.0, -4.0, 0.5], hi: [2.0, 4.0, 3.5]}}
planner:
  mode: {MODE["value"]}
  order: {order}
  hover_derivatives: {hover}
waypoints:
""" + "\n".join(wps) + "\n"


def shipped_copy(task: Path, name: str) -> str:
    """A shipped mission's text with an absolute plant path and another name."""
    text = task.read_text()
    out = []
    for line in text.splitlines():
        if line.startswith("plant:"):
            rel = line.split(":", 1)[1].strip()
            line = f"plant: {(task.parent / rel).resolve()}"
        elif line.startswith("name:"):
            line = f"name: {name}"
        out.append(line)
    return "\n".join(out) + "\n"


def run_python(code: str, timeout: float = 600.0) -> str:
    """Run code in a fresh interpreter of this environment; its stdout."""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=timeout, cwd=ROOT)
    if r.returncode != 0:
        raise RuntimeError(r.stderr[-2000:])
    return r.stdout
