"""`amplan compare BASELINE NEW`: what changed between two output folders, mission by mission.

Each folder holds `<mission>/summary.json` (schema amplan.summary/1) and, when verification ran,
`<mission>/verify.json` (amplan.verify/1). Missions are matched by folder name (the sanitized
mission name), segments by name.

Rules (rtol: relative tolerance, default 0.02; atol: absolute floor, default 1e-6, so values
rounded in the files or exactly 0 do not flag noise):

- a mission in BASELINE but not in NEW, or ok → infeasible: regression; new mission,
  infeasible → ok: reported (new / improvement).
- total, move and per-segment durations (s): longer than base·(1 + rtol) + atol is a
  regression, shorter than base·(1 − rtol) − atol an improvement; segments added or removed are
  reported.
- margins (normalized, ≥ 0 satisfied): one that becomes negative, or drops by more than rtol
  (absolute, margins being O(1)), is a regression.
- verify.json: passed → failed is a regression; tool_rms_m, tool_max_m, base_rms_m growing
  beyond base·(1 + rtol) + atol is a regression, shrinking as much an improvement; verify.json
  present in one folder only is reported.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputError, Problem

SUMMARY_SCHEMA = "amplan.summary/1"
VERIFY_SCHEMA = "amplan.verify/1"
TRACKING_METRICS = ("tool_rms_m", "tool_max_m", "base_rms_m")
DURATIONS = ("total_duration_s", "move_duration_s")
REGRESSION, IMPROVEMENT, NOTE = "regression", "improvement", "note"


@dataclass(frozen=True)
class Change:
    """One difference. metric: e.g. 'status', 'total_duration_s', 'segment w1 duration_s',
    'segment w1 margin body_rate', 'verify tool_rms_m', 'mission'. kind: regression |
    improvement | note."""

    mission: str
    metric: str
    baseline: object
    new: object
    kind: str
    detail: str = ""


@dataclass(frozen=True)
class MissionRun:
    """One mission folder: its summary.json and verify.json (None when absent)."""

    name: str
    folder: Path
    summary: dict
    verify: dict | None


@dataclass(frozen=True)
class Comparison:
    baseline: Path
    new: Path
    rtol: float
    atol: float
    missions: tuple[str, ...]          # every mission name of either folder, sorted
    changes: tuple[Change, ...] = field(default=())

    @property
    def regressions(self) -> tuple[Change, ...]:
        return tuple(c for c in self.changes if c.kind == REGRESSION)

    @property
    def improvements(self) -> tuple[Change, ...]:
        return tuple(c for c in self.changes if c.kind == IMPROVEMENT)


# ---------------------------------------------------------------------------------- reading

def _read_json(path: Path, schema: str, problems: list[Problem]) -> dict | None:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except OSError as e:
        problems.append(Problem(str(path), None, "", "a readable file", e.strerror or str(e)))
        return None
    except (UnicodeDecodeError, ValueError) as e:
        problems.append(Problem(str(path), getattr(e, "lineno", None), "", "JSON",
                                f"invalid JSON ({e})"))
        return None
    if not isinstance(doc, dict) or doc.get("schema") != schema:
        found = doc.get("schema") if isinstance(doc, dict) else type(doc).__name__
        problems.append(Problem(str(path), None, "schema", repr(schema), repr(found)))
        return None
    bad = (_summary_problems if schema == SUMMARY_SCHEMA else _verify_problems)(doc)
    problems.extend(Problem(str(path), None, f, e, found) for f, e, found in bad)
    return None if bad else doc


def _is_num(x, nullable: bool) -> bool:
    if x is None:
        return nullable
    return not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(x)


def _found(x) -> str:
    s = json.dumps(x) if not isinstance(x, float) or math.isfinite(x) else repr(x)
    return s if len(s) <= 40 else s[:37] + "..."


def _summary_problems(doc: dict) -> list[tuple[str, str, str]]:
    """(field, expected, found) for every field compare reads that has the wrong type: a
    number given as a string or NaN is a schema error, not 'no difference'."""
    out = []
    if doc.get("status") not in ("ok", "infeasible"):
        out.append(("status", "'ok' or 'infeasible'", _found(doc.get("status"))))
    for key in DURATIONS:
        if not _is_num(doc.get(key), nullable=True):
            out.append((key, "a finite number (s) or null", _found(doc.get(key))))
    segs = doc.get("segments", [])
    if not isinstance(segs, list):
        return out + [("segments", "a list of segments", _found(segs))]
    for i, seg in enumerate(segs):
        where = f"segments[{i}]"
        if not isinstance(seg, dict):
            out.append((where, "a segment object", _found(seg)))
            continue
        if not isinstance(seg.get("name"), str):
            out.append((f"{where}.name", "a string", _found(seg.get("name"))))
        if not _is_num(seg.get("duration_s"), nullable=True):
            out.append((f"{where}.duration_s", "a finite number (s) or null",
                        _found(seg.get("duration_s"))))
        margins = seg.get("margins") or {}
        if not isinstance(margins, dict):
            out.append((f"{where}.margins", "an object of margins", _found(margins)))
            continue
        out += [(f"{where}.margins.{k}", "a finite number or null", _found(v))
                for k, v in margins.items() if not _is_num(v, nullable=True)]
    return out


def _verify_problems(doc: dict) -> list[tuple[str, str, str]]:
    out = []
    if not isinstance(doc.get("passed"), bool):
        out.append(("passed", "true or false", _found(doc.get("passed"))))
    for key in TRACKING_METRICS:
        if not _is_num(doc.get(key), nullable=False):
            out.append((key, "a finite number (m)", _found(doc.get(key))))
    if not isinstance(doc.get("failures", []), list):
        out.append(("failures", "a list", _found(doc.get("failures"))))
    return out


def read_runs(folder: str | Path) -> dict[str, MissionRun]:
    """Every `<mission>/summary.json` directly under `folder` (and its verify.json).

    Raises InputError listing every problem: a folder that does not exist, holds no
    summary.json, or a file that is not readable JSON of the expected schema.
    """
    folder = Path(folder)
    problems: list[Problem] = []
    if not folder.is_dir():
        raise InputError(f"{folder}: expected an output folder of amplan plan, found "
                         f"{'no such folder' if not folder.exists() else 'a file'}")
    runs: dict[str, MissionRun] = {}
    for sub in sorted(p for p in folder.iterdir() if p.is_dir()):
        s_path = sub / "summary.json"
        if not s_path.is_file():
            continue
        summary = _read_json(s_path, SUMMARY_SCHEMA, problems)
        v_path = sub / "verify.json"
        verify = _read_json(v_path, VERIFY_SCHEMA, problems) if v_path.is_file() else None
        if summary is not None:
            runs[sub.name] = MissionRun(sub.name, sub, summary, verify)
    if not runs and not problems:
        raise InputError(f"{folder}: expected <mission>/summary.json files (the output of "
                         f"amplan plan), found none")
    if problems:
        raise InputError(problems)
    return runs


# ---------------------------------------------------------------------------------- comparing

def _num(x) -> float | None:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _grow(mission: str, metric: str, b, n, rtol: float, atol: float, unit: str,
          out: list[Change]) -> None:
    """A quantity where larger is worse (durations, tracking errors)."""
    b, n = _num(b), _num(n)
    if b is None or n is None:
        return
    rel = (n - b) / b if b else math.inf if n > b else 0.0
    pct = f"{rel:+.1%}" if math.isfinite(rel) else "new > 0"
    if n > b * (1 + rtol) + atol:
        out.append(Change(mission, metric, b, n, REGRESSION,
                          f"{pct} (> {rtol:.1%}) {unit}".strip()))
    elif n < b * (1 - rtol) - atol:
        out.append(Change(mission, metric, b, n, IMPROVEMENT, f"{pct} {unit}".strip()))


def _margin(mission: str, metric: str, b, n, rtol: float, atol: float, out: list[Change]) -> None:
    b, n = _num(b), _num(n)
    if b is None or n is None:
        return
    if n < 0 <= b:
        out.append(Change(mission, metric, b, n, REGRESSION, "margin now negative (violated)"))
    elif b - n > rtol + atol:
        out.append(Change(mission, metric, b, n, REGRESSION,
                          f"dropped by {b - n:.3f} (> {rtol:g})"))


def _compare_mission(name: str, base: MissionRun, new: MissionRun, rtol: float, atol: float,
                     out: list[Change]) -> None:
    sb, sn = base.summary, new.summary
    stb, stn = sb.get("status"), sn.get("status")
    if stb != stn:
        if stb == "ok":
            why = sn.get("infeasible", {})
            detail = (f"waypoint '{why.get('waypoint')}': {why.get('constraint')}: "
                      f"{why.get('detail')}" if why else "")
            out.append(Change(name, "status", stb, stn, REGRESSION, detail))
        elif stn == "ok":
            out.append(Change(name, "status", stb, stn, IMPROVEMENT, "now feasible"))
        else:
            out.append(Change(name, "status", stb, stn, NOTE))
    if stb == "ok" and stn == "ok":
        for key in DURATIONS:
            _grow(name, key, sb.get(key), sn.get(key), rtol, atol, "", out)
    segb = {s.get("name"): s for s in sb.get("segments", []) if isinstance(s, dict)}
    segn = {s.get("name"): s for s in sn.get("segments", []) if isinstance(s, dict)}
    if stb == "ok" and stn == "ok":
        for seg in segb.keys() - segn.keys():
            out.append(Change(name, f"segment {seg}", "present", "missing", NOTE,
                              "segment removed"))
        for seg in segn.keys() - segb.keys():
            out.append(Change(name, f"segment {seg}", "missing", "present", NOTE, "segment added"))
    for seg, b in segb.items():
        n = segn.get(seg)
        if n is None:
            continue
        _grow(name, f"segment {seg} duration_s", b.get("duration_s"), n.get("duration_s"),
              rtol, atol, "", out)
        mb, mn = b.get("margins") or {}, n.get("margins") or {}
        for c in mb:
            _margin(name, f"segment {seg} margin {c}", mb.get(c), mn.get(c), rtol, atol, out)
    vb, vn = base.verify, new.verify
    if vb is not None and vn is not None:
        if vb.get("passed") is True and vn.get("passed") is False:
            out.append(Change(name, "verify passed", True, False, REGRESSION,
                              "; ".join(str(f) for f in vn.get("failures", [])) or "failed"))
        elif vb.get("passed") is False and vn.get("passed") is True:
            out.append(Change(name, "verify passed", False, True, IMPROVEMENT, "now passes"))
        for key in TRACKING_METRICS:
            _grow(name, f"verify {key}", vb.get(key), vn.get(key), rtol, atol, "", out)
    elif vb is not None:
        out.append(Change(name, "verify.json", "present", "missing", NOTE,
                          "not verified in the new run"))
    elif vn is not None:
        out.append(Change(name, "verify.json", "missing", "present", NOTE,
                          "not verified in the baseline"))


def compare_runs(base: dict[str, MissionRun], new: dict[str, MissionRun], *, rtol: float = 0.02,
                 atol: float = 1e-6, baseline_dir: Path = Path("."),
                 new_dir: Path = Path(".")) -> Comparison:
    """Compare two sets of runs (see the module docstring for the rules)."""
    if not (rtol >= 0 and atol >= 0):
        raise InputError(f"--rtol/--atol: expected ≥ 0, found {rtol}/{atol}")
    changes: list[Change] = []
    names = sorted(base.keys() | new.keys())
    for name in names:
        if name not in new:
            changes.append(Change(name, "mission", "present", "missing", REGRESSION,
                                  "no summary.json in the new run"))
        elif name not in base:
            changes.append(Change(name, "mission", "missing", "present", NOTE,
                                  f"new mission ({new[name].summary.get('status')})"))
        else:
            _compare_mission(name, base[name], new[name], rtol, atol, changes)
    return Comparison(Path(baseline_dir), Path(new_dir), rtol, atol, tuple(names), tuple(changes))


def compare_dirs(baseline: str | Path, new: str | Path, *, rtol: float = 0.02,
                 atol: float = 1e-6) -> Comparison:
    """Read both folders (InputError listing every unreadable file) and compare them."""
    problems: list = []
    runs = []
    for folder in (baseline, new):
        try:
            runs.append(read_runs(folder))
        except InputError as e:
            problems.extend(str(p) for p in e.problems or [e])
    if problems:
        raise InputError("\n".join(problems))
    return compare_runs(runs[0], runs[1], rtol=rtol, atol=atol, baseline_dir=Path(baseline),
                        new_dir=Path(new))


# ---------------------------------------------------------------------------------- printing

def _fmt(x) -> str:
    if isinstance(x, float):
        return f"{x:.4g}"
    return "-" if x is None else str(x)


def comparison_table(cmp: Comparison) -> str:
    """Every change (regressions first), then one line per mission and a verdict."""
    order = {REGRESSION: 0, IMPROVEMENT: 1, NOTE: 2}
    rows = sorted(cmp.changes, key=lambda c: (order[c.kind], c.mission, c.metric))
    lines = [f"compare {cmp.baseline} → {cmp.new} (rtol {cmp.rtol:g})"]
    if rows:
        wm = max(len("mission"), *(len(c.mission) for c in rows))
        wk = max(len("metric"), *(len(c.metric) for c in rows))
        lines.append(f"{'mission':{wm}s}  {'metric':{wk}s}  {'baseline':>10s}  {'new':>10s}  "
                     f"{'verdict':11s}  detail")
        for c in rows:
            lines.append(f"{c.mission:{wm}s}  {c.metric:{wk}s}  {_fmt(c.baseline):>10s}  "
                         f"{_fmt(c.new):>10s}  {c.kind:11s}  {c.detail}")
    else:
        lines.append("no differences beyond the tolerance")
    changed = {c.mission for c in cmp.changes}
    unchanged = [m for m in cmp.missions if m not in changed]
    reg = sorted({c.mission for c in cmp.regressions})
    lines.append(f"{len(cmp.missions)} missions: {len(reg)} with regressions"
                 + (f" ({', '.join(reg)})" if reg else "")
                 + f", {len({c.mission for c in cmp.improvements})} with improvements, "
                 f"{len(unchanged)} unchanged")
    lines.append("REGRESSION" if reg else "OK")
    return "\n".join(lines)
