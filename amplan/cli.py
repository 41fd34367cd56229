"""amplan command line: parse, call, print, exit code (0 ok, 1 infeasible/failed, 2 bad input)."""
from __future__ import annotations

import logging
import sys
from pathlib import Path

import click

from . import __version__
from .errors import AmplanError, InputError

log = logging.getLogger("amplan")


def _fail_input(e: InputError) -> None:
    for line in str(e).splitlines():
        click.echo(f"error: {line}", err=True)
    sys.exit(2)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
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
    level = logging.ERROR if quiet else [logging.WARNING, logging.INFO, logging.DEBUG][min(verbose, 2)]
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    for noisy in ("cvxpy", "toppra", "matplotlib"):
        logging.getLogger(noisy).setLevel(max(level, logging.WARNING))


def _load_all(paths: tuple[str, ...]):
    from .mission import load_missions

    missions, problems = [], []
    for p in paths:
        path = Path(p)
        files = sorted(path.glob("*.yaml")) if path.is_dir() else [path]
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
@click.option("--no-verify", is_flag=True, help="Skip the FMU co-simulation check.")
@click.option("--no-toppra", is_flag=True, help="Skip the TOPPRA cross-check.")
@click.option("--start-time", default=0, type=int, show_default=True,
              help="Mission start time written in the MCAP (ns).")
def plan(missions, output, mode, no_verify, no_toppra, start_time):
    """Plan MISSIONS (files or folders of *.yaml) and write summary.json (and plan.mcap)."""
    from .atomic import write_text
    from .planner import plan_mission
    from .summary import summary_json, table

    try:
        loaded = _load_all(missions)
    except InputError as e:
        _fail_input(e)
    worst = 0
    for m in loaded:
        res = plan_mission(m, mode=mode, toppra=not no_toppra)
        out = Path(output) / m.safe_name
        write_text(out / "summary.json", summary_json(res))
        click.echo(f"{m.name}: {res.status}  ({m.file})")
        click.echo(table(res))
        if res.status != "ok":
            click.echo(f"  infeasible: {res.error}", err=True)
            worst = max(worst, 1)
            continue
        try:
            from .export import write_mcap
        except ImportError:  # export not available yet
            write_mcap = None
        if write_mcap is not None and res.plan is not None:
            from .vehicle.model import VehicleModel

            write_mcap(res.plan, VehicleModel(m.vehicle), out / "plan.mcap", start_time_ns=start_time,
                       mission=m)
            click.echo(f"  wrote {out / 'summary.json'}, {out / 'plan.mcap'}")
        else:
            click.echo(f"  wrote {out / 'summary.json'}")
        total = sum(s.T + s.hold_s for s in res.segments)
        click.echo(f"  total {total:.2f} s, {len(res.plan.t)} samples at {m.rate_hz:g} Hz")
    sys.exit(worst)


@main.command()
@click.argument("missions", nargs=-1, required=True, type=click.Path())
def check(missions):
    """Validate MISSIONS and run the hover IK for every waypoint, without planning."""
    import numpy as np

    from . import ik
    from .planner import _ik_weights, _start_config
    from .vehicle.model import VehicleModel

    try:
        loaded = _load_all(missions)
    except InputError as e:
        _fail_input(e)
    worst = 0
    for m in loaded:
        vm = VehicleModel(m.vehicle)
        case, _ = ik.classify(vm)
        click.echo(f"{m.name}: vehicle {m.vehicle.name} (Case {case}, k = {vm.k}, "
                   f"m_t = {vm.m_t:.3f} kg)")
        try:
            cfg = _start_config(vm, m)
            for wp in m.waypoints:
                fixed = {}
                if vm.desc.gripper is not None:
                    fixed[vm.desc.gripper.joint] = cfg.eta[vm.desc.gripper.joint]
                cfg = ik.solve(vm, wp.name, wp.position, wp.quat, cfg.psi, cfg.eta, fixed,
                               _ik_weights(m))
                click.echo(f"  {wp.name:20s} yaw {cfg.psi:+.3f}  joints {np.round(cfg.eta, 3).tolist()}  "
                           f"base {np.round(cfg.p_eb, 3).tolist()}  tool error "
                           f"{cfg.position_error_m:.1e} m / {cfg.orientation_error_rad:.1e} rad")
        except AmplanError as e:
            click.echo(f"  infeasible: {e}", err=True)
            worst = 1
    sys.exit(worst)


@main.command()
@click.argument("vehicle", type=click.Path())
def vehicle(vehicle):
    """Print a vehicle's mass properties and hover inputs."""
    import json

    from .vehicle import VehicleModel, load_vehicle

    try:
        desc = load_vehicle(vehicle)
    except InputError as e:
        _fail_input(e)
    vm = VehicleModel(desc)
    s = vm.summary()
    s["thrust_bounds_lemma2_N"] = list(vm.thrust_bounds_tightened)
    s["d_com_m"] = vm.d_com.tolist()
    click.echo(json.dumps(s, indent=2))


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


_register_optional()

if __name__ == "__main__":
    main()
