"""Build-on-demand cache of plant FMUs: `plants/build/<name>-<sha12>.fmu` (git-ignored).

<sha12> is the first 12 hex digits of the vehicle file's sha256. The FMU is reused when the
full build key stored inside it (`resources/amplan_build.json`: generator version, C template,
CasADi version, vehicle hash and every physical parameter, see `fmu.build_key`) matches;
otherwise it is rebuilt, atomically (temporary file, then rename).
"""
from __future__ import annotations

import logging
import re
from pathlib import Path

from ..vehicle.types import VehicleDescription
from ..vehicle.loader import load_vehicle
from .fmu import BuildResult, build_fmu, build_key, model_identifier, read_build_info

log = logging.getLogger(__name__)


def default_cache_dir(desc: VehicleDescription) -> Path:
    """`build/` next to the vehicle file (so `plants/X.yaml` caches into `plants/build/`);
    `./plants/build` when the description has no file on disk."""
    f = Path(desc.file)
    return f.resolve().parent / "build" if f.is_file() else Path("plants") / "build"


def cached_fmu_path(desc: VehicleDescription, cache_dir: str | Path | None = None) -> Path:
    """Where the cache keeps the FMU of `desc`: `<cache_dir>/<name>-<sha12>.fmu`."""
    d = Path(cache_dir) if cache_dir is not None else default_cache_dir(desc)
    safe = re.sub(r"[^A-Za-z0-9._-]", "_", desc.name)
    return d / f"{safe}-{desc.sha256[:12]}.fmu"


def is_current(path: str | Path, desc: VehicleDescription) -> bool:
    """True when `path` is an FMU built by this generator for exactly this vehicle."""
    info = read_build_info(path)
    return info is not None and info.get("key") == build_key(desc)


def ensure_fmu(vehicle: VehicleDescription | str | Path, cache_dir: str | Path | None = None,
               *, force: bool = False) -> BuildResult:
    """The cached plant FMU of `vehicle`, built first when missing, stale, or `force`.

    vehicle: a description or the path of a vehicle YAML. Returns a BuildResult whose `cached`
    tells whether an existing FMU was reused. Raises PlantError when a build fails.
    """
    desc = vehicle if isinstance(vehicle, VehicleDescription) else load_vehicle(vehicle)
    path = cached_fmu_path(desc, cache_dir)
    if not force and path.is_file():
        info = read_build_info(path)
        key = build_key(desc)
        if info is not None and info.get("key") == key:
            log.debug("plant FMU cache hit: %s", path)
            return BuildResult(path, model_identifier(desc), info.get("guid", ""), key, 0.0,
                               cached=True)
        log.info("plant FMU %s is stale (generator or vehicle changed), rebuilding", path)
    return build_fmu(desc, path)
