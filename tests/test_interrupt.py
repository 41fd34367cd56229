"""Interrupted runs never leave a truncated output (issue 8: atomic outputs).

`amplan plan` is killed with SIGTERM / SIGINT while it writes plan.mcap (the test polls for the
temporary `.plan.mcap.*.tmp`) or while it plans: afterwards there is no temporary file, and
plan.mcap is absent, the previous complete file (byte-identical), or a complete new one that
reads back. In-process tests pin the mechanism (amplan.atomic): signals are deferred while a
temporary file exists, the write stops, the file is removed, then the signal takes effect.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from amplan.atomic import Terminated, atomic_path, check_interrupt, write_bytes
from amplan.export import read_mcap, write_mcap
from amplan.errors import ExportError
from conftest import ROOT

# A cheap plan with a big MCAP: two short moves and long holds at 100 Hz (~8,000 samples, about
# a second of writing), so a signal sent once the temporary file appears lands mid-write.
LONG = f"""\
name: long_hold
plant: {ROOT / 'plants' / 'quad_boom.yaml'}
rate_hz: 100
start: {{base_position: [0.0, 0.0, 1.5], yaw: 0.0}}
waypoints:
  - {{name: a, position: [1.4, 0.0, 1.5], rpy: [0, 0.3, 0], hold_s: 40}}
  - {{name: b, position: [1.4, 1.0, 1.5], rpy: [0, 0.3, 0.5], hold_s: 40}}
"""


def _start(mission: Path, out: Path, *extra) -> subprocess.Popen:
    args = [sys.executable, "-m", "amplan.cli", "plan", str(mission), "-o", str(out),
            "--no-verify", "--no-plots", "--no-toppra", *map(str, extra)]
    return subprocess.Popen(args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def _wait_for_temp(proc: subprocess.Popen, folder: Path, timeout: float = 120.0) -> bool:
    """Poll until the plan.mcap temporary file exists (True) or the process ended (False)."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if list(folder.glob(".plan.mcap.*.tmp")):
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.002)
    raise AssertionError("no temporary plan.mcap appeared")


def _finish(proc: subprocess.Popen) -> tuple[int, str]:
    out, err = proc.communicate(timeout=120)
    assert "Traceback" not in err and "Traceback" not in out, err
    return proc.returncode, err


def _assert_clean(out: Path) -> None:
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")], sorted(out.rglob("*"))


def _assert_complete(mcap: Path, start_ns: int = 0):
    rec = read_mcap(mcap)  # raises ExportError on a truncated or corrupted file
    assert rec.start_time_ns == start_ns
    assert rec.t[-1] > 80.0 and [s.name for s in rec.segments] == ["a", "b"]
    return rec


@pytest.fixture(scope="module")
def mission(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("interrupt") / "long.yaml"
    p.write_text(LONG)
    return p


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_signal_while_writing_leaves_no_partial_mcap(tmp_path, mission, sig):
    out = tmp_path / "out"
    folder = out / "long_hold"
    proc = _start(mission, out)
    if _wait_for_temp(proc, folder):
        time.sleep(0.05)
        proc.send_signal(sig)
    code, err = _finish(proc)
    _assert_clean(out)
    mcap = folder / "plan.mcap"
    if code == 0:  # it finished before the signal arrived: then the file is complete
        _assert_complete(mcap)
    else:
        # SIGTERM: amplan.atomic's Terminated (128 + 15); SIGINT: KeyboardInterrupt, which
        # click reports as "Aborted!" with exit code 1 (130 would be the shell convention)
        want = {128 + signal.SIGTERM} if sig == signal.SIGTERM else {1, 130}
        assert code in want, (code, err)
        assert not mcap.exists()


def test_interrupted_rerun_keeps_the_previous_file_or_writes_a_complete_new_one(tmp_path, mission):
    out = tmp_path / "out"
    folder = out / "long_hold"
    code, err = _finish(_start(mission, out))
    assert code == 0, err
    before = (folder / "plan.mcap").read_bytes()
    _assert_complete(folder / "plan.mcap")
    # the rerun's file differs (another start time): it must not replace the old one unless
    # it is complete
    proc = _start(mission, out, "--start-time", 5_000_000_000)
    if _wait_for_temp(proc, folder):
        time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
    code, _ = _finish(proc)
    _assert_clean(out)
    now = (folder / "plan.mcap").read_bytes()
    if code == 0:
        _assert_complete(folder / "plan.mcap", 5_000_000_000)
    else:
        assert code == 128 + signal.SIGTERM
        assert now == before


def test_sigterm_while_planning_writes_nothing(tmp_path, mission):
    out = tmp_path / "out"
    t0 = time.monotonic()
    proc = _start(mission, out)  # calibration: how long until the MCAP write starts
    assert _wait_for_temp(proc, out / "long_hold")
    to_write_s = time.monotonic() - t0
    code, err = _finish(proc)
    assert code == 0, err
    out2 = tmp_path / "out2"
    proc = _start(mission, out2)
    time.sleep(0.5 * to_write_s)  # imports and planning, well before the first file is written
    assert not list(out2.rglob("*.mcap*")), "the measured fraction landed in the write"
    proc.send_signal(signal.SIGTERM)
    code, _ = _finish(proc)
    assert code == -signal.SIGTERM  # no file open: the default action, nothing to clean up
    assert not (out2 / "long_hold" / "plan.mcap").exists()
    _assert_clean(tmp_path)


# ---------------------------------------------------------------------------------- in-process

@pytest.mark.parametrize("sig,exc", [(signal.SIGTERM, Terminated),
                                     (signal.SIGINT, KeyboardInterrupt)])
def test_signal_inside_atomic_path_is_deferred_then_raised_without_publishing(tmp_path, sig, exc):
    target = tmp_path / "f.txt"
    target.write_text("previous")
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    reached = []
    with pytest.raises(exc) as ei:
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            os.kill(os.getpid(), sig)  # recorded, not acted on: the body goes on
            reached.append(True)
            tmp.write_text("half, then all")
    assert reached
    if sig == signal.SIGTERM:
        assert ei.value.code == 128 + signal.SIGTERM
    assert target.read_text() == "previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.txt"]
    assert {s: signal.getsignal(s) for s in before} == before  # handlers restored


def test_check_interrupt_stops_a_long_write_at_once(tmp_path):
    target = tmp_path / "f.bin"
    written = []
    with pytest.raises(Terminated):
        with atomic_path(target) as tmp, open(tmp, "wb") as f:
            for i in range(1000):
                check_interrupt()
                f.write(b"x" * 100)
                written.append(i)
                if i == 10:
                    os.kill(os.getpid(), signal.SIGTERM)
    assert len(written) == 11
    assert not list(tmp_path.iterdir())
    check_interrupt()  # outside a write: nothing pending, nothing raised


def test_signal_after_the_rename_keeps_the_new_complete_file(tmp_path):
    """Nested writes share one deferral: a signal after a file was published is acted on at the
    end of the outer section, and the published file stays complete."""
    from amplan.atomic import deferred_signals

    target = tmp_path / "f.txt"
    target.write_text("x")
    with pytest.raises(Terminated):
        with deferred_signals():
            write_bytes(target, b"complete")
            os.kill(os.getpid(), signal.SIGTERM)
            write_bytes(tmp_path / "g.txt", b"not published")  # stops before its rename
    assert target.read_bytes() == b"complete"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.txt"]


def test_atomic_files_get_the_usual_permissions(tmp_path):
    write_bytes(tmp_path / "s.json", b"{}")
    umask = os.umask(0)
    os.umask(umask)
    assert (tmp_path / "s.json").stat().st_mode & 0o777 == 0o666 & ~umask


def test_sigterm_while_writing_an_mcap_in_process(tmp_path, monkeypatch):
    from amplan.export import ros
    from synthetic_plan import synthetic_plan, vehicle_model

    plan, vm = synthetic_plan(), vehicle_model("plants/am4dof_camera.yaml")
    target = tmp_path / "plan.mcap"
    write_mcap(plan, vm, target)
    before = target.read_bytes()
    store = ros.typestore()
    real = store.serialize_cdr
    calls = {"n": 0}

    def kill_midway(msg, typename, *a, **kw):
        calls["n"] += 1
        if calls["n"] == 60:  # in the data section (per-sample strings, after the bulk)
            os.kill(os.getpid(), signal.SIGTERM)
        return real(msg, typename, *a, **kw)

    monkeypatch.setattr(store, "serialize_cdr", kill_midway)
    with pytest.raises(Terminated):
        write_mcap(plan, vm, target, start_time_ns=7)
    assert calls["n"] == 60  # stopped at the next sample
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.mcap"]
    with pytest.raises(ExportError):  # and a truncated file is what read_mcap would refuse
        (tmp_path / "cut.mcap").write_bytes(before[: len(before) // 2])
        read_mcap(tmp_path / "cut.mcap")
