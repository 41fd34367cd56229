"""amplan verify: closed-loop co-simulation of plan.mcap files with the real plant FMU."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from amplan.verify.run import run_verify

from conftest import plan_to_mcap, short_move_mission
MISSION = short_move_mission("short_move", 1.0)


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory):
    return plan_to_mcap(tmp_path_factory.mktemp("verify"), "plan", MISSION)


@pytest.fixture(scope="module")
def runs(plan_file):
    m, path = plan_file
    return {ff: run_verify(path, path.with_name(f"verify_{ff}.json"), mission=m, feedforward=ff)
            for ff in ("full", "velocity", "none")}


def test_verify_json_contract(runs, plan_file):
    _, path = plan_file
    rep = json.loads(path.with_name("verify_full.json").read_text())
    for key in ("schema", "passed", "feedforward", "plant", "tool_rms_m", "tool_max_m", "base_rms_m",
                "base_max_m", "final_tool_error_m", "rotor_saturation_s", "realtime_factor",
                "tolerances", "segments"):
        assert key in rep, key
    assert rep["schema"] == "amplan.verify/1" and rep["feedforward"] == "full"
    assert rep["plant"].endswith(".fmu") and Path(rep["plant"]).is_file()
    assert [s["name"] for s in rep["segments"]] == ["ahead"]
    assert rep == runs["full"].report


def test_full_feedforward_flies_the_plan_within_tolerance(runs):
    r = runs["full"].report
    assert runs["full"].passed, r["failures"]
    # within the mission's tolerances (the optimal mode flies at the limits: its tracking is
    # not the presolve's ~10 mm), and settled at the end of the hold
    assert r["tool_rms_m"] < r["tolerances"]["tool_rms_m"] and r["final_tool_error_m"] < 0.01
    assert r["rotor_saturation_s"] == 0.0


def test_feedforward_ordering_like_the_paper(runs):
    """Wei et al. Fig. 4: feedforward from the flatness map improves tracking."""
    rms = {ff: runs[ff].report["tool_rms_m"] for ff in runs}
    assert rms["full"] < rms["velocity"] < rms["none"], rms
    assert runs["full"].report["base_rms_m"] < runs["none"].report["base_rms_m"]


def test_tracking_series_is_consistent_with_the_report(runs):
    tr = runs["full"].tracking
    n = np.linalg.norm(tr.tool_error, axis=1)
    # RMS over the mission's own samples, the maximum over the whole file (lead-in, tail)
    m = tr.in_mission
    assert m.sum() < n.shape[0] and tr.t[0] < 0 < tr.t[m][0] + 1e-9
    assert np.isclose(np.sqrt(np.mean(n[m] ** 2)), runs["full"].report["tool_rms_m"], atol=1e-6)
    assert np.isclose(n.max(), runs["full"].report["tool_max_m"], atol=1e-6)
    assert np.all(np.diff(tr.t) > 0)


def test_mass_mismatch_degrades_tracking_but_flies(plan_file, runs):
    m, path = plan_file
    heavy = run_verify(path, None, mission=m, feedforward="full", mass_scale=1.1, inertia_scale=1.2)
    assert heavy.report["mass_scale"] == 1.1
    assert heavy.report["tool_rms_m"] > runs["full"].report["tool_rms_m"]
    assert heavy.report["tool_max_m"] < 0.15  # still flies


def test_cli_exit_codes(plan_file, tmp_path):
    _, path = plan_file
    cmd = [sys.executable, "-m", "amplan.cli", "verify"]
    r = subprocess.run(cmd + [str(path), "-o", str(tmp_path / "v.json")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "v.json").read_text())["passed"] is True
    r = subprocess.run(cmd + [str(path), "--feedforward", "none", "-o", str(tmp_path / "n.json")],
                       capture_output=True, text=True)
    assert r.returncode == 1 and "exceeds tolerance" in r.stderr
    r = subprocess.run(cmd + [str(tmp_path / "missing.mcap")], capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr
