"""`amplan compare BASELINE NEW`: regressions (exit 1) in status, durations, margins, tracking
errors and missing missions; improvements reported (exit 0); unreadable inputs exit 2.

The baseline is a real `amplan plan` output (two small missions); the "new" runs are copies with
summary.json / verify.json edited."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from conftest import ROOT
from test_batch import PLANT, mission_text


@pytest.fixture(scope="module")
def baseline(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("compare")
    (root / "a.yaml").write_text(mission_text("hop a", PLANT, (0.6, 0.0, 1.44), (0.6, 0.4, 1.44)))
    (root / "b.yaml").write_text(mission_text("hop b", PLANT, (0.6, 0.0, 1.44), (0.6, 0.3, 1.5)))
    from amplan.cli import main

    r = CliRunner().invoke(main, ["plan", str(root / "a.yaml"), str(root / "b.yaml"), "-o",
                                  str(root / "base"), "--no-verify", "--no-plots", "--jobs", "1"])
    assert r.exit_code == 0, r.output
    for safe in ("hop_a", "hop_b"):  # verify.json as amplan verify writes it (the fields compared)
        (root / "base" / safe / "verify.json").write_text(json.dumps({
            "schema": "amplan.verify/1", "passed": True, "tool_rms_m": 0.010, "tool_max_m": 0.030,
            "base_rms_m": 0.008, "base_max_m": 0.02, "failures": []}))
    return root / "base"


@pytest.fixture
def new(baseline, tmp_path) -> Path:
    dst = tmp_path / "new"
    shutil.copytree(baseline, dst)
    return dst


def edit(path: Path, fn) -> None:
    d = json.loads(path.read_text())
    fn(d)
    path.write_text(json.dumps(d, indent=2))


def compare(a, b, *extra):
    from amplan.cli import main

    return CliRunner().invoke(main, ["compare", str(a), str(b), *map(str, extra)])


def rows(output: str) -> list[list[str]]:
    """Table rows as [mission, metric words..., baseline, new, verdict, detail...]."""
    return [ln.split() for ln in output.splitlines() if ln.startswith("hop_")]


def row(output: str, mission: str, metric: str) -> str:
    hits = [ln for ln in output.splitlines()
            if ln.startswith(mission + " ") and f" {metric} " in ln]
    assert len(hits) == 1, (metric, output)
    return hits[0]


def test_identical_folders_exit_0(baseline, new):
    r = compare(baseline, new)
    assert r.exit_code == 0, r.output
    assert "no differences beyond the tolerance" in r.output
    assert "2 missions: 0 with regressions" in r.output and r.output.rstrip().endswith("OK")


def test_slower_mission_is_a_regression_naming_mission_and_metric(baseline, new):
    def slower(d):
        d["total_duration_s"] = round(d["total_duration_s"] * 1.10, 3)
        d["segments"][0]["duration_s"] = round(d["segments"][0]["duration_s"] * 1.20, 3)

    edit(new / "hop_a" / "summary.json", slower)
    r = compare(baseline, new)
    assert r.exit_code == 1, r.output
    assert "regression" in row(r.output, "hop_a", "total_duration_s")
    assert "+10.0%" in row(r.output, "hop_a", "total_duration_s")
    line = row(r.output, "hop_a", "segment w1 duration_s")
    assert "regression" in line and "+20.0%" in line
    assert not [x for x in rows(r.output) if x[0] == "hop_b"]
    assert "1 with regressions (hop_a)" in r.output and r.output.rstrip().endswith("REGRESSION")


def test_rtol_decides_and_faster_is_an_improvement(baseline, new):
    edit(new / "hop_a" / "summary.json",
         lambda d: d.update(total_duration_s=round(d["total_duration_s"] * 1.01, 3)))
    assert compare(baseline, new).exit_code == 0
    r = compare(baseline, new, "--rtol", "0.001")
    assert r.exit_code == 1 and "regression" in row(r.output, "hop_a", "total_duration_s")
    edit(new / "hop_b" / "summary.json",
         lambda d: d.update(total_duration_s=round(d["total_duration_s"] * 0.8, 3)))
    r = compare(baseline, new)
    assert r.exit_code == 0, r.output
    assert "improvement" in row(r.output, "hop_b", "total_duration_s")
    assert "-20.0%" in row(r.output, "hop_b", "total_duration_s")


def test_ok_to_infeasible_is_a_regression(baseline, new):
    def infeasible(d):
        d["status"] = "infeasible"
        d["infeasible"] = {"waypoint": "w2", "constraint": "joint_torque",
                           "detail": "violated even at T = 600 s"}

    edit(new / "hop_b" / "summary.json", infeasible)
    r = compare(baseline, new)
    assert r.exit_code == 1, r.output
    line = row(r.output, "hop_b", "status")
    assert "ok" in line and "infeasible" in line and "regression" in line
    assert "waypoint 'w2': joint_torque" in line
    # the other way round it is an improvement
    assert "improvement" in row(compare(new, baseline).output, "hop_b", "status")
    assert compare(new, baseline).exit_code == 0


def test_lower_or_negative_margin_is_a_regression(baseline, new):
    seg = json.loads((baseline / "hop_a" / "summary.json").read_text())["segments"][1]
    name = next(k for k, v in seg["margins"].items() if v is not None and v > 0.2)

    def lower(d):
        d["segments"][1]["margins"][name] -= 0.05

    edit(new / "hop_a" / "summary.json", lower)
    r = compare(baseline, new)
    assert r.exit_code == 1, r.output
    line = row(r.output, "hop_a", f"segment w2 margin {name}")
    assert "regression" in line and "dropped by 0.050" in line
    # a drop within rtol is not
    edit(new / "hop_a" / "summary.json", lambda d: d["segments"][1]["margins"].update(
        {name: seg["margins"][name] - 0.01}))
    assert compare(baseline, new).exit_code == 0
    # a small margin that becomes negative is
    binding = seg["binding_constraint"]
    edit(new / "hop_a" / "summary.json",
         lambda d: d["segments"][1]["margins"].update({binding: -0.005}))
    r = compare(baseline, new)
    assert r.exit_code == 1
    assert "now negative" in row(r.output, "hop_a", f"segment w2 margin {binding}")


def test_tracking_errors_and_verification_from_verify_json(baseline, new):
    edit(new / "hop_a" / "verify.json", lambda d: d.update(tool_rms_m=0.015))
    r = compare(baseline, new)
    assert r.exit_code == 1, r.output
    line = row(r.output, "hop_a", "verify tool_rms_m")
    assert "regression" in line and "+50.0%" in line
    edit(new / "hop_b" / "verify.json", lambda d: d.update(
        passed=False, base_rms_m=0.1, failures=["base_rms_m 0.1000 m > 0.0500 m"]))
    r = compare(baseline, new)
    assert "regression" in row(r.output, "hop_b", "verify passed")
    assert "base_rms_m 0.1000 m > 0.0500 m" in row(r.output, "hop_b", "verify passed")
    assert "regression" in row(r.output, "hop_b", "verify base_rms_m")
    # verify.json only in the baseline: reported, not a regression
    (new / "hop_a" / "verify.json").unlink()
    (new / "hop_b" / "verify.json").unlink()
    r = compare(baseline, new)
    assert r.exit_code == 0, r.output
    assert "not verified in the new run" in row(r.output, "hop_a", "verify.json")


def test_missing_mission_is_a_regression_and_a_new_one_is_reported(baseline, new):
    shutil.rmtree(new / "hop_b")
    r = compare(baseline, new)
    assert r.exit_code == 1, r.output
    assert "missing" in row(r.output, "hop_b", "mission") and "regression" in r.output
    r = compare(new, baseline)
    assert r.exit_code == 0, r.output
    assert "new mission (ok)" in row(r.output, "hop_b", "mission")


@pytest.mark.parametrize("breakage, needle", [
    ("no_folder", "no such folder"),
    ("bad_json", "invalid JSON"),
    ("wrong_schema", "schema: expected 'amplan.summary/1'"),
    ("empty", "found none"),
])
def test_unreadable_inputs_exit_2(baseline, new, breakage, needle):
    target = new
    if breakage == "no_folder":
        target = new.parent / "nowhere"
    elif breakage == "bad_json":
        (new / "hop_a" / "summary.json").write_text("{\n  \"schema\": ")
    elif breakage == "wrong_schema":
        edit(new / "hop_a" / "summary.json", lambda d: d.update(schema="other/1"))
    elif breakage == "empty":
        shutil.rmtree(new)
        new.mkdir()
    r = compare(baseline, target)
    assert r.exit_code == 2, r.output
    assert needle in r.output and "Traceback" not in r.output


def test_compare_through_the_command_line(baseline, new):
    """The installed entry point, as CI runs it."""
    edit(new / "hop_a" / "summary.json",
         lambda d: d.update(total_duration_s=round(d["total_duration_s"] * 1.5, 3)))
    r = subprocess.run([sys.executable, "-m", "amplan.cli", "compare", str(baseline), str(new)],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 1, (r.stdout, r.stderr)
    assert "hop_a" in r.stdout and "total_duration_s" in r.stdout


@pytest.mark.parametrize("where,field,value", [
    ("summary", "total_duration_s", "9999"), ("summary", "total_duration_s", float("nan")),
    ("summary", "segments[0].margins.body_rate", "abc"),
    ("summary", "segments[0].margins.body_rate", float("nan")),
    ("summary", "segments[0].duration_s", True), ("verify", "tool_rms_m", "0.01"),
    ("verify", "tool_max_m", float("inf")), ("verify", "passed", "yes"),
])
def test_wrongly_typed_values_are_schema_errors_not_no_difference(baseline, new, where, field,
                                                                  value):
    """Issue 14: a duration written as a string or NaN (json.dumps writes NaN) compared as
    'no differences, OK'. It is bad input: exit 2 naming the file and the field."""
    path = new / "hop_a" / f"{where}.json"

    def put(d):
        keys = field.replace("[0]", ".0").split(".")
        for k in keys[:-1]:
            d = d[int(k)] if k.isdigit() else d[k]
        d[keys[-1]] = value

    edit(path, put)
    r = compare(baseline, new)
    assert r.exit_code == 2, r.output
    assert f"{path}: {field}: expected" in r.output, r.output

# every quantity the README lists as a regression when it grows: (file, path to the value)
GROWING = [("summary.json", ("total_duration_s",)), ("summary.json", ("move_duration_s",)),
           ("summary.json", ("segments", 1, "duration_s")), ("verify.json", ("tool_rms_m",)),
           ("verify.json", ("tool_max_m",)), ("verify.json", ("base_rms_m",))]


def _metric(path) -> str:
    if path[0] == "segments":
        return "segment w2 duration_s"
    return path[0]


@pytest.mark.parametrize("file, path", GROWING, ids=[p[-1] for _, p in GROWING])
def test_each_listed_metric_is_checked_both_ways(baseline, new, file, path):
    """Each metric alone: +5 % (beyond rtol 2 %) is a regression naming it, −5 % an
    improvement, +1 % nothing (within rtol)."""
    from amplan.report.compare import IMPROVEMENT, REGRESSION, compare_dirs

    target = new / "hop_a" / file
    base = json.loads(target.read_text())
    v = base
    for p in path:
        v = v[p]
    metric = ("verify " if file == "verify.json" else "") + _metric(path)

    def scaled(factor):
        def fn(d):
            x = d
            for p in path[:-1]:
                x = x[p]
            x[path[-1]] = v * factor
        edit(target, fn)
        return compare_dirs(baseline, new)

    for factor, kind in ((1.05, REGRESSION), (0.95, IMPROVEMENT), (1.01, None)):
        got = [(c.mission, c.metric, c.kind) for c in scaled(factor).changes]
        want = [("hop_a", metric, kind)] if kind else []
        assert got == want, (factor, got)
