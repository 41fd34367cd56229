"""`make mutation`: mutation testing of amplan's core modules with mutmut (not part of `make test`).

    .venv/bin/python tests/mutation.py [MODULE ...] [--budget SECONDS] [--children N] [--report]

MODULE is one of the keys of MODULES (default: all). Each module is run in its own work directory
`mutants/<module>/` (links to amplan/, tests/, plants/, tasks/, docs/ and a generated
pyproject.toml whose [tool.mutmut] mutates only that module's file and selects only that
module's tests): mutmut forks
one process per mutant from a warm pytest session and runs, of the module's test selection, only
the tests that execute the mutated function (mutmut's call map), fastest first, up to the first
failure. Every module's result is read back with `mutmut results --all true` and summarized in
outputs/mutation/score.json and outputs/mutation/survivors.txt:

    score = killed / (killed + survived)      (timeouts count as killed, mutants no selected
                                                test executes as survived; not yet run: left out)

--budget stops a module's run after that many seconds (what was not run is reported as not
checked). mutmut keeps every verdict in mutants/<module>/mutants/ (a changed function's mutants
are made anew): a rerun checks the mutants not yet run, then the survivors again, so the next
`make mutation` goes on where a budget stopped.
"""
from __future__ import annotations

import argparse
import fnmatch
import json
import subprocess
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MUTMUT = [sys.executable, "-m", "mutmut"]
LINKED = ["amplan", "tests", "plants", "tasks", "docs"]


@dataclass(frozen=True)
class Module:
    files: tuple[str, ...]        # what mutmut mutates
    patterns: tuple[str, ...]     # which of its mutants are run (x_<function>, xǁClassǁ<method>)
    tests: tuple[str, ...]        # the module's test selection (pytest arguments)


# Each selection: the tests written against that module, fast enough to be run once per mutant
# (the planner's end-to-end tests also execute these modules, but cost seconds per mutant).
MODULES = {
    "atomic": Module(("amplan/atomic.py",), ("amplan.atomic.*",), ("tests/test_atomic.py",)),
    "junit": Module(("amplan/batch.py",),
                    ("amplan.batch.x_junit_xml__mutmut_*", "amplan.batch.x_failure_text__mutmut_*",
                     "amplan.batch.x_write_junit__mutmut_*"), ("tests/test_junit.py",)),
    "compare": Module(("amplan/report/compare.py",), ("amplan.report.compare.*",),
                      ("tests/test_compare.py", "tests/test_compare_rules.py")),
    "ros": Module(("amplan/export/ros.py",), ("amplan.export.ros.*",),
                  ("tests/test_export.py", "tests/test_export_px4.py")),
    "toppra_bound": Module(("amplan/plan/toppra_bound.py",), ("amplan.plan.toppra_bound.*",),
                           ("tests/test_toppra_bound.py",)),
    "vehicle_loader": Module(("amplan/vehicle/loader.py",), ("amplan.vehicle.loader.*",),
                             ("tests/test_vehicle.py", "tests/test_joint_limits.py")),
    "mission_loader": Module(("amplan/mission/loader.py",), ("amplan.mission.loader.*",),
                             ("tests/test_mission.py",
                              # the two Hypothesis properties: 2 s each, per surviving mutant
                              "--deselect", "tests/test_mission.py::test_safe_name_property",
                              "--deselect", "tests/test_mission.py::"
                              "test_random_invalid_edit_is_reported_on_its_field")),
    "flatness": Module(("amplan/dynamics/flatness.py",), ("amplan.dynamics.flatness.*",),
                       ("tests/test_flatness.py",)),
    "constraints": Module(("amplan/plan/constraints.py",), ("amplan.plan.constraints.*",),
                          ("tests/test_constraints.py",)),
    "temporal": Module(("amplan/plan/temporal.py",), ("amplan.plan.temporal.*",),
                       ("tests/test_temporal.py", "tests/test_temporal_search.py")),
}
# Detected: a test failed, or the mutant made the test process hang (timeout), crash (segfault)
# or end by a signal it should have deferred ("suspicious": an unknown exit status; "interrupted":
# pytest stopped by a KeyboardInterrupt — the atomic-write tests send SIGINT/SIGTERM to
# themselves, and a mutant that does not defer them ends the run that way).
KILLED = {"killed", "timeout", "caught by type check", "segfault", "suspicious",
          "check was interrupted by user"}
SURVIVED = {"survived", "no tests"}


def workdir(key: str) -> Path:
    """mutants/<key>/: links to the sources and tests, and the module's own mutmut config."""
    mod = MODULES[key]
    wd = ROOT / "mutants" / key
    wd.mkdir(parents=True, exist_ok=True)
    for name in LINKED:
        link = wd / name
        if not link.is_symlink():
            link.symlink_to(ROOT / name)
    pytest_opts = '[tool.pytest.ini_options]\ntestpaths = ["tests"]\naddopts = "-q"\n\n'
    cfg = {"source_paths": ["amplan"], "only_mutate": list(mod.files),
           "also_copy": ["plants", "tasks", "docs"], "use_git_change_detection": False,
           "pytest_add_cli_args": ["-p", "no:cacheprovider", "-q", "-x"],
           "pytest_add_cli_args_test_selection": list(mod.tests)}
    text = pytest_opts + "[tool.mutmut]\n" + "".join(
        f"{k} = {json.dumps(v)}\n" for k, v in cfg.items())
    path = wd / "pyproject.toml"
    if not path.exists() or path.read_text() != text:
        path.write_text(text)
    return wd


def results(key: str) -> dict[str, str]:
    """Every mutant's status, from the module's mutmut cache."""
    wd = workdir(key)
    if not (wd / "mutants").exists():
        return {}
    out = subprocess.run(MUTMUT + ["results", "--all", "true"], cwd=wd, capture_output=True,
                         text=True, check=True).stdout
    got = {}
    for line in out.splitlines():
        name, sep, status = line.strip().rpartition(": ")
        if sep:
            got[name] = status
    return got


def select(statuses: dict[str, str], patterns: tuple[str, ...]) -> dict[str, str]:
    return {k: v for k, v in statuses.items() if any(fnmatch.fnmatchcase(k, p) for p in patterns)}


def _mutmut_run(key: str, names: list[str], children: int, log, budget: float | None) -> bool:
    """One `mutmut run` in the module's work directory; False when the budget ran out."""
    cmd = MUTMUT + ["run", "--max-children", str(children), *names]
    proc = subprocess.Popen(cmd, cwd=workdir(key), stdout=log, stderr=subprocess.STDOUT)
    try:
        proc.wait(timeout=budget)
    except subprocess.TimeoutExpired:
        proc.terminate()
        proc.wait()
        return False
    if proc.returncode:   # e.g. the selected tests fail without mutants: nothing to run
        raise SystemExit(f"mutmut exited with {proc.returncode}: see {log.name}")
    return True


def run_module(key: str, budget: float | None, children: int) -> float:
    """The mutants not yet run (mutmut without names: its cache is kept), then the survivors
    again (tests written since may kill them). A module with name patterns (the JUnit
    functions of batch.py) is run whole by its patterns."""
    t0 = time.monotonic()
    mod = MODULES[key]
    print(f"== {key}: {' '.join(mod.files)} with {' '.join(mod.tests)}", flush=True)
    path = ROOT / "outputs" / "mutation" / f"{key}.log"
    path.parent.mkdir(parents=True, exist_ok=True)
    whole = all(p.endswith(".*") for p in mod.patterns)
    with open(path, "wb") as log:
        done = _mutmut_run(key, [] if whole else list(mod.patterns), children, log, budget)
        if done and whole:
            left = None if budget is None else budget - (time.monotonic() - t0)
            again = sorted(k for k, v in select(results(key), mod.patterns).items()
                           if v in SURVIVED)
            if again and (left is None or left > 0):
                done = _mutmut_run(key, again, children, log, left)
    if not done:
        print(f"   budget of {budget:.0f} s reached: the rest stays unchecked", flush=True)
    return time.monotonic() - t0


def summary(keys: list[str], seconds: dict[str, float]) -> dict:
    rows = {}
    for key in keys:
        mine = select(results(key), MODULES[key].patterns)
        c = Counter(mine.values())
        killed = sum(c[s] for s in KILLED)
        survived = sum(c[s] for s in SURVIVED)
        rows[key] = {"mutants": len(mine), "killed": killed, "survived": survived,
                     "not_checked": c["not checked"],
                     "score": round(killed / (killed + survived), 4) if killed + survived else None,
                     "seconds": round(seconds.get(key, 0.0), 1),
                     "survivors": sorted(k for k, v in mine.items() if v in SURVIVED)}
    k = sum(r["killed"] for r in rows.values())
    s = sum(r["survived"] for r in rows.values())
    return {"modules": rows, "killed": k, "survived": s,
            "score": round(k / (k + s), 4) if k + s else None}


def report(res: dict) -> list[str]:
    """Print the table; the survivors' lines for survivors.txt."""
    lines = []
    print(f"{'module':16s} {'mutants':>8s} {'killed':>7s} {'survived':>9s} {'unchecked':>10s} "
          f"{'score':>7s} {'s':>7s}")
    for key, r in res["modules"].items():
        score = f"{100 * r['score']:.1f}%" if r["score"] is not None else "-"
        print(f"{key:16s} {r['mutants']:8d} {r['killed']:7d} {r['survived']:9d} "
              f"{r['not_checked']:10d} {score:>7s} {r['seconds']:7.0f}")
        lines += [f"{key}: {name}" for name in r["survivors"]]
    total = f"{100 * res['score']:.1f}%" if res["score"] is not None else "-"
    print(f"{'all':16s} {'':8s} {res['killed']:7d} {res['survived']:9d} {'':10s} {total:>7s}")
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("modules", nargs="*", metavar="MODULE", help=", ".join(MODULES))
    ap.add_argument("--budget", type=float, default=None, help="seconds per module")
    ap.add_argument("--children", type=int, default=2, help="mutants run in parallel")
    ap.add_argument("--report", action="store_true", help="only summarize the cached results")
    a = ap.parse_args()
    unknown = [m for m in a.modules if m not in MODULES]
    if unknown:
        ap.error(f"unknown module {unknown[0]!r}: expected one of {', '.join(MODULES)}")
    keys = a.modules or list(MODULES)
    seconds = {} if a.report else {k: run_module(k, a.budget, a.children) for k in keys}
    res = summary([k for k in MODULES if (ROOT / "mutants" / k / "mutants").exists()], seconds)
    out = ROOT / "outputs" / "mutation"
    out.mkdir(parents=True, exist_ok=True)
    (out / "score.json").write_text(json.dumps(res, indent=2) + "\n")
    (out / "survivors.txt").write_text("\n".join(report(res)) + "\n")
    print(f"survivors: {out / 'survivors.txt'} (in mutants/<module>/: mutmut show NAME)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
