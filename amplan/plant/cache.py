"""Build-on-demand cache of plant FMUs: `plants/build/<name>-<sha12>.fmu` (git-ignored).

<sha12> is the first 12 hex digits of the vehicle file's sha256. An FMU in the cache is reused
only when (1) its bytes hash to the digest amplan recorded, outside the FMU, when it built that
file (`amplan.plant.trust`), and (2) the full build key (generator version, C template, CasADi
version, vehicle hash and every physical parameter, see `fmu.build_key`) matches. Otherwise it is
rebuilt, atomically (temporary file, then rename), and the new digest recorded. The digest is
handed on (`BuildResult.sha256`) so that the loader checks the very bytes it loads.
"""
from __future__ import annotations

import io
import json
import logging
import re
import zipfile
from pathlib import Path

from ..vehicle.loader import load_vehicle
from ..vehicle.types import VehicleDescription
from . import trust
from .fmu import BuildResult, build_fmu, build_key, model_identifier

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


def _build_info(data: bytes) -> dict | None:
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            info = json.loads(zf.read("resources/amplan_build.json"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None
    return info if isinstance(info, dict) else None


def current_build(path: str | Path, desc: VehicleDescription) -> BuildResult | None:
    """A cache hit: the BuildResult of the FMU at `path` when it is the file amplan built there
    for exactly this vehicle (recorded digest and build key); None otherwise (logged why)."""
    path = Path(path)
    try:
        data = trust.read_fmu_bytes(path)
    except OSError:
        return None
    key = build_key(desc)
    info = _build_info(data)
    if info is None or info.get("key") != key:
        log.info("plant FMU %s is stale (generator or vehicle changed), rebuilding", path)
        return None
    why = trust.mismatch(path, data, key)
    if why is not None:
        log.warning("plant FMU %s is not used: %s; rebuilding it", path, why)
        return None
    log.debug("plant FMU cache hit: %s", path)
    return BuildResult(path, model_identifier(desc), str(info.get("guid", "")), key, 0.0,
                       cached=True, sha256=trust.sha256(data))


def ensure_fmu(vehicle: VehicleDescription | str | Path, cache_dir: str | Path | None = None,
               *, force: bool = False) -> BuildResult:
    """The cached plant FMU of `vehicle`, built first when missing, stale, not the file amplan
    recorded, or `force`.

    vehicle: a description or the path of a vehicle YAML. Returns a BuildResult whose `cached`
    tells whether an existing FMU was reused and whose `sha256` is the digest to load it with.
    Raises PlantError when a build fails.
    """
    desc = vehicle if isinstance(vehicle, VehicleDescription) else load_vehicle(vehicle)
    path = cached_fmu_path(desc, cache_dir)
    hit = None if force else current_build(path, desc)
    return hit if hit is not None else build_fmu(desc, path)
