"""Scaling: per-segment time against the number of arm joints k and the polynomial order m,
total mission time against the number of waypoints. Generated vehicles and missions (see
common.py) are written to a temporary folder.

Per order m, also the durations on the shipped missions (tasks/*.yaml) replanned at that order
(hover derivatives h = 4): T / T_toppra over their moving segments, as in
bench_planning's duration_over_toppra (TOPPRA on each segment's own path with the mission's
limits), the median T and T_toppra, and what binds T (SegmentResult.binding), counted.

    .venv/bin/python benchmarks/bench_scaling.py [--repeats N]
"""
from __future__ import annotations

import dataclasses

import argparse
import json
import tempfile
from pathlib import Path

from common import (PLANTS, TASKS, generated_mission, load, median, moving, over_toppra,
                    synthetic_plant, timed, toppra_T, with_order)

KS = (1, 2, 3, 4, 5, 6, 7)
WAYPOINTS = (1, 4, 16, 64)
ORDERS = (9, 11, 13, 15)  # a hover end needs 4 zero derivatives: m ≥ 9


def _per_segment_ms(m, repeats: int) -> float:
    from amplan.plan.planner import plan_mission

    plan_mission(m, toppra=False)  # warm-up (d_com, CVXPY shapes)
    per = {}
    for _ in range(repeats):
        res = plan_mission(m, toppra=False)
        assert res.status == "ok", (m.name, res.error)
        for s in moving(res):
            per.setdefault(s.index, []).append(s.timing_ms["total"])
    return median([median(v) for v in per.values()])


def _hover(m_: int) -> int:
    return 4  # hover ends: σ̇ = σ̈ = σ⁽³⁾ = σ⁽⁴⁾ = 0 at every order


def _durations_by_order(missions, m_: int) -> dict:
    """The shipped missions replanned at order m_: duration_over_toppra statistics (median, max,
    segments, toppra_failed), median T and T_toppra, binding counts, missions not planned; and
    T per segment label."""
    from amplan.plan.planner import plan_mission
    from amplan.vehicle.model import VehicleModel

    rows, binding, not_ok = [], {}, []
    for mis in missions:
        mo = with_order(mis, m_, _hover(m_))
        # the order is the presolve path's: the optimal mode flies degree-9 C⁴ pieces anyway
        res = plan_mission(mo, mode="presolve", toppra=False)
        if res.status != "ok":
            not_ok.append(f"{mis.name}: {res.status} ({res.error})")
            continue
        vm = VehicleModel(mo.vehicle)
        for s in moving(res):
            rows.append((f"{mis.name}/{s.name}", s.T, toppra_T(vm, mo, s)))
            binding[s.binding] = binding.get(s.binding, 0) + 1
    out = over_toppra(rows)
    out.update({"T_median": median([T for _, T, _ in rows]),
                "T_toppra_median": median([Tt for _, _, Tt in rows]),
                "T_sum": sum(T for _, T, _ in rows),
                "binding": dict(sorted(binding.items(), key=lambda kv: (-kv[1], kv[0]))),
                "not_planned": not_ok})
    return out, {lab: T for lab, T, _ in rows}


def _linearity(xs, ys) -> dict:
    """Least-squares fit y = a + b x and the worst ratio of y to that line (1 = linear)."""
    import numpy as np

    x, y = np.asarray(xs, float), np.asarray(ys, float)
    b, a = np.polyfit(x, y, 1)
    return {"intercept": float(a), "slope": float(b),
            "max_over_fit": float(np.max(y / (a + b * x))),
            "last_over_first": float(y[-1] / y[0]), "x_last_over_first": float(x[-1] / x[0])}


def run(repeats: int = 3, waypoints: tuple[int, ...] = WAYPOINTS) -> dict:
    with tempfile.TemporaryDirectory(prefix="amplan-bench-") as d:
        return _run(Path(d), repeats, waypoints)


def _run(tmp: Path, repeats: int = 3, waypoints: tuple[int, ...] = WAYPOINTS) -> dict:
    from amplan.plan.planner import plan_mission

    out: dict = {}
    # k = 1 … 7 joints, 4 waypoints each
    ks = {}
    for k in KS:
        plant = tmp / f"synth_k{k}.yaml"
        plant.write_text(synthetic_plant(k))
        mfile = tmp / f"k{k}.yaml"
        mfile.write_text(generated_mission(plant, 4, f"scaling k{k}", seed=k))
        ks[k] = _per_segment_ms(load(mfile), repeats)
    out["scaling_k"] = {"ms_per_segment": {str(k): v for k, v in ks.items()},
                        "fit": _linearity(list(ks), list(ks.values()))}
    # 1, 4, 16, 64 waypoints, am4dof_camera
    wp = {}
    for n in waypoints:
        mfile = tmp / f"wp{n}.yaml"
        mfile.write_text(generated_mission(PLANTS / "am4dof_camera.yaml", n, f"scaling wp{n}"))
        m = load(mfile)
        plan_mission(m, toppra=False)
        times = []
        for _ in range(repeats):
            res, dt = timed(plan_mission, m, toppra=False)
            assert res.status == "ok", (m.name, res.error)
            times.append(dt)
        wp[n] = median(times)
    out["scaling_waypoints"] = {"total_s": {str(n): v for n, v in wp.items()},
                                "per_waypoint_ms": {str(n): v / n * 1e3 for n, v in wp.items()},
                                "fit": _linearity(list(wp), list(wp.values())),
                                "note": "plan_mission wall time (toppra off), sampling included"}
    # polynomial order m (hover derivatives h = 4), 4 waypoints; durations
    # on the shipped missions at that order (deterministic: planned once)
    from amplan.mission.types import PlannerOptions

    orders, seg_T = {}, {}
    shipped = [load(t) for t in TASKS]
    for m_ in ORDERS:
        h = _hover(m_)
        mfile = tmp / f"m{m_}.yaml"
        mfile.write_text(generated_mission(PLANTS / "am4dof_camera.yaml", 4, f"scaling m{m_}",
                                           order=m_, hover=h))
        mo = load(mfile)
        orders[m_] = {"ms_per_segment": _per_segment_ms(dataclasses.replace(
                          mo, planner=dataclasses.replace(mo.planner, mode="presolve")), repeats),
                      "hover_derivatives": h,
                      "duration_over_toppra": None}
        orders[m_]["duration_over_toppra"], seg_T[m_] = _durations_by_order(shipped, m_)
    # T against the default order's on the same segment (TOPPRA-independent, every segment)
    ref = seg_T.get(PlannerOptions().order)
    for m_, d in orders.items():
        r = [T / ref[lab] for lab, T in seg_T[m_].items() if ref and ref.get(lab)]
        d["duration_over_toppra"]["T_over_default_order"] = {
            "order": PlannerOptions().order, "median": median(r),
            "min": min(r) if r else None, "max": max(r) if r else None, "segments": len(r)}
    out["scaling_order"] = {str(k): v for k, v in orders.items()}
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    print(json.dumps(run(ap.parse_args().repeats), indent=2))
