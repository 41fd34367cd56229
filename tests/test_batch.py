"""Batch planning (amplan/batch.py through `amplan plan`): independent missions, exit code = the
worst outcome, --jobs and --dask give the same files as --jobs 1, JUnit report, the verify and
plot steps called when their modules exist and skipped with a warning when they do not.

Real planner on small missions (2 waypoints, short moves; the infeasible one at 2 Hz so that its
search up to T_MAX stays cheap). Verification and plots are off in the subprocess runs (their
modules are tested elsewhere); their call path is tested in-process with the real plant FMU and
plots. Every mission folder must be one consistent set (tests/mission_set.py); interrupted and
concurrent runs are in tests/test_interrupt.py."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import types
from pathlib import Path

import pytest

from conftest import ROOT
from mission_set import assert_one_set

PLANT = ROOT / "plants" / "quad_1dof.yaml"


def mission_text(name: str, plant, p1, p2, rate: int = 10, rpy1=(0.0, 0.2, 0.0)) -> str:
    return f"""\
name: {name}
plant: {plant}
rate_hz: {rate}
start:
  base_position: [0.0, 0.0, 1.5]
  yaw: 0.0
  joints: [0.0]
waypoints:
  - name: w1
    position: {list(p1)}
    rpy: {list(rpy1)}
  - name: w2
    position: {list(p2)}
    rpy: [0.0, 0.0, 0.0]
"""


def make_batch(root: Path) -> Path:
    """root/missions/: a.yaml (one mission), pair.yaml (a `missions:` list of two), weak.yaml
    (infeasible: a joint that cannot hold the boom at hover, 0.05 N·m) + its vehicle."""
    d = root / "missions"
    d.mkdir(parents=True)
    (d / "a.yaml").write_text(mission_text("hop a", PLANT, (0.6, 0.0, 1.44), (0.6, 0.4, 1.44)))
    pair = ["missions:"]
    for name, p2 in (("hop b", (0.6, 0.5, 1.44)), ("hop c", (0.6, 0.3, 1.5))):
        body = mission_text(name, PLANT, (0.6, 0.0, 1.44), p2).splitlines()
        pair.append(f"  - {body[0]}")
        pair += [f"    {ln}" for ln in body[1:]]
    (d / "pair.yaml").write_text("\n".join(pair) + "\n")
    text = PLANT.read_text()
    assert text.count("effort: 6.0") == 1 and text.count("name: quad_1dof\n") == 1
    (root / "weak_vehicle.yaml").write_text(
        text.replace("effort: 6.0", "effort: 0.05")
        .replace("name: quad_1dof\n", "name: weak_tilt\n"))
    (d / "weak.yaml").write_text(mission_text("weak arm", "../weak_vehicle.yaml", (0.6, 0.0, 1.44),
                                              (0.6, 0.4, 1.44), rate=2, rpy1=(0.0, 0.0, 0.0)))
    return d


NAMES = {"hop_a": "hop a", "hop_b": "hop b", "hop_c": "hop c", "weak_arm": "weak arm"}


def amplan(*args, timeout=300, env=None):
    return subprocess.run([sys.executable, "-m", "amplan.cli", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout,
                          env=None if env is None else {**os.environ, **env})


def stripped(summary_path: Path) -> dict:
    d = json.loads(summary_path.read_text())
    for s in d["segments"]:
        s.pop("timing_ms")
    return d


def assert_same_outputs(a: Path, b: Path) -> None:
    assert sorted(p.name for p in a.iterdir() if p.is_dir()) == sorted(NAMES)
    for safe in NAMES:
        fa = sorted(p.relative_to(a / safe).as_posix() for p in (a / safe).rglob("*"))
        fb = sorted(p.relative_to(b / safe).as_posix() for p in (b / safe).rglob("*"))
        assert fa == fb, safe
        assert stripped(a / safe / "summary.json") == stripped(b / safe / "summary.json"), safe
        if (a / safe / "plan.mcap").exists():
            assert (a / safe / "plan.mcap").read_bytes() == (b / safe / "plan.mcap").read_bytes()
        assert_one_set(a / safe) == assert_one_set(b / safe)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The same 4-mission batch planned with --jobs 1 and --jobs 2 (JUnit for both)."""
    root = tmp_path_factory.mktemp("batch")
    missions = make_batch(root)
    # a stale plan.mcap from an earlier run of the mission that is now infeasible
    (root / "j1" / "weak_arm").mkdir(parents=True)
    (root / "j1" / "weak_arm" / "plan.mcap").write_bytes(b"stale")
    out = {}
    for jobs in (1, 2):
        r = amplan("plan", missions, "-o", root / f"j{jobs}", "--no-verify", "--no-plots",
                   "--jobs", jobs, "--junit", root / f"junit{jobs}.xml")
        out[jobs] = r
    return root, missions, out


def test_one_infeasible_mission_exits_1_and_the_others_are_planned(runs):
    root, _, out = runs
    r = out[1]
    assert r.returncode == 1, (r.stdout, r.stderr)
    assert "Traceback" not in r.stderr
    for safe in ("hop_a", "hop_b", "hop_c"):
        assert json.loads((root / "j1" / safe / "summary.json").read_text())["status"] == "ok"
        assert (root / "j1" / safe / "plan.mcap").stat().st_size > 1000
    weak = root / "j1" / "weak_arm"
    d = json.loads((weak / "summary.json").read_text())
    assert d["status"] == "infeasible" and d["infeasible"]["constraint"] == "joint_torque"
    assert not (weak / "plan.mcap").exists()  # the stale file of an earlier run is gone
    assert d["plan_sha256"] is None and assert_one_set(weak) is None
    # the reason on stderr, one line per mission on stdout, then the final table
    assert "weak arm: waypoint 'w1': infeasible (joint_torque)" in r.stderr
    assert r.stdout.count("[") >= 4 and "[4/4]" in r.stdout
    table = r.stdout[r.stdout.index("mission  "):].splitlines()
    assert table[0].split() == ["mission", "status", "duration", "[s]", "binding", "verify",
                                "wall", "[s]"]
    rows = {ln[:8].strip(): ln[8:].split() for ln in table[1:5]}
    assert set(rows) == set(NAMES.values())
    assert rows["weak arm"][:3] == ["infeasible", "-", "joint_torque@w1"]
    for name in ("hop a", "hop b", "hop c"):
        status, duration, binding, verify, wall = rows[name]
        assert status == "ok" and float(duration) > 0.5 and "@w" in binding and verify == "-"
        assert float(wall) > 0
    assert "4 missions, 1 failed" in r.stdout


def test_jobs_2_gives_the_same_files_as_jobs_1(runs):
    root, _, out = runs
    assert out[2].returncode == 1, out[2].stderr
    assert "2 local processes" in out[2].stdout
    assert_same_outputs(root / "j1", root / "j2")


def test_junit_report_one_testcase_per_mission(runs):
    junitparser = pytest.importorskip("junitparser")
    root, _, _ = runs
    for jobs in (1, 2):
        xml = junitparser.JUnitXml.fromfile(str(root / f"junit{jobs}.xml"))
        suites = list(xml)
        assert len(suites) == 1
        suite = suites[0]
        assert (suite.tests, suite.failures, suite.errors, suite.skipped) == (4, 1, 0, 0)
        cases = {c.name: c for c in suite}
        assert set(cases) == set(NAMES.values())
        for name, case in cases.items():
            vehicle = "weak_tilt" if name == "weak arm" else "quad_1dof"
            assert case.classname == f"amplan.{vehicle}"
            assert case.time > 0
            if name == "weak arm":
                (fail,) = case.result
                assert isinstance(fail, junitparser.Failure)
                assert fail.message.startswith("waypoint 'w1': infeasible (joint_torque)")
                assert fail.type == "infeasible"
            else:
                assert case.is_passed, name


def test_bad_input_in_any_file_exits_2_before_any_work(tmp_path):
    missions = make_batch(tmp_path)
    (missions / "zz_bad.yaml").write_text(
        mission_text("bad", PLANT, (0.6, 0.0, 1.44), (0.6, 0.4, 1.44)).replace("rate_hz: 10",
                                                                              "rate_hz: -5"))
    out = tmp_path / "out"
    r = amplan("plan", missions, "-o", out, "--no-verify", "--jobs", 2, "--junit", out / "j.xml")
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert "zz_bad.yaml:3: rate_hz: expected" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()
    # two missions with one (sanitized) name across files: bad input as well
    (missions / "zz_bad.yaml").write_text(
        mission_text("hop/a", PLANT, (0.6, 0, 1.44), (0.6, 0.4, 1.44)))
    r = amplan("plan", missions, "-o", out, "--no-verify")
    assert r.returncode == 2 and "unique across all inputs" in r.stderr and not out.exists()


def test_unreachable_dask_scheduler_is_bad_input(tmp_path):
    (tmp_path / "a.yaml").write_text(mission_text("hop a", PLANT, (0.6, 0, 1.44), (0.6, 0.4, 1.44)))
    import socket

    with socket.socket() as s:  # a loopback port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = amplan("plan", tmp_path / "a.yaml", "-o", tmp_path / "out", "--no-verify",
               "--dask", f"tcp://127.0.0.1:{port}", timeout=120,
               env={"DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "2s"})
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert "cannot connect to the Dask scheduler" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()


def test_dask_local_cluster_gives_the_same_files(runs):
    distributed = pytest.importorskip("distributed")
    root, missions, _ = runs
    with distributed.LocalCluster(n_workers=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        r = amplan("plan", missions, "-o", root / "dask", "--no-verify", "--no-plots",
                   "--dask", cluster.scheduler_address, "--junit", root / "junit_dask.xml")
    assert r.returncode == 1, (r.stdout, r.stderr)
    assert f"dask {cluster.scheduler_address}" in r.stdout
    assert_same_outputs(root / "j1", root / "dask")
    assert not list((root / "dask").rglob(".*.tmp"))  # atomic writes left no temporary file
    junit = (root / "junit_dask.xml").read_text()
    assert junit.count("<testcase ") == 4 and junit.count("<failure ") == 1


# ------------------------------------------------------------------ verify and plots, in-process

def _invoke(args):
    from click.testing import CliRunner

    from amplan.cli import main

    return CliRunner().invoke(main, [str(a) for a in args])


# 10 µm tool RMS: no feedback controller meets it here (the setpoints are held for 0.05 s at
# 20 Hz while the tool moves at ~0.5 m/s: mm-level errors from the hold alone). The mission's
# feedforward `none` is overridden by --feedforward full. (At 10 Hz the optimal mode's 1 s hops
# miss the default 150 mm tool maximum: the hold alone costs centimetres.)
TIGHT = "verify:\n  feedforward: none\n  tool_rms_m: 1.0e-5\n"


def test_verify_then_plots_with_tracking_and_each_run_owns_its_folder(tmp_path):
    """The real verification (plant FMU) and plots, in-process. A failed verification exits 1,
    is named on stdout and in JUnit, and the plots get its tracking; every file names the plan.
    A rerun leaves only what it wrote: --no-plots removes the plots, --no-verify verify.json."""
    junitparser = pytest.importorskip("junitparser")
    text = mission_text("hop a", PLANT, (0.6, 0, 1.44), (0.6, 0.4, 1.44), rate=20)
    (tmp_path / "tight.yaml").write_text(text + TIGHT)
    (tmp_path / "a.yaml").write_text(text)
    out = tmp_path / "out"
    folder = out / "hop_a"
    r = _invoke(["plan", tmp_path / "tight.yaml", "-o", out, "--jobs", 1, "--feedforward",
                 "full", "--junit", tmp_path / "j.xml"])
    assert r.exit_code == 1, r.output
    rep = json.loads((folder / "verify.json").read_text())
    assert (rep["passed"], rep["feedforward"], rep["mission"]) == (False, "full", "hop a")
    # the rest is within the default tolerances, which the same plan meets below
    (why,) = rep["failures"]
    assert why.startswith("tool_rms_m ") and why.endswith(" m > 0.0000 m"), why
    assert rep["tool_rms_m"] > 1e-5
    assert "FAIL" in r.output and f"verification failed: {why}" in r.output
    plots = {p.name for p in (folder / "plots").glob("*.png")}
    assert {"tracking.png", "base.png", "joints.png"} <= plots  # tracking: from the verification
    digest = assert_one_set(folder)
    assert digest == json.loads((folder / "summary.json").read_text())["plan_sha256"]
    (suite,) = list(junitparser.JUnitXml.fromfile(str(tmp_path / "j.xml")))
    assert (suite.tests, suite.failures) == (1, 1)
    (case,) = list(suite)
    assert case.result[0].message == f"verification failed: {why}"
    assert case.result[0].type == "verify"

    # the default tolerances pass (full feedforward: the mission's default); --no-plots: the
    # previous plots are not left beside
    r = _invoke(["plan", tmp_path / "a.yaml", "-o", out, "--jobs", 1, "--no-plots"])
    assert r.exit_code == 0, r.output
    assert " pass " in r.output
    assert json.loads((folder / "verify.json").read_text())["passed"] is True
    assert not list((folder / "plots").glob("*.png"))
    # another mission file (the MCAP attaches it): another plan.mcap, which every file names
    assert assert_one_set(folder) not in (None, digest)

    r = _invoke(["plan", tmp_path / "a.yaml", "-o", out, "--jobs", 1, "--no-verify"])
    assert r.exit_code == 0, r.output
    assert not (folder / "verify.json").exists()
    assert "tracking.png" not in {p.name for p in (folder / "plots").glob("*.png")}
    assert (folder / "plots" / "base.png").exists()
    assert_one_set(folder)


def test_missing_verify_and_report_modules_are_skipped_with_a_warning(tmp_path, monkeypatch,
                                                                        caplog):
    monkeypatch.setitem(sys.modules, "amplan.verify.run", None)   # import raises ImportError
    monkeypatch.setitem(sys.modules, "amplan.report.plots", types.SimpleNamespace())  # no make_plots
    (tmp_path / "a.yaml").write_text(mission_text("hop a", PLANT, (0.6, 0, 1.44), (0.6, 0.4, 1.44)))
    with caplog.at_level("WARNING", logger="amplan.batch"):
        r = _invoke(["plan", tmp_path / "a.yaml", "-o", tmp_path / "out", "--jobs", 1])
    assert r.exit_code == 0, r.output
    text = caplog.text
    assert "amplan.verify.run.run_verify is not available" in text and "verification skipped" in text
    assert "amplan.report.plots.make_plots is not available" in text and "plots skipped" in text
    assert (tmp_path / "out" / "hop_a" / "plan.mcap").exists()
    assert not (tmp_path / "out" / "hop_a" / "verify.json").exists()


def test_run_mission_outcome_is_small_and_picklable(tmp_path):
    import pickle

    from amplan.batch import BatchOptions, run_mission
    from amplan.mission import load_missions

    (tmp_path / "a.yaml").write_text(mission_text("hop a", PLANT, (0.6, 0, 1.44), (0.6, 0.4, 1.44)))
    (m,) = load_missions(tmp_path / "a.yaml")
    o = run_mission(m, BatchOptions(output=tmp_path / "out", verify=False, plots=False,
                                    ship_files=True))
    assert not (tmp_path / "out").exists()  # shipped: nothing written by the worker
    assert set(o.files) == {"summary.json", "plan.mcap"}
    o2 = pickle.loads(pickle.dumps(o))
    assert (o2.name, o2.status, o2.exit_code, o2.verify_passed) == ("hop a", "ok", 0, None)
    assert [b[0] for b in o2.binding] == ["w1", "w2"] and o2.total_duration_s > 0
    assert {"plan_s", "write_s", "wall_s"} <= set(o2.timings)


def test_a_mission_folder_that_is_a_file_is_bad_input_and_nothing_is_planned(tmp_path):
    (tmp_path / "a.yaml").write_text(mission_text("hop a", PLANT, (0.6, 0, 1.44), (0.6, 0.4, 1.44)))
    (tmp_path / "b.yaml").write_text(mission_text("hop b", PLANT, (0.6, 0, 1.44), (0.6, 0.5, 1.44)))
    out = tmp_path / "out"
    out.mkdir()
    (out / "hop_a").write_text("not a folder")
    r = amplan("plan", tmp_path / "a.yaml", tmp_path / "b.yaml", "-o", out, "--no-verify")
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert f"error: {out / 'hop_a'}: expected a mission folder, found a file" in r.stderr
    assert "Traceback" not in r.stderr
    # nothing planned or written: not even hop b's folder, created for its lock, is left
    assert sorted(p.name for p in out.iterdir()) == ["hop_a"]
