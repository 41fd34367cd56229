"""The optimal mode (issue 13): the optimizer's multi-piece path, certified by the exact dilation.

- every shipped mission's optimal plan passes an independent dense check with the numpy map;
- no optimal segment is longer than its presolve (through the CLI: `--mode presolve` against the
  default mode, summary.json);
- the pieces are C⁴ at their breaks and hover at both ends (zero derivatives 1 … 4);
- a long straight move bound by the base velocity flies within 1.2× distance / v_max;
- raising the kinetic-energy weight lengthens the plan and lowers its energy, monotonically;
- plan (MCAP export, verify, plots), inspect, compare and the feedforward (Ruckig) study run on
  multi-piece segments through the CLI.
Real planner, real FMU, no mocks.
"""
from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from functools import lru_cache

import numpy as np
import pytest

from amplan.mission import load_missions
from amplan.mission.types import Objective
from amplan.plan.constraints import SegmentConstraints, control_samples
from amplan.plan.planner import plan_mission
from amplan.plan.poly import KNOT_DERIVS, speed_energy
from amplan.plan.temporal import DENSE, MIN_DENSE_SAMPLES
from amplan.vehicle import VehicleModel
from conftest import ROOT

TASKS = sorted((ROOT / "tasks").glob("*.yaml"))
PLANT = ROOT / "plants"


def amplan(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "amplan.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


@lru_cache(maxsize=None)
def planned(path: str):
    (m,) = load_missions(path)
    res = plan_mission(m, toppra=False)
    assert res.status == "ok", res.error
    return m, res, VehicleModel(m.vehicle)


@pytest.mark.parametrize("task", TASKS, ids=lambda p: p.stem)
def test_optimal_plans_pass_the_independent_dense_check(task):
    m, res, vm = planned(str(task))
    moving = [s for s in res.segments if s.path is not None]
    assert any(s.pieces > 1 and s.optimizer.status == "improved" for s in moving)
    for s in moving:
        # the numpy reference, independent of the compiled map the certificate used; every
        # dense sample (not only those the search refined), the corridor box of each piece
        sc = SegmentConstraints(vm, m.limits, s.piece_boxes or None, backend="numpy")
        dense = np.union1d(control_samples(s.T, m.rate_hz, DENSE),
                           np.linspace(0.0, 1.0, MIN_DENSE_SAMPLES))
        ev = sc.evaluate(s.path, s.T, dense)
        assert ev.feasible, f"{s.name}: {ev.violations()}"
        assert s.T <= s.T_presolve + 1e-9, s.name


@pytest.mark.parametrize("task", TASKS, ids=lambda p: p.stem)
def test_optimal_paths_are_c4_and_hover_at_both_ends(task):
    _, res, _ = planned(str(task))
    for s in res.segments:
        if s.path is None:
            continue
        p = s.path
        for d in range(1, KNOT_DERIVS):  # hover: derivatives 1 … 4 vanish at both ends
            for j, u in ((0, 0.0), (-1, 1.0)):
                e = _end_basis(p.order, d, u)
                h = p.breaks[1] - p.breaks[0] if j == 0 else p.breaks[-1] - p.breaks[-2]
                tol = 1e3 * np.finfo(float).eps * np.abs(p.ctrl[j]).max() * np.abs(e).sum() / h ** d
                assert np.abs(p.ctrl[j].T @ e / h ** d).max() <= tol, (s.name, d, u)
        for b in p.breaks[1:-1]:  # one-sided values at each inner break agree (C⁴)
            j = int(np.searchsorted(p.breaks, b)) - 1
            h0, h1 = p.breaks[j + 1] - p.breaks[j], p.breaks[j + 2] - p.breaks[j + 1]
            scale = np.abs(p.ctrl[j:j + 2]).max()
            for d in range(KNOT_DERIVS):
                e0, e1 = _end_basis(p.order, d, 1.0), _end_basis(p.order, d, 0.0)
                left = p.ctrl[j].T @ e0 / h0 ** d
                right = p.ctrl[j + 1].T @ e1 / h1 ** d
                # agreement up to the rounding of the control points (1e3 ulps each), which
                # the differences of order d amplify by Σ|e|/hᵈ
                tol = 1e3 * np.finfo(float).eps * scale * (np.abs(e0).sum() / h0 ** d
                                                           + np.abs(e1).sum() / h1 ** d)
                assert np.abs(left - right).max() <= tol, (s.name, d)


def _end_basis(m: int, d: int, u: float) -> np.ndarray:
    """d-th derivative of the degree-m Bernstein basis at u ∈ {0, 1}, by forward differences
    (m!/(m − d)! Δᵈ), independent of amplan.plan.poly."""
    from math import comb, factorial

    out = np.zeros(m + 1)
    f = factorial(m) / factorial(m - d)
    for i in range(d + 1):
        k = i if u == 0.0 else m - d + i
        out[k] += f * (-1) ** (d - i) * comb(d, i)
    return out


def test_optimal_never_longer_than_presolve_through_the_cli(tmp_path):
    for task in TASKS:
        opt, pre = tmp_path / "opt", tmp_path / "pre"
        for out, mode in ((opt, []), (pre, ["--mode", "presolve"])):
            r = amplan("plan", task, "-o", out, "--no-verify", "--no-plots", "--no-toppra", *mode)
            assert r.returncode == 0, r.stderr
    for task in TASKS:
        a = json.loads((opt / task.stem / "summary.json").read_text())
        b = json.loads((pre / task.stem / "summary.json").read_text())
        assert a["mode"] == "optimal" and b["mode"] == "presolve"
        for sa, sb in zip(a["segments"], b["segments"]):
            assert sa["duration_s"] <= sb["duration_s"], sa["name"]
            assert sa["presolve_duration_s"] == sb["duration_s"], sa["name"]
            # the contract's new fields
            assert sa["pieces"] == len(sa["piece_durations_s"])
            if sa["pieces"]:
                assert sum(sa["piece_durations_s"]) == pytest.approx(sa["duration_s"], abs=1e-5)
                assert sa["objective"]["time_s"] == pytest.approx(sa["duration_s"], abs=1e-6)
                o = sa["optimizer"]
                assert o["name"] == "scp" and (o["status"] == "improved" or
                                                o["status"].startswith("fallback: "))
                assert o["improvement_over_presolve"] == pytest.approx(
                    1 - sa["duration_s"] / sa["presolve_duration_s"], abs=1e-5)
                assert sb["optimizer"]["status"] == "presolve mode"
                assert sb["pieces"] == len(sb["piece_durations_s"]) >= 1


LONG = f"""\
name: long straight move
plant: {PLANT / 'quad_boom.yaml'}
rate_hz: 20
start:
  base_position: [0.0, 0.0, 1.5]
  yaw: 0.0
limits:
  base_velocity: 1.0
waypoints:
  - name: far
    position: [{10.0 + 0.38}, 0.0, 1.45]
    rpy: [0.0, 0.3, 0.0]
    hold_s: 0.5
"""


def test_long_straight_move_flies_near_distance_over_v_max(tmp_path):
    """10 m along x at |ṗ_eb,x| ≤ 1 m/s: no duration is shorter than 10 s; the ramps at both
    ends (tilt, body rate, body torque) are a small part of a move this long, so a time-optimal
    planner flies within 1.2× of it (a single hover-to-hover polynomial needs 2.46×)."""
    f = tmp_path / "long.yaml"
    f.write_text(LONG)
    (m,) = load_missions(f)
    res = plan_mission(m, toppra=False)
    assert res.status == "ok", res.error
    (s,) = [x for x in res.segments if x.path is not None]
    D = abs(s.end.p_eb[0] - s.start.p_eb[0])
    assert D == pytest.approx(10.0, abs=1e-6)
    assert D / 1.0 <= s.T <= 1.2 * D / 1.0
    assert s.binding in ("base_velocity", "body_torque", "body_rate", "tilt")
    assert s.T_presolve >= 2.0 * D  # what one piece under a uniform dilation needs


SHORT = LONG.replace(f"{10.0 + 0.38}", f"{2.0 + 0.38}")


def test_kinetic_energy_weight_lengthens_the_plan_and_lowers_its_energy(tmp_path):
    """J = T + w·E: a larger w is worth a longer, lower-energy flight (cruise near 1/√w m/s).
    From the default weight (time-optimal: 10 m/s is above the 1 m/s limit) to weights whose
    cruise speed is below the limit (w > 1), where the energy term sets the duration; all of
    them below the presolve duration (2.46 × 2 m / 1 m/s), which caps T."""
    f = tmp_path / "short.yaml"
    f.write_text(SHORT)
    (m,) = load_missions(f)
    out = []
    for w in (0.01, 2.0, 3.0, 4.0):
        mw = replace(m, planner=replace(m.planner, objective=Objective(w)))
        res = plan_mission(mw, toppra=False)
        assert res.status == "ok", res.error
        (s,) = [x for x in res.segments if x.path is not None]
        assert s.T <= s.T_presolve
        E = speed_energy(s.path, m.planner.weights) / s.T
        assert E == pytest.approx(s.energy, rel=1e-9)
        out.append((s.T, E))
    T, E = np.array(out).T
    assert np.all(np.diff(T) > 0), T
    assert np.all(np.diff(E) < 0), E


def test_plan_verify_plots_inspect_compare_and_study_on_multi_piece_segments(tmp_path):
    task = ROOT / "tasks" / "pick_place_3dof.yaml"
    opt, pre = tmp_path / "opt", tmp_path / "pre"
    r = amplan("plan", task, "-o", opt)
    assert r.returncode == 0, r.stderr
    d = opt / "pick_place_3dof"
    summary = json.loads((d / "summary.json").read_text())
    assert max(s["pieces"] for s in summary["segments"]) > 1
    verify = json.loads((d / "verify.json").read_text())
    assert verify["passed"] is True
    assert sorted(p.name for p in (d / "plots").glob("*.png"))
    r = amplan("inspect", d / "plan.mcap")
    assert r.returncode == 0, r.stderr
    r = amplan("plan", task, "-o", pre, "--mode", "presolve", "--no-plots")
    assert r.returncode == 0, r.stderr
    # compare reads multi-piece summaries: none against itself; against the presolve plan the
    # shorter durations are no regression (its smaller margins and tracking may be reported)
    r = amplan("compare", opt, opt)
    assert r.returncode == 0, r.stdout + r.stderr
    r = amplan("compare", pre, opt)
    assert r.returncode in (0, 1), r.stdout + r.stderr
    lines = r.stdout.splitlines()
    move = [line.split() for line in lines if " move_duration_s " in line]
    assert move and move[0][4] == "improvement", r.stdout
    assert not any("duration_s" in line and " regression " in line for line in lines), r.stdout
    r = amplan("feedforward-study", ROOT / "tasks" / "case1_boom.yaml", "-o", tmp_path / "study")
    assert r.returncode == 0, r.stderr
    study = json.loads((tmp_path / "study" / "compare.json").read_text())
    runs = {x["label"]: x for x in study["runs"]}
    assert runs["flatness, full FF"]["passed"]
    assert runs["waypoint retimed to flatness"]["duration_s"] >= runs["flatness, full FF"]["duration_s"]
