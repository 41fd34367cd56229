"""amplan verify: closed-loop co-simulation of plan.mcap files with the real plant FMU."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from amplan.export import read_mcap
from amplan.mission.types import ExportOptions
from amplan.verify.cosim import InitialState, PlantSim
from amplan.verify.run import CONTROL_HZ, Gains, run_verify

from conftest import ROOT, plan_to_mcap, short_move_mission
MISSION = short_move_mission("short_move", 1.0)


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory):
    return plan_to_mcap(tmp_path_factory.mktemp("verify"), "plan", MISSION)


@pytest.fixture(scope="module")
def runs(plan_file):
    m, path = plan_file
    return {ff: run_verify(path, path.with_name(f"verify_{ff}.json"), mission=m, feedforward=ff)
            for ff in ("full", "velocity", "none")}


def test_verify_json_contract(runs, plan_file):
    _, path = plan_file
    rep = json.loads(path.with_name("verify_full.json").read_text())
    for key in ("schema", "passed", "feedforward", "plant", "tool_rms_m", "tool_max_m", "base_rms_m",
                "base_max_m", "final_tool_error_m", "rotor_saturation_s", "realtime_factor",
                "tolerances", "segments"):
        assert key in rep, key
    assert rep["schema"] == "amplan.verify/1" and rep["feedforward"] == "full"
    assert rep["plant"].endswith(".fmu") and Path(rep["plant"]).is_file()
    assert [s["name"] for s in rep["segments"]] == ["ahead"]
    assert rep == runs["full"].report


def _delay(m, rate_hz: float) -> float:
    """The effective input delay of the flown loop (s): the rotors' first-order lag, half a
    setpoint period of zero-order hold, one control period."""
    return m.vehicle.rotor_time_constant + 0.5 / rate_hz + 1.0 / CONTROL_HZ


def test_full_feedforward_flies_the_plan_within_tolerance(runs, plan_file):
    """With full feedforward the tracking error comes from the input delay alone: the plant
    flies the plan about δ late (rotor lag, setpoint hold, control period), so the error is at
    most δ·|v_tool| — the feedback only reduces it. The final error, after the 1 s hold, is a
    settled hover."""
    m, path = plan_file
    r = runs["full"].report
    assert runs["full"].passed, r["failures"]
    # within the mission's tolerances (the optimal mode flies at the limits: its tracking is
    # not the presolve's ~10 mm), and settled at the end of the hold
    assert r["tool_rms_m"] < r["tolerances"]["tool_rms_m"] and r["final_tool_error_m"] < 0.01
    rec = read_mcap(path)
    speed = np.linalg.norm(np.gradient(rec.tool_position, rec.t, axis=0), axis=1)
    d = _delay(m, rec.rate_hz)
    assert r["tool_rms_m"] <= d * float(np.sqrt(np.mean(speed ** 2))), (r, d)
    assert r["tool_max_m"] <= d * float(speed.max()), (r, d)
    assert r["rotor_saturation_s"] == 0.0


def _open_loop(path, fmu, rate_hz: float, window: float):
    """The FMU fed the plan's own rotor thrusts and joint efforts (zero-order hold at the
    setpoint rate, steps of the control period), no controller: base and tool positions at
    the plan's sample times t ≤ window (linear between steps, as verify samples)."""
    rec = read_mcap(path)
    init = InitialState(p=rec.base_position[0], quat=rec.base_quat[0], v=rec.base_velocity[0],
                        omega=rec.body_rates[0], eta=rec.joint_position[0],
                        deta=rec.joint_velocity[0], rotor_thrust=rec.rotor_thrust[0])
    dt = 1.0 / CONTROL_HZ
    steps = int(np.ceil(window / dt)) + 1
    t, base, tool = [0.0], [rec.base_position[0]], [rec.tool_position[0]]
    with PlantSim(fmu, initial_state=init) as sim:
        for n in range(steps):
            i = min(int(np.floor(n * dt * rate_hz + 1e-9)), rec.n_samples - 1)
            sim.step(dt, rec.rotor_thrust[i], rec.joint_effort[i])
            st = sim.state()
            t.append((n + 1) * dt)
            base.append(st.p)
            tool.append(st.tool_position)
    sel = rec.t <= window
    ts = rec.t[sel]
    interp = [np.column_stack([np.interp(ts, t, np.array(x)[:, d]) for d in range(3)])
              for x in (base, tool)]
    return ts, interp[0] - rec.base_position[sel], interp[1] - rec.tool_position[sel], rec


def test_feedforward_alone_flies_the_plan_open_loop(tmp_path):
    """The physics oracle of the feedforward: with every feedback gain at ~0, `verify --
    feedforward full` sends the planned inputs (thrust vector, body torques, joint efforts)
    and nothing else, so the FMU must fly as it does when fed the plan's rotor thrusts and
    efforts directly — and that follows the plan, up to the input delay, over a short window
    (open loop, the attitude is marginally stable: errors grow after a few tenths of a second).
    A feedforward term dropped or wrong (e.g. the body torques) shows at once."""
    # no lead-in or tail: open loop, a hover of a few seconds would drift before the move
    m, path = plan_to_mcap(tmp_path, "ol", short_move_mission("open_loop", 0.0),
                           ExportOptions(lead_in_s=0.0, tail_s=0.0))
    off = 1e-9
    gains = Gains(pos_wn=off, pos_zeta=0.0, pos_ki=off, settle_s=0.0, att_wn=off,
                  att_zeta=0.0, joint_wn=off, joint_zeta=0.0)
    vo = run_verify(path, None, mission=m, feedforward="full", gains=gains)
    # open loop the attitude error grows as t² and the flights' difference with its square:
    # the window shrinks as the plan gets faster (0.25 s for the optimal mode's time law)
    window = 0.25
    ts, base_ol, tool_ol, rec = _open_loop(path, vo.report["plant"], m.rate_hz, window)
    sel = vo.tracking.t <= window
    np.testing.assert_allclose(vo.tracking.t[sel], ts)
    # verify's commands are f = D⁺[F_ff·R e3, τ_ff]: the thrust projected on the actual
    # attitude, |F|·cos(attitude error) — second order in the attitude error (a few hundredths
    # of a rad over the window): the two flights coincide to under 1 mm
    assert np.abs(vo.tracking.base_error[sel] - base_ol).max() < 1e-3
    assert np.abs(vo.tracking.tool_error[sel] - tool_ol).max() < 1e-3
    # and they follow the plan up to the input delay δ (plan(t − δ) vs plan(t): ≤ δ·|v|) over
    # the window, before the open-loop drift adds its share
    speed = np.linalg.norm(np.gradient(rec.tool_position, rec.t, axis=0), axis=1)
    early = ts <= window
    bound = _delay(m, rec.rate_hz) * float(speed[: early.sum()].max())
    assert np.linalg.norm(tool_ol[early], axis=1).max() <= bound, bound
    moved = np.linalg.norm(rec.tool_position[early.sum() - 1] - rec.tool_position[0])
    assert moved > 2 * bound   # the plan moves: following it is not trivial


def test_feedforward_ordering_like_the_paper(runs):
    """Wei et al. Fig. 4: feedforward from the flatness map improves tracking."""
    rms = {ff: runs[ff].report["tool_rms_m"] for ff in runs}
    assert rms["full"] < rms["velocity"] < rms["none"], rms
    assert runs["full"].report["base_rms_m"] < runs["none"].report["base_rms_m"]


def test_tracking_series_is_consistent_with_the_report(runs):
    tr = runs["full"].tracking
    n = np.linalg.norm(tr.tool_error, axis=1)
    # RMS over the mission's own samples, the maximum over the whole file (lead-in, tail)
    m = tr.in_mission
    assert m.sum() < n.shape[0] and tr.t[0] < 0 < tr.t[m][0] + 1e-9
    assert np.isclose(np.sqrt(np.mean(n[m] ** 2)), runs["full"].report["tool_rms_m"], atol=1e-6)
    assert np.isclose(n.max(), runs["full"].report["tool_max_m"], atol=1e-6)
    assert np.all(np.diff(tr.t) > 0)


def test_mass_mismatch_degrades_tracking_but_flies(plan_file, runs):
    m, path = plan_file
    heavy = run_verify(path, None, mission=m, feedforward="full", mass_scale=1.1, inertia_scale=1.2)
    assert heavy.report["mass_scale"] == 1.1
    assert heavy.report["tool_rms_m"] > runs["full"].report["tool_rms_m"]
    assert heavy.report["tool_max_m"] < 0.15  # still flies


def test_tolerances_come_from_the_planned_mission_file_only(tmp_path, caplog):
    """Without a mission, verify takes the tolerances from the mission file the plan's metadata
    names, a path on this machine named by a file that may come from anyone: only while that
    file is byte for byte the one planned (its sha256 in the metadata); an edited file gives
    a warning and the defaults."""
    import logging

    strict = MISSION + "verify:\n  tool_rms_m: 0.004\n  tool_max_m: 0.01\n"
    _, path = plan_to_mcap(tmp_path, "strict", strict)
    planned = run_verify(path, None).report["tolerances"]
    assert planned["tool_rms_m"] == 0.004 and planned["tool_max_m"] == 0.01
    (tmp_path / "strict.yaml").write_text(strict + "# edited after planning\n")
    with caplog.at_level(logging.WARNING, logger="amplan"):
        edited = run_verify(path, None).report["tolerances"]
    assert edited["tool_rms_m"] == 0.05 and edited["tool_max_m"] == 0.15   # README's defaults
    assert "changed since planning" in caplog.text


def test_verify_beside_the_plan_holds_the_mission_folders_lock(plan_file):
    """verify.json beside plan.mcap belongs to the mission folder's set: while another run
    holds the folder (here this process, through its own open file), verify exits 2 naming
    it and writes nothing; once free, it verifies and leaves no lock file behind."""
    from amplan.mission_folder import LOCK_NAME, FolderLocks

    _, path = plan_file
    out = path.with_name("verify.json")
    out.unlink(missing_ok=True)
    cmd = [sys.executable, "-m", "amplan.cli", "verify", str(path)]
    with FolderLocks([path.parent]):
        r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert f"{path.parent}: in use by another amplan run" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text())["passed"] is True
    assert not (path.parent / LOCK_NAME).exists()


def test_cli_exit_codes(plan_file, tmp_path):
    _, path = plan_file
    cmd = [sys.executable, "-m", "amplan.cli", "verify"]
    r = subprocess.run(cmd + [str(path), "-o", str(tmp_path / "v.json")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "v.json").read_text())["passed"] is True
    r = subprocess.run(cmd + [str(path), "--feedforward", "none", "-o", str(tmp_path / "n.json")],
                       capture_output=True, text=True)
    assert r.returncode == 1 and "exceeds tolerance" in r.stderr
    r = subprocess.run(cmd + [str(tmp_path / "missing.mcap")], capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr
