"""Reproduce the paper's Fig. 4 finding: flatness plans with feedforward track better.

`amplan feedforward-study MISSION -o outputs/compare` plans one mission with the flatness planner
and with the Ruckig waypoint baseline, flies each through `amplan verify` and writes
`compare.json` (schema `amplan.compare/1`) and `tracking.png` (base and tool error x, z, norm).

Runs: flatness with feedforward none / velocity / full; the waypoint baseline at its own
(time-optimal kinematic) durations; the baseline retimed to the flatness plan's segment
durations (the fair comparison), or to its own minimum where the flatness plan is faster than
the baseline can fly (its kinematic limits are more conservative than Table I). A kinematic plan carries no feedforward, so its runs use the
position + velocity setpoints it has ("velocity").
"""
from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..atomic import atomic_path, write_text

log = logging.getLogger(__name__)
SCHEMA = "amplan.compare/1"


@dataclass(frozen=True)
class Run:
    planner: str
    feedforward: str
    label: str
    retimed: bool = False


RUNS = (Run("flatness", "full", "flatness, full FF"),
        Run("flatness", "velocity", "flatness, velocity FF"),
        Run("flatness", "none", "flatness, no FF"),
        Run("waypoint", "velocity", "waypoint (Ruckig)"),
        Run("waypoint", "velocity", "waypoint retimed to flatness", retimed=True))


def run_study(mission_path: str | Path, out_dir: str | Path, mission_name: str | None = None) -> dict:
    from ..plan.waypoint_baseline import plan_waypoint_mission
    from ..errors import InfeasibleError
    from ..export import write_mcap
    from ..mission import load_missions
    from ..plan.planner import plan_mission
    from ..vehicle.model import VehicleModel
    from .run import run_verify

    missions = load_missions(mission_path)
    m = next((x for x in missions if mission_name in (None, x.name)), None)
    if m is None:
        raise InfeasibleError(mission_name or "", "mission", f"no mission named {mission_name!r}")
    out = Path(out_dir)
    vm = VehicleModel(m.vehicle)
    flat = plan_mission(m)
    if flat.status != "ok":
        raise flat.error
    plans = {"flatness": flat}
    wp = plan_waypoint_mission(m)
    if wp.status != "ok":
        raise wp.error
    plans["waypoint"] = wp
    wp_re = plan_waypoint_mission(m, durations=[max(s.T, w.T)
                                                for s, w in zip(flat.segments, wp.segments)])
    if wp_re.status != "ok":
        raise wp_re.error
    plans["waypoint_retimed"] = wp_re
    files = {}
    for key, res in plans.items():
        files[key] = write_mcap(res.plan, vm, out / key / "plan.mcap", mission=m)
    runs, tracks = [], []
    for r in RUNS:
        key = "waypoint_retimed" if r.retimed else r.planner
        o = run_verify(files[key], out / key / f"verify_{r.feedforward}.json", mission=m,
                       feedforward=r.feedforward)
        rep = o.report
        runs.append({"planner": r.planner, "feedforward": r.feedforward, "label": r.label,
                     "retimed_to_flatness": r.retimed,
                     "segments_at_own_minimum": (sum(f.T < w.T for f, w in zip(
                         flat.segments, wp.segments)) if r.retimed else 0),
                     "duration_s": round(float(sum(s.T for s in plans[key].segments)), 3),
                     "tool_rms_m": rep["tool_rms_m"], "tool_max_m": rep["tool_max_m"],
                     "base_rms_m": rep["base_rms_m"], "base_max_m": rep["base_max_m"],
                     "final_tool_error_m": rep["final_tool_error_m"], "passed": rep["passed"]})
        tracks.append((r.label, o.tracking))
    result = {"schema": SCHEMA, "mission": m.name, "vehicle": m.vehicle.name, "runs": runs}
    write_text(out / "compare.json", json.dumps(result, indent=2) + "\n")
    _plot(out / "tracking.png", m.name, tracks)
    return result


def _plot(path: Path, name: str, tracks) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 7), dpi=110)
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 3, sharex=True)
    for label, tr in tracks:
        for row, err in enumerate((tr.base_error, tr.tool_error)):
            for col, (vals, what) in enumerate(((err[:, 0], "x"), (err[:, 2], "z"),
                                               (np.linalg.norm(err, axis=1), "‖·‖"))):
                axes[row, col].plot(tr.t, vals * 1e3, label=label, lw=1)
                axes[row, col].set_title(f"{'base' if row == 0 else 'tool'} error {what}")
                axes[row, col].set_ylabel("mm")
                axes[row, col].grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"{name}: tracking error in co-simulation (cf. Wei et al. Fig. 4)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", metadata={"Software": None})


def table(result: dict) -> str:
    rows = [f"{'run':32s} {'T [s]':>7s} {'tool rms':>9s} {'tool max':>9s} {'base rms':>9s} "
            f"{'base max':>9s}  (mm)"]
    for r in result["runs"]:
        rows.append(f"{r['label']:32s} {r['duration_s']:7.2f} {r['tool_rms_m'] * 1e3:9.1f} "
                    f"{r['tool_max_m'] * 1e3:9.1f} {r['base_rms_m'] * 1e3:9.1f} {r['base_max_m'] * 1e3:9.1f}")
    return "\n".join(rows)
