"""Command-line values of the export: `--start-time NS|now` and the export overrides.

`now` reads the system clock once per batch: every mission of the run gets the same start, and
plan.mcap then differs from run to run (the stamps, and what depends on them). Everything
else of the export is deterministic.
"""
from __future__ import annotations

import math
import time

from ..errors import InputError
from ..mission.types import MAX_FRAME_S


def parse_start_time(text) -> int:
    """'now' → the system time (ns since 1970, UTC); a decimal integer → itself (its range,
    ROS time, is checked with the other arguments of `amplan plan`); else InputError."""
    s = str(text).strip()
    if s == "now":
        return time.time_ns()
    try:
        return int(s, 10)
    except ValueError:
        raise InputError(f"--start-time: expected 'now' or an integer number of ns, found "
                         f"{s[:40]!r}") from None


def export_overrides(**given) -> tuple:
    """((ExportOptions field, value), ...) for the options given on the command line (None:
    not given); lead_in/tail must be finite times in [0, MAX_FRAME_S] s, else InputError."""
    names = {"lead_in": "lead_in_s", "tail": "tail_s", "px4": "px4",
             "px4_timestamp": "px4_timestamp"}
    out = []
    for key, value in given.items():
        if value is None:
            continue
        if key in ("lead_in", "tail") and not (math.isfinite(value) and 0 <= value <= MAX_FRAME_S):
            raise InputError(f"--{key.replace('_', '-')}: expected a time in [0, {MAX_FRAME_S:g}] "
                             f"s, found {value!r}")
        out.append((names[key], value))
    return tuple(out)
