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
from amplan.mission import load_missions
from amplan.planner import plan_mission
(m,) = load_missions(sys.argv[1] if len(sys.argv) > 1 else {path!r})
res = plan_mission(m)
assert res.status == "ok", res.error
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(base / 1024.0, len(res.segments), float(res.plan.t[-1]))
"""


def run(n_waypoints: int = 64) -> dict:
    tmp = Path(tempfile.mkdtemp(prefix="amplan-bench-mem-"))
    mfile = tmp / "largest.yaml"
    mfile.write_text(generated_mission(PLANTS / "am4dof_camera.yaml", n_waypoints, "largest"))
    rss, n_seg, dur = run_python(CODE.format(path=str(mfile))).split()
    idle = float(run_python("import resource, amplan.planner, pinocchio, cvxpy, toppra\n"
                            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)"))
    return {"value": float(rss), "after_imports_mb": idle, "mission_waypoints": n_waypoints,
            "segments": int(n_seg), "mission_duration_s": float(dur)}


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
