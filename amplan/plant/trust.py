"""What amplan built: the digest of every plant FMU it wrote, recorded outside the FMU.

An FMU holds a shared library that runs in amplan's process, and the build key stored inside it
(`resources/amplan_build.json`) says only what the file claims about itself: anybody can rebuild
the library from the FMU's own `sources/` with extra code and keep that key. So when amplan
writes an FMU it records, in its state folder and not next to the FMU, the sha256 of the file
and of each member (the binary, the sources, modelDescription.xml). A cached FMU is used only
when its bytes hash to the recorded digest; `PlantSim` hashes the bytes it loads, so the check
covers the file that actually runs (see `amplan.plant.cosim`).

The state folder is `$AMPLAN_STATE_DIR`, else `$XDG_STATE_HOME/amplan`, else
`~/.local/state/amplan`; one record per FMU, `plants/<sha256 of its absolute path>.json`.
A cache folder copied from elsewhere (another machine, an archive, a CI cache) therefore has no
records here and is rebuilt on first use. When the state folder cannot be written the record is
kept in memory for this process (the FMU is rebuilt by the next one) and a warning says so.
"""
from __future__ import annotations

import hashlib
import io
import json
import logging
import os
import zipfile
from pathlib import Path

log = logging.getLogger(__name__)

STATE_ENV = "AMPLAN_STATE_DIR"
RECORD_SCHEMA = "amplan.fmu-record/1"
MAX_FMU_BYTES = 512 * 1024 * 1024
_memory: dict[str, dict] = {}  # records that could not be written (this process only)


def state_dir() -> Path:
    """amplan's state folder (see the module docstring)."""
    env = os.environ.get(STATE_ENV)
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_STATE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".local" / "state") / "amplan"


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def member_digests(data: bytes) -> dict[str, str]:
    """sha256 of every member of the FMU archive `data` (empty when it is not a zip file)."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            return {n: sha256(zf.read(n)) for n in sorted(zf.namelist()) if not n.endswith("/")}
    except (zipfile.BadZipFile, OSError, ValueError, KeyError):
        return {}


def _record_path(fmu: Path) -> Path:
    key = sha256(str(Path(fmu).resolve()).encode("utf-8", "surrogateescape"))
    return state_dir() / "plants" / f"{key}.json"


def record_build(fmu: str | Path, data: bytes, build_key: str) -> None:
    """Record that amplan wrote `data` (the complete .fmu file) to `fmu` for `build_key`."""
    from ..atomic import write_text

    rec = {"schema": RECORD_SCHEMA, "fmu": str(Path(fmu).resolve()), "sha256": sha256(data),
           "build_key": build_key, "members": member_digests(data)}
    target = _record_path(Path(fmu))
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        write_text(target, json.dumps(rec, indent=2, sort_keys=True) + "\n")
        _memory.pop(str(target), None)
    except OSError as e:
        _memory[str(target)] = rec
        log.warning("cannot record the digest of %s in %s (%s): this process trusts it, the "
                    "next run rebuilds it (set %s to a writable folder)", fmu, target.parent,
                    e.strerror or e, STATE_ENV)


def recorded(fmu: str | Path) -> dict | None:
    """The record amplan wrote when it built `fmu`, or None."""
    target = _record_path(Path(fmu))
    if str(target) in _memory:
        return _memory[str(target)]
    try:
        rec = json.loads(target.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(rec, dict) or rec.get("schema") != RECORD_SCHEMA \
            or not isinstance(rec.get("sha256"), str):
        return None
    return rec


def mismatch(fmu: str | Path, data: bytes, build_key: str | None = None) -> str | None:
    """Why `data` (the bytes of `fmu`) is not the FMU amplan built there, or None when it is."""
    rec = recorded(fmu)
    if rec is None:
        return "amplan has no record of building it (built elsewhere or by an older amplan)"
    if build_key is not None and rec.get("build_key") != build_key:
        return "it was built for another vehicle or generator"
    if sha256(data) == rec["sha256"]:
        return None
    now, then = member_digests(data), rec.get("members") or {}
    changed = sorted(n for n in now.keys() | then.keys() if now.get(n) != then.get(n))
    what = ", ".join(changed[:4]) + (" …" if len(changed) > 4 else "") if changed else "the archive"
    return f"its content differs from what amplan built (changed: {what})"


def read_fmu_bytes(fmu: str | Path) -> bytes:
    """The bytes of the regular file `fmu` (a FIFO or device raises NotRegularFile instead of
    blocking); OSError also when it is larger than MAX_FMU_BYTES."""
    from ..inputfile import read_regular

    data = read_regular(fmu, MAX_FMU_BYTES)
    if len(data) > MAX_FMU_BYTES:
        raise OSError(f"an FMU larger than {MAX_FMU_BYTES} bytes")
    return data
