"""Co-simulation speed: simulated seconds per wall second of `amplan.verify.run_verify` (the
plant FMU at 1 ms RK4 steps, the controller at 250 Hz) on the shipped recon mission's plan.
The FMU is built (or found in its cache) before timing; the simulated time includes verify's
settled-hover lead-in (Gains.settle_s) before t = 0.

    .venv/bin/python benchmarks/bench_cosim.py [--repeats N]
"""
from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from common import ROOT, load, median, timed


def run(repeats: int = 3, task: str = "recon_4dof") -> dict:
    with tempfile.TemporaryDirectory(prefix="amplan-bench-cosim-") as d:
        return _run(Path(d), repeats, task)


def _run(tmp: Path, repeats: int = 3, task: str = "recon_4dof") -> dict:
    from amplan.export import read_mcap, write_mcap
    from amplan.plant.cache import ensure_fmu
    from amplan.plan.planner import plan_mission
    from amplan.verify.run import Gains, run_verify
    from amplan.vehicle.model import VehicleModel

    m = load(ROOT / "tasks" / f"{task}.yaml")
    res = plan_mission(m, toppra=False)
    mcap = write_mcap(res.plan, VehicleModel(m.vehicle), tmp / "plan.mcap", mission=m)
    ensure_fmu(m.vehicle)
    t_end = float(read_mcap(mcap).t[-1])
    sim_s = t_end + Gains().settle_s
    walls, loops, passed = [], [], None
    for _ in range(repeats):
        vo, dt = timed(run_verify, mcap, None, mission=m)
        walls.append(dt)
        loops.append(float(vo.report["realtime_factor"]))
        passed = bool(vo.passed)
    wall = median(walls)
    # value: the whole run_verify call (reading the MCAP, instantiating the FMU, the loop);
    # loop_value: the co-simulation loop alone, as verify.json's realtime_factor reports it
    return {"value": sim_s / wall, "loop_value": median(loops), "simulated_s": sim_s,
            "wall_s": wall, "mission": task, "verify_passed": passed, "repeats": repeats}


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    print(json.dumps(run(ap.parse_args().repeats), indent=2))
