"""`make bench` keeps working: benchmarks/run.py --quick writes a complete bench.json.

No timing is asserted (timings belong to the benchmarks, on a machine that may be shared); what
is checked is that every key of issues 7 and 13 is there with a sane value (no optimal segment
longer than its presolve), that both modes' durations equal those of the numpy flatness-map
reference, and that TOPPRA bounded every segment. The quick run is a smoke run (no warm-up, a
smaller --jobs batch and scaling run: benchmarks/run.py QUICK_*).
"""
from __future__ import annotations

import json
import subprocess
import sys

from conftest import ROOT

KEYS = ("plan_ms_per_segment", "toppra_ms_per_segment", "plan_over_toppra_time",
        "duration_over_toppra", "presolve_over_optimal", "optimal_over_presolve",
        "optimizer_ms_per_segment", "scaling_k", "scaling_waypoints",
        "scaling_order", "jobs_speedup", "cosim_realtime_factor", "mcap_fast_paths",
        "peak_rss_mb")


def test_quick_bench_writes_every_key(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "run.py"), "--quick", "-o",
                        str(tmp_path)], capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    b = json.loads((tmp_path / "bench.json").read_text())
    assert b["schema"] == "amplan.bench/1"
    for k in KEYS:
        assert b.get(k) is not None, k
    p = b["plan_ms_per_segment"]
    assert p["optimal"] > 0 and p["presolve"] > 0
    assert b["flatness_backend"] == "native"
    assert b["numpy_reference"]["durations_equal"] is True  # the presolve's
    assert b["numpy_reference"]["optimal_max_relative_difference"] <= 1e-9
    assert b["numpy_reference"]["optimal_equal_segments"] == 26
    d = b["duration_over_toppra"]
    assert d["segments"] == 26 and not d["toppra_failed"]  # the shipped missions' moves
    assert 1.0 <= d["median"] <= d["max"]
    assert sorted(b["scaling_k"]["ms_per_segment"]) == [str(k) for k in range(1, 8)]
    assert b["cosim_realtime_factor"]["verify_passed"] is True
    assert b["mcap_fast_paths"]["write_identical"] is True
    assert "plan_ms_per_segment (optimal)" in r.stdout and "≤ 50 ms" in r.stdout
    o = b["optimal_over_presolve"]
    assert o["segments"] == 26 and 0 < o["median"] <= o["max"] <= 1.0
    assert o["improved"] + len(o["fallbacks"]) == o["segments"]
    assert b["jobs_speedup"]["value"] > 0 and b["jobs_speedup"]["missions"] == 8
    assert list(b["scaling_waypoints"]["total_s"]) == ["1", "4", "16"]
