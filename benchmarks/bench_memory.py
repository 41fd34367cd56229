"""Peak memory: the peak resident set size (ru_maxrss) of a fresh process that plans the largest
benchmark mission (64 waypoints, am4dof_camera, TOPPRA on) end to end, sampling included.

    .venv/bin/python benchmarks/bench_memory.py
"""
from __future__ import annotations

import json
import tempfile
from pathlib import Path

from common import PLANTS, generated_mission, run_python

CODE = """
import resource, sys

def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key + ":"):
            return float(line.split()[1]) / 1024.0
    return float("nan")

from amplan.mission import load_missions
from amplan.plan.planner import plan_mission
(m,) = load_missions({path!r})
rss0 = status("VmRSS")
res = plan_mission(m)
assert res.status == "ok", res.error
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
print(peak, rss0, status("VmRSS"), len(res.segments), float(res.plan.t[-1]))
"""


def run(n_waypoints: int = 64) -> dict:
    with tempfile.TemporaryDirectory(prefix="amplan-bench-mem-") as d:
        return _run(Path(d), n_waypoints)


def _run(tmp: Path, n_waypoints: int = 64) -> dict:
    mfile = tmp / "largest.yaml"
    mfile.write_text(generated_mission(PLANTS / "am4dof_camera.yaml", n_waypoints, "largest"))
    peak, rss0, rss1, n_seg, dur = run_python(CODE.format(path=str(mfile))).split()
    return {"value": float(peak), "rss_before_planning_mb": float(rss0),
            "rss_after_planning_mb": float(rss1), "mission_waypoints": n_waypoints,
            "segments": int(n_seg), "mission_duration_s": float(dur),
            "note": "peak RSS (ru_maxrss) of a fresh process: imports included"}


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
