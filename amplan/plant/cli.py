"""`amplan plant …` commands (registered by amplan.cli with `main.add_command(plant)`)."""
from __future__ import annotations

import sys

import click

from ..console import echo

from ..errors import AmplanError


@click.group()
def plant() -> None:
    """The vehicle plant: an FMI 2.0 Co-Simulation FMU generated from a vehicle file."""


@plant.command("build")
@click.argument("vehicle", type=click.Path(dir_okay=False))
@click.option("-o", "--output", type=click.Path(dir_okay=False),
              help="Write the FMU here instead of the cache plants/build/<name>-<sha12>.fmu.")
@click.option("--force", is_flag=True, help="Rebuild even if the cached FMU is current.")
def build(vehicle: str, output: str | None, force: bool) -> None:
    """Generate the plant FMU of VEHICLE (CasADi → C → gcc), cached by vehicle hash.

    \b
    Examples:
      amplan plant build plants/am4dof_camera.yaml
      amplan plant build plants/quad_boom.yaml -o plants/build/quad_boom.fmu
    """
    from ..vehicle.loader import load_vehicle
    from .cache import current_build, ensure_fmu
    from .fmu import build_fmu

    try:
        desc = load_vehicle(vehicle)
        if output is None:
            res = ensure_fmu(desc, force=force)
        else:  # up to date only when it is the file amplan recorded building there
            res = (None if force else current_build(output, desc)) or build_fmu(desc, output)
    except AmplanError as e:
        echo(f"amplan plant build: {e}", err=True)
        sys.exit(e.exit_code)
    state = "up to date" if res.cached else f"built in {res.seconds:.1f} s"
    echo(f"{res.path} ({res.model_identifier}, {state}, sha256 {res.sha256})")
