"""Test helper: is a mission output folder one consistent set? (issue 14, item 4)

Read with independent readers (json, hashlib, Pillow), not with amplan's own code: summary.json,
verify.json and every plots/*.png must name the plan.mcap beside them by its sha256 (summary.json
`plan_sha256` null, no verify.json and no plan.mcap for a mission without a plan), and no
temporary file may be left anywhere below the folder.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

PNG_KEY = "amplan:plan_sha256"   # the PNG text chunk (README, plots)


def png_plan_digest(path: Path) -> str | None:
    from PIL import Image

    with Image.open(path) as im:
        return getattr(im, "text", {}).get(PNG_KEY)


def assert_one_set(folder: Path) -> str | None:
    """Assert `folder` is one consistent set; returns the plan's digest (None: no plan.mcap)."""
    folder = Path(folder)
    plan = folder / "plan.mcap"
    digest = hashlib.sha256(plan.read_bytes()).hexdigest() if plan.exists() else None
    names = {}
    if (folder / "summary.json").exists():
        names["summary.json"] = json.loads((folder / "summary.json").read_text()).get(
            "plan_sha256", "(no plan_sha256 field)")
    if (folder / "verify.json").exists():
        names["verify.json"] = json.loads((folder / "verify.json").read_text()).get(
            "plan_sha256", "(no plan_sha256 field)")
    for png in sorted((folder / "plots").glob("*.png")):
        names[f"plots/{png.name}"] = png_plan_digest(png)
    wrong = {k: v for k, v in names.items() if v != digest}
    assert not wrong, f"{folder}: plan.mcap is {digest}, but these name another plan: {wrong}"
    assert digest is not None or "verify.json" not in names, "verify.json without a plan"
    temps = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*.tmp"))
    assert not temps, f"{folder}: temporary files left: {temps}"
    return digest
