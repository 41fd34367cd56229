"""amplan command line: parse, call, print, exit code (0 ok, 1 infeasible/failed, 2 bad input)."""
from __future__ import annotations

import os
import signal
import threading


def _quit_early(signum, frame) -> None:
    """Ctrl-C before a command has started (importing this module takes about half a second,
    then click parses the arguments): nothing is written yet, so exit 130 without a traceback."""
    os.write(2, b"interrupted\n")
    raise SystemExit(130)


def _early_interrupts(on: bool) -> None:
    """Install (on) or remove `_quit_early` as the SIGINT handler, in place of Python's default
    only (never over an application's own handler), from the main thread only."""
    if threading.current_thread() is not threading.main_thread():
        return
    current = signal.getsignal(signal.SIGINT)
    if on and current is signal.default_int_handler:
        signal.signal(signal.SIGINT, _quit_early)
    elif not on and current is _quit_early:
        signal.signal(signal.SIGINT, signal.default_int_handler)


_early_interrupts(True)

# small LAPACK calls are several times slower with a thread pool on a busy 2-core machine; set
# before numpy is first imported (worker processes inherit it)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import contextlib
import logging
import sys
import textwrap
from pathlib import Path

import click

from . import __version__
from .atomic import Terminated
from .console import echo
from .errors import AmplanError, InputError

log = logging.getLogger("amplan")


def _fail_input(e: InputError) -> None:
    for line in str(e).splitlines():
        echo(f"error: {line}", err=True)
    sys.exit(2)


class _Main(click.Group):
    def main(self, *args, **kwargs):
        _early_interrupts(True)   # while click parses; `plan` and the group callback take over
        try:
            return super().main(*args, **kwargs)
        finally:
            _early_interrupts(False)


@click.group(cls=_Main, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="amplan")
@click.option("-v", "--verbose", count=True, help="More log output (-v info, -vv debug).")
@click.option("-q", "--quiet", is_flag=True, help="Only errors.")
def main(verbose: int, quiet: bool) -> None:
    """amplan — flatness-based kinodynamic planner for aerial manipulators.

    \b
    Examples:
      amplan plan tasks/recon_4dof.yaml            # plan, export MCAP, verify
      amplan check tasks/pick_place_3dof.yaml      # validate and run IK only
      amplan vehicle plants/am4dof_camera.yaml     # mass properties and hover inputs
    """
    if click.get_current_context().invoked_subcommand != "plan":
        _early_interrupts(False)   # `plan` handles Ctrl-C itself (exit 130)
    level = logging.ERROR if quiet else [logging.WARNING, logging.INFO, logging.DEBUG][min(verbose, 2)]
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    for noisy in ("cvxpy", "matplotlib"):
        logging.getLogger(noisy).setLevel(max(level, logging.WARNING))
    # TOPPRA's own warnings are its numerical retries (amplan reports a failed cross-check)
    logging.getLogger("toppra").setLevel(logging.DEBUG if verbose >= 2 else logging.ERROR)


def _check_writable(path: str, option: str) -> None:
    """InputError unless a file can be created at `path` (tried: a probe file in its folder)."""
    import tempfile

    p = Path(path)
    if p.is_dir():
        raise InputError(f"{path}: {option}: expected a file path, found a directory")
    folder = p.parent
    while not folder.exists() and folder != folder.parent:  # made when the report is written
        folder = folder.parent
    if not folder.is_dir():
        raise InputError(f"{path}: {option}: expected a file in a folder, found a file {folder}")
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".probe", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise InputError(f"{path}: {option}: expected a writable folder, found {folder} "
                         f"({e.strerror or e})") from None


def _plan_inputs(missions, output: str, start_time: int, junit: str | None):
    """The missions of `amplan plan`, after every argument check (InputError otherwise)."""
    from .export.ros import MAX_STAMP_NS

    if not 0 <= start_time <= MAX_STAMP_NS:
        raise InputError(f"--start-time: expected an integer in [0, {MAX_STAMP_NS}] ns (ROS "
                         f"time: int32 seconds), found {start_time}")
    if junit:
        _check_writable(junit, "--junit")
    loaded = _load_all(missions)
    if Path(output).exists() and not Path(output).is_dir():
        raise InputError(f"{output}: -o/--output: expected a folder, found a file")
    return loaded


def _load_all(paths: tuple[str, ...]):
    from .mission import load_missions

    missions, problems = [], []
    for p in paths:
        path = Path(p)
        files = sorted(path.glob("*.yaml")) if path.is_dir() else [path]
        if path.is_dir() and not files:
            problems.append(f"{path}: expected a folder of mission files (*.yaml), found none")
        for f in files:
            try:
                missions.extend(load_missions(f))
            except InputError as e:
                problems.extend(e.problems or [str(e)])
    names = {}
    for m in missions:
        if m.safe_name in names:
            problems.append(f"{m.file}:{m.line or 1}: name: expected a mission name unique across "
                            f"all inputs, found '{m.name}' also in {names[m.safe_name]}")
        names[m.safe_name] = m.file
    if problems:
        raise InputError("\n".join(str(p) for p in problems))
    return missions


@main.command()
@click.argument("missions", nargs=-1, required=True, type=click.Path())
@click.option("-o", "--output", default="outputs", show_default=True, type=click.Path(),
              help="Output folder; each mission writes OUTPUT/<mission>/.")
@click.option("--mode", type=click.Choice(["optimal", "presolve"]), default=None,
              help="Temporal/spatial mode (default: the mission's planner.mode, else optimal).")
@click.option("--planner", type=click.Choice(["flatness", "waypoint"]), default="flatness",
              show_default=True,
              help="flatness (this planner) or waypoint (Ruckig kinematic baseline, no dynamics).")
@click.option("--no-verify", is_flag=True, help="Skip the FMU co-simulation check.")
@click.option("--feedforward", type=click.Choice(["none", "velocity", "full"]), default=None,
              help="Feedforward of the verification (default: the mission's verify.feedforward).")
@click.option("--no-plots", is_flag=True, help="Do not write plots/*.png.")
@click.option("--no-toppra", is_flag=True, help="Skip the TOPPRA cross-check.")
@click.option("--start-time", default="0", show_default=True, metavar="NS|now",
              help="Time of plan.mcap's first message, ns since an epoch you choose (0 to "
                   "2147483647999999999: ROS time's int32 seconds); 'now': the current system "
                   "time (files then differ between reruns).")
@click.option("--lead-in", "lead_in", type=float, default=None, metavar="S",
              help="Hover at the start pose with the offboard heartbeat before the mission "
                   "(default: the mission's export.lead_in_s, else 3 s).")
@click.option("--tail", "tail", type=float, default=None, metavar="S",
              help="Hold at the final pose after the mission (default: export.tail_s, else 3 s).")
@click.option("--px4", "px4", type=click.Choice(["v1.14", "v1.15", "v1.16"]), default=None,
              help="PX4 release whose px4_msgs layout is written (default: export.px4, else "
                   "v1.16, also right for v1.17, v1.18, main).")
@click.option("--px4-timestamp", "px4_timestamp", type=click.Choice(["zero", "stamp"]),
              default=None, help="PX4 timestamp fields: zero (PX4 stamps on arrival; default) or "
                                 "stamp (the header stamp in µs).")
@click.option("-j", "--jobs", type=click.IntRange(min=1), default=None,
              help="Missions planned in parallel worker processes (default: number of CPUs; "
                   "1 = in this process).")
@click.option("--dask", "dask_address", metavar="ADDRESS", default=None,
              help="Submit the missions to this Dask scheduler (e.g. tcp://host:8786) instead of "
                   "local processes; files are written here.")
@click.option("--junit", type=click.Path(dir_okay=False), default=None,
              help="Write a JUnit XML report (one testcase per mission) to this file.")
def plan(**options):
    """Plan MISSIONS (files, folders of *.yaml, files holding `missions:` lists).

    Per mission: OUTPUT/<mission>/summary.json, plan.mcap, verify.json (unless --no-verify) and
    plots/*.png (unless --no-plots). Missions are independent: one infeasible mission does not
    stop the others. Exit code: the worst mission's (0 ok, 1 infeasible or failing
    verification, 2 bad input — then nothing is planned or written).

    \b
    Examples:
      amplan plan tasks/ -j 2 --junit outputs/junit.xml
      amplan plan tasks/recon_4dof.yaml --no-verify --no-plots
      amplan plan tasks/ --dask tcp://scheduler:8786
    """
    try:
        _early_interrupts(False)   # from here Ctrl-C raises KeyboardInterrupt (amplan.atomic
        # defers it while a file is written; local workers are ended before it propagates)
        _plan(**options)
    except KeyboardInterrupt:
        echo("interrupted: each mission folder holds one consistent set of the files written "
             "so far (atomic writes)", err=True)
        # everything is released by now (locks, workers, temporaries). Not sys.exit: CPython
        # ends with SIGINT instead of 130 when the KeyboardInterrupt was raised inside code an
        # extension ran through PyRun_* (its "unhandled keyboard interrupt" flag), seen once in CI
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(130)
    except Terminated as e:   # SIGTERM, SIGHUP (amplan.atomic)
        echo(f"terminated by signal {e.signum}: each mission folder holds one consistent set of "
             f"the files written so far (atomic writes)", err=True)
        raise


def _plan(missions, output, mode, planner, no_verify, feedforward, no_plots, no_toppra, start_time,
          lead_in, tail, px4, px4_timestamp, jobs, dask_address, junit) -> None:
    """`plan` without its Ctrl-C handling."""
    from .batch import BatchOptions, default_jobs, failure_text, outcome_line, outcome_table, \
        run_batch, write_junit
    from .export.options import export_overrides, parse_start_time

    try:
        start_ns = parse_start_time(start_time)
        overrides = export_overrides(lead_in=lead_in, tail=tail, px4=px4,
                                     px4_timestamp=px4_timestamp)
        loaded = _plan_inputs(missions, output, start_ns, junit)
    except InputError as e:
        _fail_input(e)
    opts = BatchOptions(output=Path(output), mode=mode, planner=planner, start_time_ns=start_ns,
                        toppra=not no_toppra, verify=not no_verify, feedforward=feedforward,
                        plots=not no_plots, export_overrides=overrides)
    level = logging.getLogger().getEffectiveLevel()
    quiet, verbose = level >= logging.ERROR, level <= logging.INFO
    bar = None
    if not quiet and sys.stderr.isatty() and len(loaded) > 1:
        bar = click.progressbar(length=len(loaded), label="planning", file=sys.stderr,
                                show_pos=True, show_eta=False, item_show_func=lambda s: s)

    def on_done(o, n_done, n_total):
        # on a terminal: a progress bar (details after it); otherwise (CI) a line per mission
        if bar is not None:
            bar.update(1, o.name)
            return
        if not quiet:
            echo(f"[{n_done}/{n_total}] {outcome_line(o)}")
            if verbose and o.segment_table:
                echo(textwrap.indent(o.segment_table, "    "))
        why = failure_text(o)
        if why:
            echo(f"  {o.name}: {why}", err=True)

    try:
        with bar if bar is not None else contextlib.nullcontext():
            result = run_batch(loaded, opts, jobs=jobs or default_jobs(),
                               dask_address=dask_address, on_done=on_done)
    except InputError as e:   # the Dask scheduler unreachable, a mission folder in use
        _fail_input(e)
    if bar is not None:
        for o in result.outcomes:
            if verbose and o.segment_table:
                echo(f"{o.name}:\n" + textwrap.indent(o.segment_table, "    "))
            why = failure_text(o)
            if why:
                echo(f"  {o.name}: {why}", err=True)
    code = result.exit_code
    if junit:
        try:
            write_junit(junit, result)
        except OSError as e:  # checked before planning; the folder changed since
            echo(f"error: {junit}: --junit: cannot write the report ({e.strerror or e})", err=True)
            code, junit = max(code, 2), None
    if not quiet:
        echo(outcome_table(result.outcomes))
        bad = sum(1 for o in result.outcomes if o.exit_code)
        echo(f"{len(result.outcomes)} missions, {bad} failed, {result.wall_s:.1f} s wall "
                   f"({result.where}); outputs in {output}"
                   + (f"; JUnit report {junit}" if junit else ""))
    sys.exit(code)


@main.command()
@click.argument("baseline_dir", type=click.Path())
@click.argument("new_dir", type=click.Path())
@click.option("--rtol", type=click.FloatRange(min=0.0), default=0.02, show_default=True,
              help="Relative tolerance: durations and tracking errors may grow by this fraction, "
                   "margins drop by this much (absolute), before it is a regression.")
def compare(baseline_dir, new_dir, rtol):
    """Compare two output folders of `amplan plan` mission by mission.

    Reads every <mission>/summary.json (and verify.json when present). Regressions: a mission
    missing or no longer feasible, longer durations, margins below 0 or dropping by more than
    RTOL, tracking errors growing beyond RTOL, verification no longer passing. Exit 1 on a
    regression, 0 otherwise, 2 when an input cannot be read.

    \b
    Examples:
      amplan compare ci/baseline outputs
      amplan compare ci/baseline outputs --rtol 0.05
    """
    from .report.compare import compare_dirs, comparison_table

    try:
        cmp = compare_dirs(Path(baseline_dir), Path(new_dir), rtol=rtol)
    except InputError as e:
        _fail_input(e)
    echo(comparison_table(cmp))
    sys.exit(1 if cmp.regressions else 0)


@main.command()
@click.argument("missions", nargs=-1, required=True, type=click.Path())
def check(missions):
    """Validate MISSIONS and run the hover IK for every waypoint, without planning."""
    import numpy as np

    from .plan import ik
    from .plan.planner import _ik_weights, _start_config
    from .vehicle.model import VehicleModel

    try:
        loaded = _load_all(missions)
    except InputError as e:
        _fail_input(e)
    worst = 0
    for m in loaded:
        vm = VehicleModel(m.vehicle)
        case, _ = ik.classify(vm)
        echo(f"{m.name}: vehicle {m.vehicle.name} (Case {case}, k = {vm.k}, "
                   f"m_t = {vm.m_t:.3f} kg)")
        try:
            cfg = _start_config(vm, m)
            for wp in m.waypoints:
                fixed = {}
                if vm.desc.gripper is not None:
                    fixed[vm.desc.gripper.joint] = cfg.eta[vm.desc.gripper.joint]
                cfg = ik.solve(vm, wp.name, wp.position, wp.quat, cfg.psi, cfg.eta, fixed,
                               _ik_weights(m))
                echo(f"  {wp.name:20s} yaw {cfg.psi:+.3f}  joints {np.round(cfg.eta, 3).tolist()}  "
                           f"base {np.round(cfg.p_eb, 3).tolist()}  tool error "
                           f"{cfg.position_error_m:.1e} m / {cfg.orientation_error_rad:.1e} rad")
        except AmplanError as e:
            echo(f"  infeasible: {e}", err=True)
            worst = 1
    sys.exit(worst)


@main.command()
@click.argument("vehicle", type=click.Path())
def vehicle(vehicle):
    """Print a vehicle's mass properties and hover inputs."""
    import json

    from .dynamics.flatness import hover_summary
    from .vehicle import VehicleModel, load_vehicle

    try:
        desc = load_vehicle(vehicle)
    except InputError as e:
        _fail_input(e)
    vm = VehicleModel(desc)
    s = hover_summary(vm)
    s["thrust_bounds_lemma2_N"] = list(vm.thrust_bounds_tightened)
    s["d_com_m"] = vm.d_com.tolist()
    from .vehicle.geometry import reach

    s["reach_m"] = reach(vm)[0].round(4).tolist()  # from the base origin along x_b, y_b, z_b
    s["geometry"] = list(vm.geometry.groups)
    echo(json.dumps(s, indent=2))


def _register_optional():
    try:
        from .plant.cli import plant as plant_group
        main.add_command(plant_group)
    except ImportError:
        pass
    try:
        from .export.cli import inspect as inspect_cmd
        main.add_command(inspect_cmd)
    except ImportError:
        pass
    try:
        from .verify.cli import verify as verify_cmd
        main.add_command(verify_cmd)
    except ImportError:
        pass
    try:
        from .verify.cli import feedforward_study
        main.add_command(feedforward_study)
    except ImportError:
        pass


_register_optional()
if __name__ != "__main__":   # imported: Ctrl-C as usual until `main` runs
    _early_interrupts(False)

if __name__ == "__main__":
    main()
