"""summary.json (contract `amplan.summary/1`) and the per-segment console table."""
from __future__ import annotations

import json
import math

from ..plan.constraints import NAMES
from ..plan.planner import PlanResult

SCHEMA = "amplan.summary/1"


def _num(x: float | None, nd: int = 6):
    if x is None:
        return None
    x = float(x)
    if not math.isfinite(x):
        return None  # JSON has no inf: a constraint that cannot bind (e.g. no corridor)
    return round(x, nd)


def summary_dict(res: PlanResult, plan_sha256: str | None = None) -> dict:
    """summary.json's content; plan_sha256: the digest of the plan.mcap it belongs to (None:
    no plan.mcap, e.g. an infeasible mission)."""
    segs = []
    for s in res.segments:
        ev = s.evaluation
        margins = {n: (_num(ev.margins[n].value) if ev is not None and n in ev.margins else None)
                   for n in NAMES}
        segs.append({
            "name": s.name, "duration_s": _num(s.T, 3), "presolve_duration_s": _num(s.T_presolve, 3),
            "toppra_duration_s": _num(s.T_toppra, 4), "hold_s": _num(s.hold_s, 3),
            "binding_constraint": s.binding,
            "binding_detail": (ev.margins[s.binding].detail if ev is not None and s.binding in ev.margins
                               else getattr(s, "binding_detail", "")),
            "margins": margins,
            "tool_error": {"position_m": _num(s.end.position_error_m, 9),
                           "orientation_rad": _num(s.end.orientation_error_rad, 9)},
            "gripper": s.gripper,
            **_pieces(res, s),
            "timing_ms": {k: _num(v, 3) for k, v in s.timing_ms.items()},
        })
    move = sum(s.T for s in res.segments)
    out = {
        "schema": SCHEMA, "mission": res.mission.name, "status": res.status, "mode": res.mode,
        "planner": getattr(res, "planner", "flatness"),
        "vehicle": res.mission.vehicle.name,
        "total_duration_s": _num(move + sum(s.hold_s for s in res.segments), 3),
        "move_duration_s": _num(move, 3),
        "segments": segs,
        "lemma2": _lemma2(res),
    }
    out["plan_sha256"] = plan_sha256
    if res.error is not None:
        out["infeasible"] = {"waypoint": res.error.waypoint, "constraint": res.error.constraint,
                             "detail": res.error.detail}
    return out


def _pieces(res: PlanResult, s) -> dict:
    """The flown path's pieces, the objective's terms and what the optimizer did (issue 13)."""
    w = res.mission.planner.objective.kinetic_energy
    energy = float(getattr(s, "energy", 0.0) or 0.0)
    opt = getattr(s, "optimizer", None)
    durations = getattr(s, "piece_durations", ())
    return {
        "pieces": int(getattr(s, "pieces", 0)),
        "piece_durations_s": [_num(d, 6) for d in durations],
        "objective": {"time_s": _num(s.T, 6), "kinetic_energy": _num(energy, 6),
                      "kinetic_energy_weight": _num(w, 9), "value": _num(s.T + w * energy, 6)},
        "optimizer": None if opt is None else {
            "name": opt.name, "status": opt.status, "iterations": opt.iterations,
            "evaluations": opt.evaluations, "proposed_duration_s": _num(opt.proposed_T, 6),
            "improvement_over_presolve": _num(opt.improvement, 6)},
    }


def _lemma2(res: PlanResult) -> dict:
    """The presolve's thrust interval: Lemma 2's, and whether it holds hover (plan.lemma2)."""
    from ..plan.lemma2 import presolve_thrust
    from ..vehicle.model import VehicleModel

    return presolve_thrust(VehicleModel(res.mission.vehicle)).summary()


def summary_json(res: PlanResult, plan_sha256: str | None = None) -> str:
    return json.dumps(summary_dict(res, plan_sha256), indent=2, sort_keys=False) + "\n"


def table(res: PlanResult) -> str:
    """Short per-segment table for the console."""
    rows = [f"{'segment':26s} {'T [s]':>7s} {'presolve':>8s} {'TOPPRA':>7s}  {'binding':24s} "
            f"{'margin':>7s} {'ms':>7s}"]
    for s in res.segments:
        ev = s.evaluation
        mg = ev.margins[s.binding].value if ev is not None else float("nan")
        tp = f"{s.T_toppra:7.3f}" if s.T_toppra is not None else "      -"
        bind = s.binding + (f" ({ev.margins[s.binding].detail})" if ev is not None else "")
        rows.append(f"{s.name[:26]:26s} {s.T:7.3f} {s.T_presolve:8.3f} {tp}  {bind[:24]:24s} "
                    f"{mg:7.3f} {s.timing_ms['total']:7.1f}")
    return "\n".join(rows)
