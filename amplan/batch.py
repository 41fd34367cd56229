"""Batch planning: many missions, each independent, in this process, local worker processes or a
Dask cluster; the final table and the JUnit report.

One worker function, `run_mission(mission, options)`, does everything for one mission:

    plan → plan.mcap, summary.json (atomic) → verify (verify.json) → plots (with the tracking)

and returns a small picklable `MissionOutcome`. With `options.ship_files` false it writes into
`options.output/<safe_name>/` directly (this process, or local worker processes that share the
file system); with it true (Dask: the worker may run on another machine) it works in a temporary
folder and returns the files' bytes in the outcome, and `run_batch` writes them atomically where
the client runs. Either way the files are the same bytes.

A mission folder is always one consistent set (amplan.mission_folder): before the first file of
a mission is written, the previous run's files that would no longer match are removed, and each
file names the plan.mcap it belongs to. The client holds every mission folder's lock for the
whole batch (a folder in use by another run: FolderBusyError, exit 2). Local workers end when
the client does, however it ends (amplan.workers); SIGTERM raises `Terminated` (exit 143) in the
client, which ends its workers first, as on Ctrl-C.

Missions are independent: an infeasible mission, a failed verification or an unexpected error in
one mission never stops the others; the batch exit code is the worst mission's (0 ok,
1 infeasible / verification failed / error, 2 bad input).

`amplan.report.plots.make_plots` and `amplan.verify.run.run_verify` are optional: when they cannot be
imported, that step is skipped and the outcome carries a warning (the client logs it once).
"""
from __future__ import annotations

import importlib
import logging
import os
import socket
import tempfile
import threading
import time
import traceback
import xml.etree.ElementTree as ET
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable, Sequence

from .errors import AmplanError, InputError
from .text import xml_text

log = logging.getLogger(__name__)

# One mission at a time per process: Dask workers may run several tasks in threads of one
# process, and matplotlib's pyplot, CVXPY's canonicalisation caches and Pinocchio data are not
# meant to be shared between threads.
_LOCK = threading.Lock()


class BatchSetupError(InputError):
    """The batch cannot start (e.g. the Dask scheduler is unreachable). Exit code 2."""


@dataclass(frozen=True)
class BatchOptions:
    """What to do with each mission (the same for every mission of a batch).

    output: folder of the per-mission folders (outputs/<safe_name>/).
    mode: "optimal" | "presolve" | None (each mission's planner.mode).
    start_time_ns: MCAP time origin (ns). feedforward: verify's mode (None: the mission's).
    ship_files: return the files' bytes in the outcome instead of writing them (Dask).
    """

    output: Path = Path("outputs")
    mode: str | None = None
    planner: str = "flatness"     # "flatness" | "waypoint" (the Ruckig kinematic baseline)
    start_time_ns: int = 0
    toppra: bool = True
    verify: bool = True
    feedforward: str | None = None
    plots: bool = True
    ship_files: bool = False
    export_overrides: tuple = ()  # ((ExportOptions field, value), ...) over each mission's export


@dataclass(frozen=True)
class MissionOutcome:
    """The result of one mission, small and picklable.

    status: "ok" | "infeasible" | "error" (planning); verify_passed: True/False, None when
    verification did not run. exit_code: 0, 1 (infeasible, verify failed, error) or 2.
    binding: ((segment name, binding constraint), ...) in segment order; for an infeasible
    mission the last entry is (waypoint, constraint) of the failure. limiting: what limits the
    mission, 'constraint@segment' of its longest move (or of the failure). timings: seconds
    per step (plan_s, write_s, verify_s, plots_s) and wall_s (the whole mission). files:
    {relative path: bytes} when shipped, else None. warnings: steps skipped (optional module
    missing, plots failed). segment_table: the per-segment console table.
    """

    name: str
    safe_name: str
    file: str
    vehicle: str
    status: str
    exit_code: int
    total_duration_s: float | None = None
    binding: tuple[tuple[str, str], ...] = ()
    limiting: str = "-"
    verify_passed: bool | None = None
    verify_message: str = ""
    message: str = ""
    timings: dict = field(default_factory=dict)
    files: dict | None = field(default=None, repr=False)
    warnings: tuple[str, ...] = ()
    segment_table: str = ""

    @property
    def verify_verdict(self) -> str:
        """'pass' | 'FAIL' | '-' (not run)."""
        if self.verify_passed is None:
            return "-"
        return "pass" if self.verify_passed else "FAIL"



@dataclass(frozen=True)
class BatchResult:
    """Outcomes in the order the missions were given; wall_s the whole batch (s)."""

    outcomes: tuple[MissionOutcome, ...]
    wall_s: float
    where: str   # "in-process" | "N local processes" | "dask <address>"

    @property
    def exit_code(self) -> int:
        return max((o.exit_code for o in self.outcomes), default=0)


# ---------------------------------------------------------------------------------- the worker

def _optional(module: str, attr: str, warnings: list[str]):
    """amplan.<module>.<attr>, or None (and a warning) when it cannot be imported."""
    try:
        return getattr(importlib.import_module(f"amplan.{module}"), attr)
    except (ImportError, AttributeError) as e:
        warnings.append(f"amplan.{module}.{attr} is not available ({type(e).__name__}: {e}); "
                        f"{'verification' if module.startswith('verify') else 'plots'} skipped")
        return None


def _plan(mission, opts: BatchOptions):
    from .plan.planner import plan_mission

    if opts.planner == "waypoint":
        from .plan.waypoint_baseline import plan_waypoint_mission

        return plan_waypoint_mission(mission)
    return plan_mission(mission, mode=opts.mode, toppra=opts.toppra)


def _fields(res, timings: dict) -> dict:
    """The outcome's fields of a planned (or infeasible) mission."""
    from .report.summary import summary_dict, table

    fields: dict = {"status": res.status, "exit_code": 0 if res.status == "ok" else 1,
                    "segment_table": table(res), "timings": timings}
    binding = [(s.name, s.binding) for s in res.segments]
    if res.status != "ok":
        err = res.error
        binding.append((err.waypoint, err.constraint))
        fields.update(binding=tuple(binding), limiting=f"{err.constraint}@{err.waypoint}",
                      message=str(err))
    else:
        longest = max(res.segments, key=lambda s: s.T, default=None)
        limiting = f"{longest.binding}@{longest.name}" if longest is not None and longest.T > 0 \
            else "none"
        fields.update(binding=tuple(binding), limiting=limiting,
                      total_duration_s=summary_dict(res)["total_duration_s"])
    return fields


def _plan_into(mission, opts: BatchOptions, out: Path, warnings: list[str]) -> dict:
    """Plan one mission and replace its files in `out`, in amplan.mission_folder's order (the
    previous run's files that would no longer match are removed first; each new file names
    the new plan.mcap); returns the outcome's fields."""
    from .atomic import file_sha256, write_text
    from .export import write_mcap
    from .mission_folder import clear_for_new_plan
    from .report.summary import summary_json
    from .vehicle.model import VehicleModel

    timings: dict[str, float] = {}
    t = time.perf_counter()
    res = _plan(mission, opts)
    timings["plan_s"] = time.perf_counter() - t
    fields = _fields(res, timings)
    t = time.perf_counter()
    ok = res.status == "ok"
    clear_for_new_plan(out, keep_plan=ok)
    digest = None
    if ok:
        write_mcap(res.plan, VehicleModel(mission.vehicle), out / "plan.mcap",
                   start_time_ns=opts.start_time_ns, mission=mission,
                   options=replace(mission.export, **dict(opts.export_overrides)))
        digest = file_sha256(out / "plan.mcap")
    write_text(out / "summary.json", summary_json(res, plan_sha256=digest))
    timings["write_s"] = time.perf_counter() - t
    tracking = None
    if ok and opts.verify:
        tracking = _verify(mission, opts, out, fields, timings, warnings)
    if opts.plots:
        _plots(res, out / "plots", tracking, digest, timings, warnings)
    return fields


def _plots(res, folder: Path, tracking, digest: str | None, timings: dict,
           warnings: list[str]) -> None:
    make_plots = _optional("report.plots", "make_plots", warnings)
    if make_plots is None:
        return
    t = time.perf_counter()
    try:
        make_plots(res, folder, tracking=tracking, plan_sha256=digest)
    except Exception as e:  # plots are a by-product: never fail the mission for them
        log.debug("plots failed", exc_info=True)
        warnings.append(f"{res.mission.name}: plots failed ({type(e).__name__}: {e})")
    timings["plots_s"] = time.perf_counter() - t


def _verify(mission, opts: BatchOptions, out: Path, fields: dict, timings: dict,
            warnings: list[str]):
    """Run amplan.verify on out/plan.mcap (when the module exists); returns the tracking."""
    run_verify = _optional("verify.run", "run_verify", warnings)
    if run_verify is None:
        return None
    t = time.perf_counter()
    tracking = None
    try:
        vo = run_verify(out / "plan.mcap", out / "verify.json", mission=mission,
                        feedforward=opts.feedforward)
    except AmplanError as e:
        fields.update(verify_passed=False, verify_message=f"verification error: {e}", exit_code=1)
    else:
        tracking = vo.tracking
        fields.update(verify_passed=bool(vo.passed), exit_code=0 if vo.passed else 1,
                      verify_message=vo.message or _failures(vo.report))
    timings["verify_s"] = time.perf_counter() - t
    return tracking


def _failures(report: dict | None) -> str:
    if not isinstance(report, dict):
        return ""
    f = report.get("failures")
    if isinstance(f, list) and f:
        return "; ".join(str(x) for x in f)
    return "within tolerance" if report.get("passed") else "verification failed"


def _read_tree(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes()
            for p in sorted(root.rglob("*")) if p.is_file() and not p.name.startswith(".")}


def run_mission(mission, opts: BatchOptions) -> MissionOutcome:
    """Plan, write, verify and plot one mission (see the module docstring). Never raises for a
    problem of this mission: it is reported in the outcome (status, exit_code, message)."""
    with _LOCK:
        t0 = time.perf_counter()
        warnings: list[str] = []
        base = dict(name=mission.name, safe_name=mission.safe_name, file=str(mission.file),
                    vehicle=mission.vehicle.name)
        files = None
        try:
            if opts.ship_files:
                with tempfile.TemporaryDirectory(prefix="amplan-") as tmp:
                    out = Path(tmp) / mission.safe_name
                    fields = _plan_into(mission, opts, out, warnings)
                    files = _read_tree(out)
            else:
                fields = _plan_into(mission, opts, Path(opts.output) / mission.safe_name, warnings)
        except Exception as e:
            log.error("%s: %s: %s\n%s", mission.name, type(e).__name__, e, traceback.format_exc())
            fields = {"status": "error", "exit_code": 2 if isinstance(e, InputError) else 1,
                      "message": f"{type(e).__name__}: {e}", "timings": {}}
        timings = dict(fields.pop("timings"))
        timings["wall_s"] = time.perf_counter() - t0
        return MissionOutcome(**base, **fields, timings=timings, files=files,
                              warnings=tuple(warnings))


def _init_worker(level: int, lifeline) -> None:
    """A local worker process: end with the client (amplan.workers); logging as in the client
    (the parent's configuration is not inherited)."""
    from .workers import init_worker

    init_worker(lifeline)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s [%(processName)s]: %(message)s")
    for noisy in ("cvxpy", "matplotlib"):
        logging.getLogger(noisy).setLevel(max(level, logging.WARNING))
    # as amplan.cli: TOPPRA's own warnings are its numerical retries
    logging.getLogger("toppra").setLevel(logging.DEBUG if level <= logging.DEBUG else logging.ERROR)


# ---------------------------------------------------------------------------------- the client

def default_jobs() -> int:
    """CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _store(outcome: MissionOutcome, output: Path) -> MissionOutcome:
    """Write the shipped files of an outcome atomically under output/<safe_name>/, in the order
    that keeps the folder one consistent set (amplan.mission_folder.publish)."""
    if outcome.files is None:
        return outcome
    from .mission_folder import publish

    publish(Path(output) / outcome.safe_name, outcome.files)
    return replace(outcome, files=None)


def _crashed(mission, message: str) -> MissionOutcome:
    return MissionOutcome(mission.name, mission.safe_name, str(mission.file), mission.vehicle.name,
                          "error", 1, message=message)


def run_batch(missions: Sequence, opts: BatchOptions, *, jobs: int = 1,
              dask_address: str | None = None,
              on_done: Callable[[MissionOutcome, int, int], None] | None = None,
              log_level: int | None = None) -> BatchResult:
    """Run every mission; returns the outcomes in the given order.

    jobs: local worker processes (1: in this process). dask_address: a Dask scheduler
    (e.g. tcp://host:8786) to submit to instead. on_done(outcome, n_done, n_total) is called in
    this process as each mission finishes (in completion order). log_level: for local workers
    (default: this process's root level). Every mission folder is locked for the whole batch.
    Raises BatchSetupError when the cluster is unreachable, FolderBusyError (nothing planned or
    written) when another run holds a mission folder.
    """
    from .atomic import terminate_raises
    from .mission_folder import FolderLocks

    missions = list(missions)
    n = len(missions)
    results: list[MissionOutcome | None] = [None] * n
    t0 = time.perf_counter()
    done = 0
    seen: set[str] = set()

    def finish(i: int, outcome: MissionOutcome) -> None:
        nonlocal done
        outcome = _store(outcome, opts.output)
        for w in outcome.warnings:
            if w not in seen:
                seen.add(w)
                log.warning("%s", w)
        results[i] = outcome
        done += 1
        if on_done is not None:
            on_done(outcome, done, n)

    # SIGTERM (a CI runner's timeout) raises Terminated, exit status 143: the locks are released
    # and local workers ended on the way out, as on Ctrl-C
    with terminate_raises(), FolderLocks(Path(opts.output) / m.safe_name for m in missions):
        if dask_address:
            where = f"dask {dask_address}"
            _run_dask(missions, replace(opts, ship_files=True), dask_address, finish)
        elif jobs <= 1 or n <= 1:
            where = "in-process"
            for i, m in enumerate(missions):
                finish(i, run_mission(m, replace(opts, ship_files=False)))
        else:
            workers = min(jobs, n)
            where = f"{workers} local processes"
            level = logging.getLogger().getEffectiveLevel() if log_level is None else log_level
            _run_local(missions, replace(opts, output=Path(opts.output).resolve(),
                                         ship_files=False), workers, level, finish)
    return BatchResult(tuple(results), time.perf_counter() - t0, where)


def _run_local(missions, opts: BatchOptions, workers: int, level: int, finish) -> None:
    """The missions in `workers` local processes (amplan.workers: they end with this process;
    on Ctrl-C, SIGTERM or any error here they are ended, and waited for, before it propagates)."""
    from .workers import Lifeline, mp_context, start_servers, stop_forkserver

    ctx = mp_context()
    ex = None
    with Lifeline(ctx) as lifeline:
        try:
            start_servers(ctx)
            ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                     initializer=_init_worker, initargs=(level, lifeline.reader))
            futures = _submit_all(ex, missions, opts)
            for f in as_completed(futures):
                i = futures[f]
                try:
                    outcome = f.result()
                except BrokenProcessPool as e:
                    outcome = _crashed(missions[i], f"worker process died: {e}")
                finish(i, outcome)
        except BaseException:  # Ctrl-C, SIGTERM: end the workers (and do not start the queued)
            lifeline.cut()
            stop_forkserver()
            if ex is not None:
                ex.shutdown(wait=True, cancel_futures=True)
            raise
        ex.shutdown(wait=True)


def _submit_all(ex: ProcessPoolExecutor, missions, opts: BatchOptions) -> dict:
    """Submit every mission (the first submits start the workers: amplan.workers.
    starting_workers); returns {future: index}."""
    from .workers import in_worker, starting_workers

    futures = {}
    with starting_workers() as started:
        for i, m in enumerate(missions):
            futures[ex.submit(in_worker, run_mission, m, opts)] = i
            started()
    return futures


def _run_dask(missions, opts: BatchOptions, address: str, finish) -> None:
    try:
        from distributed import Client, as_completed as dask_completed
    except ImportError as e:
        raise BatchSetupError(f"--dask: the 'distributed' package is not installed ({e})") from None
    try:  # connect timeout: dask config distributed.comm.timeouts.connect (default 30 s;
        # environment DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT=5s)
        client = Client(address)
    except (OSError, TimeoutError, ValueError) as e:
        raise BatchSetupError(f"--dask: cannot connect to the Dask scheduler at {address}: "
                              f"{type(e).__name__}: {e}") from None
    with client:
        log.info("dask: %s, %d workers", address, len(client.scheduler_info().get("workers", {})))
        futures = {}
        for i, m in enumerate(missions):
            f = client.submit(run_mission, m, opts, pure=False,
                              key=f"amplan-{m.safe_name}-{os.getpid()}-{time.monotonic_ns()}")
            futures[f.key] = (i, f)
        for f in dask_completed([f for _, f in futures.values()]):
            i, _ = futures[f.key]
            try:
                outcome = f.result()
            except Exception as e:  # the task died on the worker (e.g. worker lost)
                outcome = _crashed(missions[i], f"dask task failed: {type(e).__name__}: {e}")
            finish(i, outcome)


# ---------------------------------------------------------------------------------- reporting

def outcome_line(o: MissionOutcome) -> str:
    """One line for the log: name, status, file, duration, what limits it, verdict, wall time."""
    dur = f"{o.total_duration_s:.2f} s" if o.total_duration_s is not None else "-"
    ver = "" if o.verify_passed is None else f", verify {o.verify_verdict}"
    return (f"{o.name}: {o.status}  ({o.file}) {dur}, {o.limiting}{ver}, "
            f"{o.timings.get('wall_s', 0.0):.1f} s wall")


def outcome_table(outcomes: Sequence[MissionOutcome]) -> str:
    """The final table: every mission with status, duration, binding constraint, verify verdict,
    wall time."""
    w = max([len("mission")] + [len(o.name) for o in outcomes])
    rows = [f"{'mission':{w}s}  {'status':10s} {'duration [s]':>12s}  {'binding':32s} "
            f"{'verify':6s} {'wall [s]':>8s}"]
    for o in outcomes:
        dur = f"{o.total_duration_s:12.3f}" if o.total_duration_s is not None else f"{'-':>12s}"
        rows.append(f"{o.name:{w}s}  {o.status:10s} {dur}  {o.limiting[:32]:32s} "
                    f"{o.verify_verdict:6s} {o.timings.get('wall_s', 0.0):8.2f}")
    return "\n".join(rows)


def failure_text(o: MissionOutcome) -> str | None:
    """Why a mission failed (None when it passed)."""
    if o.status == "infeasible":
        return o.message or "infeasible"
    if o.status == "error":
        return o.message or "error"
    if o.verify_passed is False:
        return f"verification failed: {o.verify_message or 'tolerance exceeded'}"
    return None


def junit_xml(outcomes: Sequence[MissionOutcome], wall_s: float | None = None,
              suite: str = "amplan.plan") -> bytes:
    """JUnit XML: one testsuite, one testcase per mission (classname amplan.<vehicle>, name the
    mission, time its wall time); <failure> for an infeasible mission or a failed verification
    (message: the reason), <error> for an unexpected error."""
    fails = sum(1 for o in outcomes if o.status != "error" and failure_text(o) is not None)
    errors = sum(1 for o in outcomes if o.status == "error")
    total = sum(o.timings.get("wall_s", 0.0) for o in outcomes) if wall_s is None else wall_s
    # attributes as the Jenkins xUnit schema (junit-10.xsd) allows them: no `skipped` on
    # testsuites, no `file` on testcase (the mission file is in system-out)
    attrs = {"tests": str(len(outcomes)), "failures": str(fails), "errors": str(errors),
             "time": f"{total:.3f}"}
    root = ET.Element("testsuites", {"name": "amplan", **attrs})
    ts = ET.SubElement(root, "testsuite", {
        "name": suite, **attrs, "skipped": "0", "hostname": socket.gethostname(),
        "timestamp": datetime.now(timezone.utc).replace(microsecond=0).isoformat()})
    for o in outcomes:
        tc = ET.SubElement(ts, "testcase", {"classname": f"amplan.{o.vehicle}", "name": o.name,
                                            "time": f"{o.timings.get('wall_s', 0.0):.3f}"})
        why = failure_text(o)
        if why is not None:
            why = xml_text(why)   # an exception's text may hold characters XML cannot
            kind = ("error" if o.status == "error" else
                    "infeasible" if o.status == "infeasible" else "verify")
            el = ET.SubElement(tc, "error" if o.status == "error" else "failure",
                               {"message": why, "type": kind})
            el.text = why
        out = [outcome_line(o)]
        if o.segment_table:
            out.append(o.segment_table)
        ET.SubElement(tc, "system-out").text = xml_text("\n".join(out) + "\n")
    ET.indent(root)
    return b'<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def write_junit(path: str | Path, result: BatchResult) -> Path:
    """Write the JUnit report of a batch atomically; returns the path."""
    from .atomic import write_bytes

    write_bytes(path, junit_xml(result.outcomes, result.wall_s))
    return Path(path)
