"""Batch throughput: wall time of a 32-mission batch through the CLI, --jobs 1 against --jobs 2
(`amplan plan FOLDER -o OUT --no-verify --no-plots`; 8 renamed copies of each shipped mission).
Each run is a fresh process, its wall time includes the interpreter start and imports.

    .venv/bin/python benchmarks/bench_jobs.py [--repeats N]
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from common import MODE, ROOT, TASKS, median, shipped_copy, timed

N_MISSIONS = 32


def _has_jobs() -> bool:
    r = subprocess.run([sys.executable, "-m", "amplan.cli", "plan", "--help"], capture_output=True,
                       text=True, cwd=ROOT)
    return "--jobs" in r.stdout


def run(repeats: int = 1, missions: int = N_MISSIONS) -> dict:
    with tempfile.TemporaryDirectory(prefix="amplan-bench-jobs-") as d:
        return _run(Path(d), repeats, missions)


def _run(tmp: Path, repeats: int = 1, missions: int = N_MISSIONS) -> dict:
    if not _has_jobs():
        return {"value": None, "reason": "`amplan plan` has no --jobs option in this tree"}
    src = tmp / "missions"
    src.mkdir()
    for i in range(missions):
        task = TASKS[i % len(TASKS)]
        (src / f"m{i:02d}.yaml").write_text(shipped_copy(task, f"{task.stem}_{i:02d}"))
    walls: dict[int, list[float]] = {1: [], 2: []}
    for rep in range(repeats):
        for jobs in (1, 2):  # interleaved: both see the same machine load
            out = tmp / f"out_j{jobs}_{rep}"
            cmd = [sys.executable, "-m", "amplan.cli", "plan", str(src), "-o", str(out),
                   "--mode", MODE["value"],
                   "--no-verify", "--no-plots", "--jobs", str(jobs)]
            r, dt = timed(subprocess.run, cmd, capture_output=True, text=True, cwd=ROOT)
            if r.returncode != 0:
                return {"value": None, "reason": f"amplan plan --jobs {jobs} exited "
                                                 f"{r.returncode}: {r.stderr[-500:]}"}
            walls[jobs].append(dt)
    w1, w2 = median(walls[1]), median(walls[2])
    return {"value": w1 / w2, "jobs1_s": w1, "jobs2_s": w2, "missions": missions,
            "repeats": repeats}


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=1)
    print(json.dumps(run(ap.parse_args().repeats), indent=2))
