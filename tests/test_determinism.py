"""Planning the same mission twice gives byte-identical plan.mcap and summary.json (timings
excluded), through the CLI in separate processes."""
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _plan(out: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "amplan.cli", "plan", str(ROOT / "tasks/case2_tilt.yaml"),
                        "-o", str(out), "--no-verify"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr


def _strip_timing(d):
    for s in d["segments"]:
        s.pop("timing_ms")
    return d


def test_same_mission_gives_identical_files(tmp_path):
    _plan(tmp_path / "a")
    _plan(tmp_path / "b")
    a, b = tmp_path / "a" / "case2_tilt", tmp_path / "b" / "case2_tilt"
    assert (a / "plan.mcap").read_bytes() == (b / "plan.mcap").read_bytes()
    sa = _strip_timing(json.loads((a / "summary.json").read_text()))
    sb = _strip_timing(json.loads((b / "summary.json").read_text()))
    assert sa == sb
    assert sa["status"] == "ok" and len(sa["segments"]) == 4
