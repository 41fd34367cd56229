"""Validation of the `amplan` metadata record of a plan file (untrusted: files are sent around).

Every value of the record is a string (MCAP metadata); the ones readers rely on are checked
here, all at once, before anything uses them: `rate_hz` a finite number > 0, `start_time_ns` an
integer in [0, ros.MAX_STAMP_NS], `has_feedforward` "true"/"false", `segments` a JSON list of
{index (integer), name (string), t_start ≤ t_move_end ≤ t_end (finite seconds), gripper
(null, "open", "closed")}, `joint_names` a JSON list of strings, and the names and paths plain
strings. `metadata_problems` returns one line per problem (field, expected, found).
"""
from __future__ import annotations

import json
import math

from ..text import printable
from . import ros

REQUIRED = ("rate_hz", "segments")


def _short(value: object) -> str:
    s = printable(value)
    return repr(s if len(s) <= 40 else s[:37] + "...")


def _number(v) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    return float(v) if math.isfinite(v) else None


def _segment_problems(text: str) -> list[str]:
    try:
        rows = json.loads(text)
    except ValueError as e:
        return [f"segments: expected JSON, found invalid JSON ({e})"]
    if not isinstance(rows, list):
        return [f"segments: expected a JSON list of segments, found {type(rows).__name__}"]
    out = []
    for i, d in enumerate(rows):
        where = f"segments[{i}]"
        if not isinstance(d, dict):
            out.append(f"{where}: expected an object, found {type(d).__name__}")
            continue
        if isinstance(d.get("index"), bool) or not isinstance(d.get("index"), int):
            out.append(f"{where}.index: expected an integer, found {_short(d.get('index'))}")
        if not isinstance(d.get("name"), str):
            out.append(f"{where}.name: expected a string, found {_short(d.get('name'))}")
        times = [_number(d.get(k)) for k in ("t_start", "t_move_end", "t_end")]
        if None in times or not times[0] <= times[1] <= times[2]:
            out.append(f"{where}: expected finite times t_start ≤ t_move_end ≤ t_end (s), found "
                       f"{[d.get(k) for k in ('t_start', 't_move_end', 't_end')]!r}"[:200])
        if d.get("gripper") not in (None, "open", "closed"):
            out.append(f"{where}.gripper: expected null, 'open' or 'closed', found "
                       f"{_short(d.get('gripper'))}")
    return out


def _scalar_problems(md: dict) -> list[str]:
    out = []
    try:
        rate = float(md["rate_hz"]) if "rate_hz" in md else 1.0
        ok = math.isfinite(rate) and rate > 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        out.append(f"rate_hz: expected a finite number > 0, found {_short(md.get('rate_hz'))}")
    start = md.get("start_time_ns", "0")
    if not (isinstance(start, str) and start.isdigit() and int(start) <= ros.MAX_STAMP_NS):
        out.append(f"start_time_ns: expected an integer in [0, {ros.MAX_STAMP_NS}], found "
                   f"{_short(start)}")
    if md.get("has_feedforward", "false") not in ("true", "false"):
        out.append(f"has_feedforward: expected 'true' or 'false', found "
                   f"{_short(md.get('has_feedforward'))}")
    return out


def metadata_problems(md: object) -> list[str]:
    """Every problem of an `amplan` metadata record (an empty list when it is sound)."""
    if not isinstance(md, dict):
        return [f"expected a metadata record, found {type(md).__name__}"]
    out = [f"{k}: expected this field, found nothing" for k in REQUIRED if k not in md]
    bad = [k for k, v in md.items() if not isinstance(v, str)]
    out += [f"{k}: expected a string value, found {type(md[k]).__name__}" for k in bad]
    if out:
        return out
    out += _scalar_problems(md)
    if "segments" in md:
        out += _segment_problems(md["segments"])
    if "joint_names" in md:
        try:
            names = json.loads(md["joint_names"])
        except ValueError:
            names = None
        if not (isinstance(names, list) and all(isinstance(n, str) for n in names)):
            out.append(f"joint_names: expected a JSON list of strings, found "
                       f"{_short(md['joint_names'])}")
    return out
