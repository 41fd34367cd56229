"""The MCAP fast paths against the libraries they stand in for, on the shipped recon plan.

- write: `export.writer` serializing each per-sample topic at once (`export.cdr_encode`)
  against message by message with rosbags (`bulk=False`, the reference); both write the same
  bytes (checked here too).
- read: `export.read_mcap` (the numpy record scan `export.mcap_scan` and bulk CDR decoding
  `export.cdr_bulk`) against `reader._read_generic` (the mcap library's StreamReader and
  mcap-ros2-support's decoder, the reference); the same arrays (tests/test_reader_fast.py).
  `scan`: the record scan alone (`mcap_scan._scan_fast` against the library's StreamReader).

    .venv/bin/python benchmarks/bench_mcap.py [--repeats N]
"""
from __future__ import annotations

import argparse
import io
import json
import tempfile
from pathlib import Path

from common import ROOT, load, median, timed


def run(repeats: int = 5, task: str = "recon_4dof") -> dict:
    from amplan.export import reader, writer
    from amplan.plan.planner import plan_mission
    from amplan.vehicle.model import VehicleModel

    m = load(ROOT / "tasks" / f"{task}.yaml")
    plan = plan_mission(m, toppra=False).plan
    vm = VehicleModel(m.vehicle)

    def write(bulk: bool) -> bytes:
        buf = io.BytesIO()
        writer._write_stream(buf, plan, vm, 0, m, bulk=bulk)
        return buf.getvalue()

    fast_bytes, ref_bytes = write(True), write(False)
    w_fast, w_ref = [], []
    for _ in range(repeats):  # interleaved: a load change hits both alike
        w_fast.append(timed(write, True)[1])
        w_ref.append(timed(write, False)[1])
    with tempfile.TemporaryDirectory(prefix="amplan-bench-mcap-") as d:
        path = Path(d) / "plan.mcap"
        path.write_bytes(fast_bytes)
        r_fast, r_ref, s_fast, s_ref = [], [], [], []
        for _ in range(repeats):
            r_fast.append(timed(reader.read_mcap, path)[1])
            r_ref.append(timed(reader._read_generic, path)[1])
            s_fast.append(timed(reader._scan, path, True)[1])
            s_ref.append(timed(reader._scan, path, False)[1])
    wf, wr, rf, rr, sf, sr = (median(x) * 1e3 for x in (w_fast, w_ref, r_fast, r_ref, s_fast, s_ref))
    return {"mission": task, "samples": int(len(plan.t)), "bytes": len(fast_bytes),
            "write_ms": wf, "write_reference_ms": wr, "write_speedup": wr / wf,
            "write_identical": fast_bytes == ref_bytes,
            "read_ms": rf, "read_reference_ms": rr, "read_speedup": rr / rf,
            "scan_ms": sf, "scan_reference_ms": sr, "scan_speedup": sr / sf, "repeats": repeats}


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    print(json.dumps(run(ap.parse_args().repeats), indent=2))
