"""`amplan verify PLAN.mcap`: closed-loop co-simulation of a plan with the plant FMU."""
from __future__ import annotations

import sys
from pathlib import Path

import click

from ..console import echo
from ..errors import AmplanError, InputError
from ..inputfile import describe_oserror, kind_of


def _file_problem(path: Path, what: str) -> str | None:
    """Why `path` cannot be read as `what` (a regular file), or None."""
    import os
    import stat

    try:
        mode = os.stat(path).st_mode
    except OSError as e:
        return f"{path}: expected {what}, found {describe_oserror(e)}"
    if not stat.S_ISREG(mode):
        return f"{path}: expected {what}, found {kind_of(mode)}"
    return None


def _argument_problem(plan: Path, plant: str | None, mass_scale: float,
                      inertia_scale: float) -> str | None:
    """The first bad argument of `amplan verify` (exit 2 before anything runs), or None."""
    import math
    import zipfile

    bad = _file_problem(plan, "a plan.mcap file")
    if bad:
        return bad
    for opt, v in (("--mass-scale", mass_scale), ("--inertia-scale", inertia_scale)):
        if not (math.isfinite(v) and v > 0):
            return f"{opt}: expected a finite number > 0, found {v!r}"
    if plant is not None:
        bad = _file_problem(Path(plant), "an FMU file (--plant)")
        if bad:
            return bad
        try:
            with zipfile.ZipFile(plant) as zf:
                zf.getinfo("modelDescription.xml")
        except (zipfile.BadZipFile, KeyError, OSError) as e:
            why = "no modelDescription.xml" if isinstance(e, KeyError) else "not a zip archive"
            return f"{plant}: --plant: expected an FMU (a zip archive with modelDescription.xml), " \
                   f"found {why}"
    return None


@click.command()
@click.argument("plan", type=click.Path())
@click.option("--plant", type=click.Path(), default=None,
              help="Plant FMU to fly (default: the vehicle's cached FMU, built on demand).")
@click.option("--feedforward", type=click.Choice(["none", "velocity", "full"]), default=None,
              help="Feedforward used by the emulated flight stack (default: the mission's).")
@click.option("--mass-scale", type=float, default=1.0, show_default=True,
              help="Scale the plant's masses (model mismatch).")
@click.option("--inertia-scale", type=float, default=1.0, show_default=True,
              help="Scale the plant's inertias (model mismatch).")
@click.option("-o", "--output", type=click.Path(), default=None,
              help="verify.json path (default: next to the MCAP file).")
def verify(plan, plant, feedforward, mass_scale, inertia_scale, output):
    """Fly PLAN (an amplan plan.mcap) against the vehicle's FMU and write verify.json.

    \b
    Example:
      amplan verify outputs/recon_4dof/plan.mcap --feedforward velocity
    """
    from ..mission_folder import FolderLocks
    from .run import run_verify

    path = Path(plan)
    problem = _argument_problem(path, plant, mass_scale, inertia_scale)
    if problem:
        echo(f"error: {problem}", err=True)
        sys.exit(2)
    out = Path(output) if output else path.with_name("verify.json")
    # verify.json beside the plan joins the mission folder's set: hold its lock, as `plan` does
    # (a plan run replacing the set meanwhile would otherwise get an old plan's verify.json)
    folders = [out.parent] if out.parent.resolve() == path.parent.resolve() else []
    try:
        with FolderLocks(folders):
            res = run_verify(path, out, feedforward=feedforward,
                             plant=Path(plant) if plant else None,
                             mass_scale=mass_scale, inertia_scale=inertia_scale)
    except InputError as e:
        echo(f"error: {e}", err=True)
        sys.exit(2)
    except AmplanError as e:
        echo(f"error: {e}", err=True)
        sys.exit(e.exit_code or 1)
    r = res.report
    echo(f"{r['mission']}: {'passed' if res.passed else 'FAILED'} (feedforward {r['feedforward']}, "
         f"plant {Path(r['plant']).name})")
    echo(f"  plant FMU {r['plant']} ({'as named by --plant' if plant else 'amplan-built, digest checked'}"
         f", sha256 {r['plant_sha256']})")
    echo(f"  tool rms {r['tool_rms_m'] * 1e3:.1f} mm, max {r['tool_max_m'] * 1e3:.1f} mm, final "
         f"{r['final_tool_error_m'] * 1e3:.1f} mm; base rms {r['base_rms_m'] * 1e3:.1f} mm, "
         f"max {r['base_max_m'] * 1e3:.1f} mm; rotor saturation {r['rotor_saturation_s']:.2f} s; "
         f"{r['realtime_factor']}× real time")
    for f in r["failures"]:
        echo(f"  exceeds tolerance: {f}", err=True)
    echo(f"  wrote {out}")
    sys.exit(0 if res.passed else 1)


@click.command("feedforward-study")
@click.argument("mission", type=click.Path())
@click.option("-o", "--output", default="outputs/compare", show_default=True, type=click.Path())
@click.option("--name", default=None, help="Mission name when the file holds several.")
def feedforward_study(mission, output, name):
    """Fly MISSION planned by flatness (FF none/velocity/full) and by the Ruckig waypoint
    baseline; write OUTPUT/compare.json and tracking.png (the paper's Fig. 4 comparison)."""
    from .study import run_study, table

    try:
        res = run_study(mission, output, name)
    except InputError as e:
        echo(f"error: {e}", err=True)
        sys.exit(2)
    except AmplanError as e:
        echo(f"error: {e}", err=True)
        sys.exit(1)
    echo(table(res))
    echo(f"wrote {Path(output) / 'compare.json'}, {Path(output) / 'tracking.png'}")
