"""Scaling: per-segment time against the number of arm joints k and the polynomial order m,
total mission time against the number of waypoints. Generated vehicles and missions (see
common.py) are written to a temporary folder.

    .venv/bin/python benchmarks/bench_scaling.py [--repeats N]
"""
from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from common import PLANTS, generated_mission, load, median, moving, synthetic_plant, timed

KS = (1, 2, 3, 4, 5, 6, 7)
WAYPOINTS = (1, 4, 16, 64)
ORDERS = (5, 7, 9, 11, 15)


def _per_segment_ms(m, repeats: int) -> float:
    from amplan.planner import plan_mission

    plan_mission(m, toppra=False)  # warm-up (d_com, CVXPY shapes)
    per = {}
    for _ in range(repeats):
        res = plan_mission(m, toppra=False)
        assert res.status == "ok", (m.name, res.error)
        for s in moving(res):
            per.setdefault(s.index, []).append(s.timing_ms["total"])
    return median([median(v) for v in per.values()])


def _linearity(xs, ys) -> dict:
    """Least-squares fit y = a + b x and the worst ratio of y to that line (1 = linear)."""
    import numpy as np

    x, y = np.asarray(xs, float), np.asarray(ys, float)
    b, a = np.polyfit(x, y, 1)
    return {"intercept": float(a), "slope": float(b),
            "max_over_fit": float(np.max(y / (a + b * x))),
            "last_over_first": float(y[-1] / y[0]), "x_last_over_first": float(x[-1] / x[0])}


def run(repeats: int = 3) -> dict:
    with tempfile.TemporaryDirectory(prefix="amplan-bench-") as d:
        return _run(Path(d), repeats)


def _run(tmp: Path, repeats: int = 3) -> dict:
    from amplan.planner import plan_mission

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
    for n in WAYPOINTS:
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
    # polynomial order m (hover derivatives h = min(4, (m − 1) // 2)), 4 waypoints
    orders = {}
    for m_ in ORDERS:
        h = min(4, (m_ - 1) // 2)
        mfile = tmp / f"m{m_}.yaml"
        mfile.write_text(generated_mission(PLANTS / "am4dof_camera.yaml", 4, f"scaling m{m_}",
                                           order=m_, hover=h))
        orders[m_] = {"ms_per_segment": _per_segment_ms(load(mfile), repeats),
                      "hover_derivatives": h}
    out["scaling_order"] = {str(k): v for k, v in orders.items()}
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    print(json.dumps(run(ap.parse_args().repeats), indent=2))
