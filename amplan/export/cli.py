"""`amplan inspect plan.mcap`: what a plan file holds (registered by amplan/cli.py).

Also runnable alone: `python -m amplan.export.cli plan.mcap`.
"""
from __future__ import annotations

import json
from pathlib import Path

import click

from ..console import echo
from ..text import printable


def _qos_words(qos: str) -> str:
    if not qos:
        return "(no offered_qos_profiles)"
    reliable = "reliability: 1" in qos or "reliability: reliable" in qos
    rel = "reliable" if reliable else "best-effort/other"
    dur = "transient-local" if "durability: 1" in qos or "durability: transient_local" in qos \
        else "volatile"
    return f"{rel}, {dur}"


def _report(info) -> dict:
    md = info.metadata.get("amplan", {})
    try:
        segments = json.loads(md.get("segments", "[]"))
    except ValueError:
        segments = []
    duration = (info.end_ns - info.start_ns) / 1e9
    per_sample = [t.count for t in info.topics if not t.latched]
    n = max(per_sample) if per_sample else 0
    measured = (n - 1) / duration if n > 1 and duration > 0 else None
    return {
        "file": info.path, "profile": info.profile, "library": info.library,
        "message_count": info.message_count, "chunk_count": info.chunk_count,
        "compression": [c or "none" for c in info.compressions] or ["none"],
        "statistics": info.has_statistics,
        "start_ns": info.start_ns, "end_ns": info.end_ns, "duration_s": duration,
        "samples": n, "rate_hz": float(md["rate_hz"]) if "rate_hz" in md else None,
        **_framing(md),
        "measured_rate_hz": measured,
        "topics": [{"topic": t.name, "type": t.msgtype, "count": t.count,
                    "qos": _qos_words(t.qos)} for t in info.topics],
        "segments": segments,
        "metadata": {k: v for k, v in md.items() if k != "segments"},
        "other_metadata": {k: v for k, v in info.metadata.items() if k != "amplan"},
        "attachments": [{"name": a.name, "media_type": a.media_type, "size": a.size}
                        for a in info.attachments],
    }


def _framing(md: dict) -> dict:
    """Where the mission starts and ends in the file (s after its first message); lead-in and
    tail (s). Files before format 2 have neither: the mission is the whole file."""
    def num(key: str, default: float = 0.0) -> float:
        try:
            return float(md.get(key, default))
        except ValueError:
            return float("nan")
    start = num("mission_start_s")
    return {"mission_start_s": start, "mission_end_s": start + num("mission_end_s",
                                                                   num("duration_s")),
            "lead_in_s": num("lead_in_s"), "tail_s": num("tail_s")}


def _print(r: dict) -> None:
    def line(text: str) -> None:  # one line each: newlines in values are escaped too
        echo(printable(text))

    md = r["metadata"]
    line(f"{r['file']}")
    if md:
        line(f"  mission '{md.get('mission_name', '?')}', vehicle '{md.get('vehicle_name', '?')}', "
             f"planner {md.get('planner', '?')}, feedforward "
             f"{'yes' if md.get('has_feedforward') == 'true' else 'no'}")
    else:
        line("  (no 'amplan' metadata record: not written by amplan)")
    line(f"  profile {r['profile'] or '(none)'}, library {r['library']}")
    line(f"  {r['message_count']} messages in {r['chunk_count']} chunks, compression "
         f"{', '.join(r['compression'])}, statistics {'yes' if r['statistics'] else 'no'}, CRCs ok")
    rate = f"{r['rate_hz']:g} Hz" if r["rate_hz"] is not None else "unknown"
    meas = f" (measured {r['measured_rate_hz']:.4g} Hz)" if r["measured_rate_hz"] else ""
    line(f"  rate {rate}{meas}, {r['samples']} samples, duration {r['duration_s']:.3f} s, "
         f"start {r['start_ns'] // 1_000_000_000}.{r['start_ns'] % 1_000_000_000:09d} s")
    line(f"  the mission starts {r['mission_start_s']:.3f} s into the file and ends at "
         f"{r['mission_end_s']:.3f} s (lead-in {r['lead_in_s']:.3f} s of hover at the start "
         f"pose, tail {r['tail_s']:.3f} s of hold at the final pose)")
    line("")
    line("topics:")
    wt = max([len("topic")] + [len(t["topic"]) for t in r["topics"]])
    wy = max([len("type")] + [len(t["type"]) for t in r["topics"]])
    line(f"  {'topic':<{wt}}  {'type':<{wy}}  {'count':>6}  qos")
    for t in r["topics"]:
        line(f"  {t['topic']:<{wt}}  {t['type']:<{wy}}  {t['count']:>6}  {t['qos']}")
    line("")
    line(f"segments (mission time; file time = mission time + {r['mission_start_s']:.3f} s):")
    if not r["segments"]:
        line("  (none recorded)")
    else:
        wn = max([len("name")] + [len(s["name"]) for s in r["segments"]])
        line(f"  {'index':>5}  {'name':<{wn}}  {'start s':>9}  {'move end s':>10}  "
             f"{'end s':>9}  gripper")
        for s in r["segments"]:
            line(f"  {s['index']:>5}  {s['name']:<{wn}}  {s['t_start']:>9.3f}  "
                 f"{s['t_move_end']:>10.3f}  {s['t_end']:>9.3f}  {s.get('gripper') or '-'}")
    line("")
    line("metadata (amplan):" if md else "metadata:")
    for k, v in md.items():
        line(f"  {k}: {v}")
    for name, rec in r["other_metadata"].items():
        line(f"  [{name}] " + ", ".join(f"{k}={v}" for k, v in rec.items()))
    if r["attachments"]:
        line("")
        line("attachments:")
        for a in r["attachments"]:
            line(f"  {a['name']}  {a['media_type']}  {a['size']} bytes")


@click.command("inspect")
@click.argument("plan", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print one JSON document instead of text.")
def inspect(plan: Path, as_json: bool) -> None:
    """Show the topics (types, message counts), rate, duration, segment table and metadata of a
    plan file PLAN (an MCAP written by `amplan plan`). Every CRC is checked.

    \b
    Examples:
      amplan inspect outputs/task1/plan.mcap
      amplan inspect --json outputs/task1/plan.mcap | jq .segments

    Exit code 2 when the file is unreadable or corrupted.
    """
    from ..errors import AmplanError
    from .reader import check_metadata, mcap_info

    try:
        info = mcap_info(plan)
        if "amplan" in info.metadata:  # what the report reads from it must be sound
            check_metadata(str(plan), info.metadata["amplan"])
    except AmplanError as e:
        echo(f"error: {e}", err=True)
        raise SystemExit(e.exit_code) from None
    r = _report(info)
    if as_json:
        echo(json.dumps(r, indent=2, sort_keys=False))
    else:
        _print(r)


if __name__ == "__main__":
    inspect()
