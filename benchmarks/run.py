"""`make bench`: every benchmark of this folder, outputs/bench/bench.json (atomic) and a table.

    .venv/bin/python benchmarks/run.py [-o outputs/bench] [--quick]

Goals: issue 13 (the optimal mode): optimal_over_presolve median ≤ 0.55, duration_over_toppra
median ≤ 1.3 (TOPPRA on the flown path), plan_ms_per_segment.optimal ≤ 50 ms and .presolve
≤ 5 ms; issue 7: plan_over_toppra_time ≤ 1.0 (now for the presolve), scaling at most linear. The machine may be shared: timings are
medians of repeated runs, comparisons ratios measured in the same run.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_cosim  # noqa: E402
import bench_jobs  # noqa: E402
import bench_mcap  # noqa: E402
import bench_memory  # noqa: E402
import bench_planning  # noqa: E402
import bench_scaling  # noqa: E402
from common import MODE, ROOT, machine  # noqa: E402

SCHEMA = "amplan.bench/1"
# a smoke run (--quick): fewer waypoints in the scaling run, fewer missions in the --jobs batch
QUICK_WAYPOINTS = (1, 4, 16)
QUICK_MISSIONS = 8


def _f(x, fmt="{:.2f}"):
    return "n/a" if x is None else fmt.format(x)


def _mcap(b: dict, what: str) -> str:
    m = b["mcap_fast_paths"]
    return (f"{_f(m[what + '_ms'], '{:.0f}')} / {_f(m[what + '_reference_ms'], '{:.0f}')} "
            f"({_f(m[what + '_speedup'], '{:.1f}')}×)")


def table(b: dict) -> str:
    p = b["plan_ms_per_segment"]
    d = b["duration_over_toppra"]
    o2 = b["optimal_over_presolve"]
    k = b["scaling_k"]["ms_per_segment"]
    w = b["scaling_waypoints"]["total_s"]
    o = b["scaling_order"]
    j = b["jobs_speedup"]
    rows = [
        ("plan_ms_per_segment (optimal)", _f(p["optimal"]), "≤ 50 ms"),
        ("  of which the optimizer", _f(b["optimizer_ms_per_segment"]), ""),
        ("plan_ms_per_segment (presolve)", _f(p["presolve"]), "≤ 5 ms"),
        ("optimal_over_presolve median / max", f"{_f(o2['median'], '{:.3f}')} / "
         f"{_f(o2['max'], '{:.3f}')} ({o2['improved']}/{o2['segments']} improved)", "≤ 0.55"),
        ("  stages, optimal: ik / spatial / temporal",
         " / ".join(_f(p["stages_optimal"][s]) for s in ("ik", "spatial", "temporal")), ""),
        ("  with the numpy flatness map (reference)",
         _f(b["numpy_reference"]["plan_ms_per_segment"]["optimal"]) +
         f" (presolve T equal: {b['numpy_reference']['durations_equal']}; optimal T equal on "
         f"{b['numpy_reference']['optimal_equal_segments']}, within "
         f"{100 * b['numpy_reference']['optimal_max_relative_difference']:.1f} %)", ""),
        ("toppra_ms_per_segment", _f(b["toppra_ms_per_segment"]), ""),
        ("plan_over_toppra_time (presolve)", _f(b["plan_over_toppra_time"]), "≤ 1.0"),
        ("duration_over_toppra median / max", f"{_f(d['median'])} / {_f(d['max'])}", "≤ 1.3"),
        ("presolve_over_optimal (duration)", _f(b["presolve_over_optimal"], "{:.3f}"), "≥ 1"),
        ("scaling_k ms/segment, k = " + ",".join(k), " ".join(_f(v, "{:.1f}") for v in k.values()),
         "≤ linear"),
        ("scaling_waypoints total s, n = " + ",".join(w),
         " ".join(_f(v, "{:.3f}") for v in w.values()), "linear"),
        ("scaling_order ms/segment, m = " + ",".join(o),
         " ".join(_f(v["ms_per_segment"], "{:.1f}") for v in o.values()), ""),
        ("duration_over_toppra med/max, m = " + ",".join(o),
         " ".join(_f(d["median"]) + "/" + _f(d["max"])
                  for d in (v["duration_over_toppra"] for v in o.values())), ""),
        (f"jobs_speedup ({j.get('missions', '?')} missions, 1 → 2 jobs)",
         _f(j.get("value")) if j.get("value") else
         f"null ({j.get('reason')})", ""),
        ("cosim_realtime_factor (whole verify)", _f(b["cosim_realtime_factor"]["value"], "{:.1f}"), ""),
        ("  co-simulation loop alone", _f(b["cosim_realtime_factor"]["loop_value"], "{:.1f}"), "≥ 50"),
        ("mcap write ms, bulk / rosbags per message", _mcap(b, "write"), "faster"),
        ("mcap read ms, fast / mcap + mcap-ros2", _mcap(b, "read"), "faster"),
        ("  record scan ms, numpy / mcap StreamReader", _mcap(b, "scan"), "faster"),
        ("peak_rss_mb (64-waypoint mission)", _f(b["peak_rss_mb"]["value"], "{:.0f}"), ""),
    ]
    wid = max(len(r[0]) for r in rows)
    wv = max(len(r[1]) for r in rows)
    lines = [f"{'metric'.ljust(wid)}  {'value'.ljust(wv)}  goal", "-" * (wid + wv + 10)]
    lines += [f"{a.ljust(wid)}  {v.ljust(wv)}  {g}" for a, v, g in rows]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default=str(ROOT / "outputs" / "bench"))
    ap.add_argument("--quick", action="store_true",
                    help="fewer repeats, no warm-up, presolve mode for scaling/--jobs/memory, "
                         f"{QUICK_MISSIONS} missions for --jobs, waypoints {QUICK_WAYPOINTS} for "
                         "scaling (a smoke run)")
    a = ap.parse_args(argv)
    rep = 1 if a.quick else 5
    if a.quick:  # a smoke run: the scaling, --jobs and memory benchmarks plan in presolve mode
        MODE["value"] = "presolve"
    t0 = time.time()
    b: dict = {"schema": SCHEMA, "machine": machine(), "scaling_mode": MODE["value"],
               "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(t0))}
    print("planning vs TOPPRA …", file=sys.stderr)
    b.update(bench_planning.run(repeats=rep, warmup=not a.quick))
    print("planning with the numpy flatness map (reference) …", file=sys.stderr)
    ref = bench_planning.numpy_reference(b["segments"], repeats=max(1, rep // 2 + 1),
                                         quick=a.quick)
    ref["native_speedup"] = (ref["plan_ms_per_segment"]["optimal"]
                             / b["plan_ms_per_segment"]["optimal"])
    b["numpy_reference"] = ref
    print("scaling …", file=sys.stderr)
    b.update(bench_scaling.run(repeats=max(1, rep // 2 + 1),
                               waypoints=QUICK_WAYPOINTS if a.quick else bench_scaling.WAYPOINTS))
    print("--jobs …", file=sys.stderr)
    b["jobs_speedup"] = bench_jobs.run(repeats=1 if a.quick else 2,
                                       missions=QUICK_MISSIONS if a.quick else bench_jobs.N_MISSIONS)
    print("co-simulation …", file=sys.stderr)
    b["cosim_realtime_factor"] = bench_cosim.run(repeats=1 if a.quick else 3)
    print("MCAP fast paths …", file=sys.stderr)
    b["mcap_fast_paths"] = bench_mcap.run(repeats=1 if a.quick else 5)
    print("memory …", file=sys.stderr)
    b["peak_rss_mb"] = bench_memory.run()
    b["machine"]["load_average_end"] = list(__import__("os").getloadavg())
    b["wall_s"] = time.time() - t0
    from amplan.atomic import write_text

    out = Path(a.output)
    write_text(out / "bench.json", json.dumps(b, indent=2, sort_keys=False) + "\n")
    mach = b["machine"]
    print(f"{mach['cpu']}, {mach['cores']} cores, load {mach['load_average'][0]:.2f}")
    print(table(b))
    print(f"wrote {out / 'bench.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
