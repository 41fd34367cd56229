"""amplan.report.plots: plots for real small plans (k = 0 and k = 4), with and without tracking.

Checks: the expected files, valid PNGs of the documented pixel size, no version/date metadata,
byte-identical output across processes (determinism), stale plots removed, infeasible results,
and that `import amplan.report.plots` does not import matplotlib.
"""
from __future__ import annotations

import dataclasses
import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PNG_SIG = b"\x89PNG\r\n\x1a\n"

# Small missions on shipped vehicles: a quadrotor with a fixed camera boom (k = 0) and the
# 4-DoF camera arm (k = 4). Plants by absolute path so the files can live anywhere.
MISSIONS = {
    "k0": f"""
name: report k0
plant: {ROOT / 'plants' / 'quad_boom.yaml'}
rate_hz: 20
start: {{base_position: [0.0, 0.0, 1.5], yaw: 0.0}}
limits:
  corridor: {{lo: [-2.0, -2.0, 0.8], hi: [4.0, 4.0, 3.0]}}
waypoints:
  - {{name: east, position: [1.2, 0.0, 1.6], rpy: [0.0, 0.3, 0.0], hold_s: 0.5}}
  - {{name: stay, position: [1.2, 0.0, 1.6], rpy: [0.0, 0.3, 0.0], hold_s: 0.3}}  # pure hold
""",
    "k4": f"""
name: report k4
plant: {ROOT / 'plants' / 'am4dof_camera.yaml'}
rate_hz: 20
start: {{base_position: [0.0, 0.0, 1.5], yaw: 0.0, joints: [0.0, 0.6, -0.3, 0.0]}}
limits:
  corridor: {{lo: [-1.0, -3.0, 0.8], hi: [3.0, 3.0, 3.0]}}
  base_velocity: 1.0
  body_rate: [2.0, 2.0, 1.0]
  tilt: 0.35
waypoints:
  - {{name: west_face, position: [1.7, 0.0, 1.5], rpy: [0.0, 0.2, 0.0], hold_s: 0.5}}
  - {{name: home, position: [0.4, 0.0, 1.5], rpy: [0.0, 0.0, 0.0], hold_s: 0.3}}
""",
}
ALL = ["flat_outputs.png", "base.png", "body_rates.png", "joints.png", "rotors.png",
       "margins.png", "tracking.png", "path3d.png"]


def plan_for(key: str, folder: Path):
    from amplan.mission import load_missions
    from amplan.plan.planner import plan_mission

    path = folder / f"mission_{key}.yaml"
    path.write_text(MISSIONS[key])
    res = plan_mission(load_missions(path)[0], toppra=False)
    assert res.status == "ok", res.error
    return res


def synthetic_tracking(plan):
    """Small smooth errors (mm level) and a short rotor-saturation window."""
    from amplan.verify.types import Tracking

    t = plan.t
    base = np.stack([8e-3 * np.sin(1.3 * t), 3e-3 * np.cos(2.1 * t), 12e-3 * np.sin(0.7 * t)], 1)
    tool = 1.4 * base + 4e-3 * np.sin(3.0 * t)[:, None]
    sat = (t > 0.5) & (t < 0.8)
    return Tracking(t, base, tool, plan.segment.copy(), sat)


def run(key: str, out: Path, with_tracking: bool) -> list[Path]:
    """Plan mission `key` in `out`'s parent and write its plots to `out` (also used by the
    determinism subprocess)."""
    from amplan.report.plots import make_plots

    out.parent.mkdir(parents=True, exist_ok=True)
    res = plan_for(key, out.parent)
    return make_plots(res, out, synthetic_tracking(res.plan) if with_tracking else None)


def png_info(path: Path) -> tuple[int, int, list[bytes]]:
    """(width, height, text-chunk payloads) of a PNG; asserts its structure and CRCs."""
    data = path.read_bytes()
    assert data[:8] == PNG_SIG, path
    pos, chunks = 8, []
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos:pos + 4])
        kind = data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + n]
        (crc,) = struct.unpack(">I", data[pos + 8 + n:pos + 12 + n])
        assert zlib.crc32(kind + body) == crc, f"{path}: bad CRC in {kind!r}"
        chunks.append((kind, body))
        pos += 12 + n
    assert chunks[0][0] == b"IHDR" and chunks[-1][0] == b"IEND"
    w, h = struct.unpack(">II", chunks[0][1][:8])
    texts = [b for k, b in chunks if k in (b"tEXt", b"zTXt", b"iTXt", b"tIME")]
    return w, h, texts


def expected_px(name: str, res) -> tuple[int, int]:
    from amplan.report.plots import DPI, figure_size

    w, h = figure_size(name, k=res.mission.vehicle.k, n_segments=len(res.segments))
    return round(w * DPI), round(h * DPI)


@pytest.fixture(scope="module")
def k4_plots(tmp_path_factory):
    folder = tmp_path_factory.mktemp("k4")
    res = plan_for("k4", folder)
    from amplan.report.plots import make_plots

    had_pyplot = "matplotlib.pyplot" in sys.modules
    paths = make_plots(res, folder / "plots", synthetic_tracking(res.plan))
    return res, folder / "plots", paths, had_pyplot


@pytest.fixture(scope="module")
def k0_plots(tmp_path_factory):
    folder = tmp_path_factory.mktemp("k0")
    res = plan_for("k0", folder)
    from amplan.report.plots import make_plots

    plots = folder / "plots"
    plots.mkdir()
    for stale in ("joints.png", "tracking.png", "notes.txt"):  # left by an earlier plan
        (plots / stale).write_bytes(b"old")
    return res, plots, make_plots(res, plots)


def test_import_does_not_load_matplotlib():
    code = "import sys, amplan.report.plots; print(sorted(m for m in sys.modules if 'matplotlib' in m))"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"


def test_k4_with_tracking_writes_every_plot(k4_plots):
    res, plots, paths, had_pyplot = k4_plots
    assert [p.name for p in paths] == ALL
    assert all(p.parent == plots for p in paths)
    assert sorted(p.name for p in plots.iterdir()) == sorted(ALL)  # no temporary files left
    for p in paths:
        w, h, texts = png_info(p)
        assert (w, h) == expected_px(p.name, res), p.name
        assert not any(b"matplotlib" in t or b"Software" in t for t in texts), (p.name, texts)
        assert p.stat().st_size > 10_000, p.name  # something was drawn
    if not had_pyplot:
        assert "matplotlib.pyplot" not in sys.modules


def test_joint_rows_and_margin_grid_scale_with_the_plan(k4_plots):
    res, plots, _, _ = k4_plots
    from amplan.report.plots import DPI, figure_size

    assert res.mission.vehicle.k == 4 and len(res.segments) == 2
    assert png_info(plots / "joints.png")[1] == round(figure_size("joints.png", k=4)[1] * DPI)
    assert figure_size("joints.png", k=4)[1] > figure_size("joints.png", k=1)[1]
    assert figure_size("margins.png", n_segments=8)[1] > figure_size("margins.png",
                                                                     n_segments=2)[1]
    assert figure_size("base.png", k=0)[0] == figure_size("base.png", k=7)[0]  # fixed size


def test_k0_without_tracking_skips_joints_and_removes_stale_plots(k0_plots):
    res, plots, paths = k0_plots
    assert res.mission.vehicle.k == 0
    assert [s.evaluation is None for s in res.segments] == [False, True]  # a move, a pure hold
    names = [p.name for p in paths]
    assert names == [n for n in ALL if n not in ("joints.png", "tracking.png")]
    # plots of an earlier plan are gone; foreign files are left alone
    assert sorted(p.name for p in plots.iterdir()) == sorted(names + ["notes.txt"])
    for p in paths:
        assert png_info(p)[:2] == expected_px(p.name, res), p.name


def test_plots_are_byte_identical_across_processes(k0_plots, tmp_path):
    """A fresh interpreter (other hash seed, other default backend) plans and plots the k = 0
    mission again: every PNG must be byte-identical."""
    _, plots, paths = k0_plots
    out = tmp_path / "again" / "plots"
    code = ("import sys; from pathlib import Path; sys.path.insert(0, sys.argv[1]); "
            "import test_report as t; t.run('k0', Path(sys.argv[2]), False)")
    env = dict(os.environ, PYTHONHASHSEED="12345", MPLBACKEND="pdf")
    subprocess.run([sys.executable, "-c", code, str(ROOT / "tests"), str(out)], cwd=ROOT,
                   env=env, check=True, capture_output=True)
    assert sorted(q.name for q in out.iterdir()) == sorted(p.name for p in paths)
    for p in paths:
        assert (out / p.name).read_bytes() == p.read_bytes(), f"{p.name} differs between runs"


def test_infeasible_result(k4_plots, tmp_path):
    from amplan.report.plots import make_plots

    res = k4_plots[0]
    # the failure happened at the second waypoint: the first segment's margins are still shown
    partial = dataclasses.replace(res, status="infeasible", plan=None, segments=res.segments[:1])
    (tmp_path / "base.png").write_bytes(b"old")
    paths = make_plots(partial, tmp_path)
    assert [p.name for p in paths] == ["margins.png"]
    assert not (tmp_path / "base.png").exists()
    assert png_info(paths[0])[:2] == expected_px("margins.png", partial)
    nothing = dataclasses.replace(partial, segments=())
    assert make_plots(nothing, tmp_path) == []
    assert not (tmp_path / "margins.png").exists()
