"""Planning time per segment against TOPPRA on the same paths, and durations against TOPPRA's
lower bound, over the shipped missions (tasks/*.yaml), both modes.

Per repeat and mission: plan_mission in optimal and in presolve mode (no TOPPRA inside), then
amplan.plan.toppra_bound.toppra_duration on each optimal-mode segment path with the mission's limits
(thrust, tilt, joint-velocity, yaw-rate and base-velocity relaxations: see its docstring) and,
for reference, without them (the planner's cross-check: thrust, tilt, joint velocities), timed
in the same loop. Planning time per segment = timing_ms["total"] = IK + spatial +
temporal (the temporal stage includes the optimizer, its certificate and the 10× dense
re-checks). `optimal_over_presolve`: per segment the optimal duration over the presolve one
(issue 13: median ≤ 0.55).

    .venv/bin/python benchmarks/bench_planning.py [--repeats N]

`numpy_reference` runs the same in a subprocess with the numpy flatness map (the reference the
compiled one is tested against) for the speed-up and a check that T and bindings are equal.
"""
from __future__ import annotations

import argparse
import json

from common import TASKS, load, median, moving, over_toppra, timed, toppra_T


def run(repeats: int = 5, warmup: bool = True, toppra: bool = True) -> dict:
    """warmup: plan every mission once first (imports, CVXPY/toppra first calls, caches; off in
    a smoke run); toppra: the TOPPRA bounds (off for the numpy reference, which only needs the
    planning times and durations)."""
    from amplan.plan.planner import plan_mission
    from amplan.plan.toppra_bound import toppra_duration
    from amplan.vehicle.model import VehicleModel

    missions = [load(t) for t in TASKS]
    for m in missions if warmup else ():
        plan_mission(m, toppra=False)
    per_seg: dict[tuple, dict] = {}
    stages = ("ik", "spatial", "temporal")
    for _ in range(repeats):
        for m in missions:
            vm = VehicleModel(m.vehicle)
            for mode in ("optimal", "presolve"):
                res = plan_mission(m, mode=mode, toppra=False)
                assert res.status == "ok", (m.name, res.error)
                for s in moving(res):
                    rec = per_seg.setdefault((m.name, s.index), {"name": s.name, "mission": m.name})
                    rec.setdefault(f"{mode}_ms", []).append(s.timing_ms["total"])
                    for st in stages:
                        rec.setdefault(f"{mode}_{st}_ms", []).append(s.timing_ms[st])
                    rec[f"{mode}_T"] = s.T
                    rec[f"{mode}_binding"] = s.binding
                    rec.setdefault(f"{mode}_optimizer_ms", []).append(s.timing_ms["optimizer"])
                    if mode == "optimal":
                        rec["optimizer_status"] = s.optimizer.status
                        rec["pieces"] = s.pieces
                    if mode == "optimal" and toppra:
                        T_tp, dt = timed(toppra_T, vm, m, s)
                        rec.setdefault("toppra_ms", []).append(dt * 1e3)
                        rec["T_toppra"] = T_tp
                        # the planner's own cross-check (thrust, tilt, joint velocities only)
                        T_tp0, dt0 = timed(toppra_duration, vm, s.path, m.limits.tilt)
                        rec.setdefault("toppra0_ms", []).append(dt0 * 1e3)
                        rec["T_toppra0"] = T_tp0
    segs = list(per_seg.values())
    plan_opt = median([median(r["optimal_ms"]) for r in segs])
    plan_pre = median([median(r["presolve_ms"]) for r in segs])
    if not toppra:
        return {"plan_ms_per_segment": {"optimal": plan_opt, "presolve": plan_pre},
                "segments": [{"mission": r["mission"], "segment": r["name"],
                              "T_optimal": r["optimal_T"], "T_presolve": r["presolve_T"],
                              "binding": r["optimal_binding"]} for r in segs],
                "repeats": repeats, "flatness_backend": flatmap_backend()}
    tp = median([median(r["toppra_ms"]) for r in segs])
    return {
        "plan_ms_per_segment": {"optimal": plan_opt, "presolve": plan_pre,
                                "stages_optimal": {st: median([median(r[f"optimal_{st}_ms"])
                                                               for r in segs]) for st in stages},
                                "stages_presolve": {st: median([median(r[f"presolve_{st}_ms"])
                                                                for r in segs]) for st in stages}},
        "toppra_ms_per_segment": tp,
        "toppra_ms_per_segment_without_limits": median([median(r["toppra0_ms"]) for r in segs]),
        "duration_over_toppra_without_limits": median(
            [r["optimal_T"] / r["T_toppra0"] for r in segs if r.get("T_toppra0")]),
        # issue 7's ≤ 1.0 now for the presolve (the optimal mode is an offline mode, issue 13)
        "plan_over_toppra_time": plan_pre / tp if plan_pre and tp else None,
        "plan_over_toppra_time_optimal": plan_opt / tp if plan_opt and tp else None,
        "duration_over_toppra": over_toppra([(f"{r['mission']}/{r['name']}", r["optimal_T"],
                                              r.get("T_toppra")) for r in segs]),
        "presolve_over_optimal": median([r["presolve_T"] / r["optimal_T"] for r in segs]),
        # issue 13: the optimal mode's duration against the presolve's, per segment
        "optimal_over_presolve": {
            "median": median([r["optimal_T"] / r["presolve_T"] for r in segs]),
            "max": max(r["optimal_T"] / r["presolve_T"] for r in segs),
            "improved": sum(r["optimizer_status"] == "improved" for r in segs),
            "fallbacks": sorted(f"{r['mission']}/{r['name']}: {r['optimizer_status']}"
                                for r in segs if r["optimizer_status"] != "improved"),
            "segments": len(segs)},
        "optimizer_ms_per_segment": median([median(r["optimal_optimizer_ms"]) for r in segs]),
        "presolve_over_optimal_stats": {
            "mean": sum(r["presolve_T"] / r["optimal_T"] for r in segs) / len(segs),
            "max": max(r["presolve_T"] / r["optimal_T"] for r in segs),
            "segments_equal": sum(r["presolve_T"] == r["optimal_T"] for r in segs),
            "segments": len(segs)},
        "segments": [{"mission": r["mission"], "segment": r["name"],
                      "optimal_ms": median(r["optimal_ms"]),
                      "presolve_ms": median(r["presolve_ms"]),
                      "toppra_ms": median(r["toppra_ms"]), "T_optimal": r["optimal_T"],
                      "T_presolve": r["presolve_T"], "T_toppra": r.get("T_toppra"),
                      "binding": r["optimal_binding"], "pieces": r["pieces"],
                      "optimizer": r["optimizer_status"]} for r in segs],
        "repeats": repeats,
        "flatness_backend": flatmap_backend(),
    }


def flatmap_backend() -> str:
    from amplan.dynamics import flatmap

    return "native" if flatmap.available() else "numpy"


def numpy_reference(segments: list[dict], repeats: int = 3, quick: bool = False) -> dict:
    """plan_ms_per_segment with the numpy flatness map (AMPLAN_FLATMAP=numpy, a subprocess):
    what the compiled map saves, on the same machine a moment later; and whether every segment
    of `segments` (this run's `run()["segments"]`) got the same T and binding there. quick: no
    warm-up (a smoke run: the times are then not comparable)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    env = dict(os.environ, AMPLAN_FLATMAP="numpy")
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--repeats",
                           str(repeats), "--reference"] + (["--quick"] if quick else []),
                          env=env, capture_output=True, text=True, check=True)
    got = json.loads(proc.stdout)
    assert got["flatness_backend"] == "numpy"

    def key(segs, what):
        return {(s["mission"], s["segment"]): tuple(s[k] for k in what) for s in segs}

    a = key(segments, ("T_optimal", "binding"))
    b = key(got["segments"], ("T_optimal", "binding"))
    # the presolve exactly, the optimal mode too (the optimizer takes the same decisions on
    # both maps, tests/test_native.py): how many are equal, and the largest difference
    return {"plan_ms_per_segment": got["plan_ms_per_segment"],
            "durations_equal": key(segments, ("T_presolve",)) == key(got["segments"],
                                                                      ("T_presolve",)),
            "optimal_equal_segments": sum(a[k] == b.get(k) for k in a),
            "optimal_max_relative_difference": max(
                abs(a[k][0] - b[k][0]) / a[k][0] for k in a if k in b)}


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--reference", action="store_true", help="planning only, no TOPPRA")
    ap.add_argument("--quick", action="store_true", help="no warm-up")
    a = ap.parse_args()
    print(json.dumps(run(a.repeats, warmup=not a.quick, toppra=not a.reference), indent=2))
