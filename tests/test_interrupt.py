"""Interrupted and concurrent runs (issues 8 and 14): never a truncated, stale or mixed output,
no leftovers, no orphaned processes.

Real `amplan plan` subprocesses get real signals at a state they are certain to be in:
`freeze_when` stops the process (SIGSTOP) for every look at it, so it cannot move on while it is
looked at, and lets it run at most `STEP` s between two looks — less than any state looked for
lasts (writing an 8,000-sample MCAP, planning, verifying: each ≥ 0.3 s of CPU). The signal is
sent while it is stopped and acted on when it resumes. In-process tests pin the mechanism
(amplan.atomic): signals are deferred while a temporary file exists, the write stops, the file
is removed, then the signal takes effect.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from amplan.atomic import Terminated, atomic_path, check_interrupt, terminate_raises, write_bytes
from amplan.export import read_mcap, write_mcap
from amplan.errors import ExportError
from conftest import ROOT
from mission_set import assert_one_set

# A cheap plan with a big MCAP: two short moves and long holds at 100 Hz (~8,000 samples, about
# a second of writing).
LONG = f"""\
name: long_hold
plant: {ROOT / 'plants' / 'quad_boom.yaml'}
rate_hz: 100
start: {{base_position: [0.0, 0.0, 1.5], yaw: 0.0}}
waypoints:
  - {{name: a, position: [1.4, 0.0, 1.5], rpy: [0, 0.3, 0], hold_s: 40}}
  - {{name: b, position: [1.4, 1.0, 1.5], rpy: [0, 0.3, 0.5], hold_s: 40}}
"""
# The same moves with 10 s holds at 50 Hz: verification flies ~30 s (≥ 0.3 s of CPU), plots
# stay cheap.
MID = LONG.replace("long_hold", "mid_hold").replace("rate_hz: 100", "rate_hz: 50") \
    .replace("hold_s: 40", "hold_s: 10")
STEP = 0.01          # s a watched process runs between two looks
WAIT_S = 240.0       # bound of every wait for a state or an exit (a loaded 2-core machine)
# after its client is gone a worker has amplan.workers.GRACE_S (5 s) to end; the forkserver and
# the resource tracker end once the workers have; 60 s leaves room for a loaded machine
ORPHAN_S = 60.0


def _start(missions, out: Path, *extra, verify: bool = False, plots: bool = False,
           jobs: int = 1) -> subprocess.Popen:
    args = [sys.executable, "-m", "amplan.cli", "plan", *map(str, missions), "-o", str(out),
            "--no-toppra", "--jobs", str(jobs), *map(str, extra)]
    args += [] if verify else ["--no-verify"]
    args += [] if plots else ["--no-plots"]
    # a session of its own: a group signal (Ctrl-C) reaches amplan and its children only
    return subprocess.Popen(args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)


def _stopped(p: psutil.Process) -> None:
    t_end = time.monotonic() + 10.0
    while p.status() not in (psutil.STATUS_STOPPED, psutil.STATUS_TRACING_STOP,
                             psutil.STATUS_ZOMBIE):
        assert time.monotonic() < t_end, "SIGSTOP not acted on"
        time.sleep(0.0005)


def freeze_when(proc: subprocess.Popen, condition, what: str) -> psutil.Process:
    """Return once `condition()` holds, with `proc` stopped (the caller resumes it)."""
    p = psutil.Process(proc.pid)
    t_end = time.monotonic() + WAIT_S
    while time.monotonic() < t_end:
        p.suspend()
        _stopped(p)
        if condition():
            return p
        p.resume()
        if proc.poll() is not None:
            out, err = proc.communicate()
            raise AssertionError(f"amplan ended (exit {proc.returncode}) before {what}:\n{err}")
        time.sleep(STEP)
    p.resume()
    raise AssertionError(f"not reached in {WAIT_S} s: {what}")


def signal_when(proc: subprocess.Popen, condition, sig: int, what: str,
                group: bool = False) -> None:
    """Send `sig` (to the process group: a Ctrl-C) while `proc` is certainly in `what`."""
    p = freeze_when(proc, condition, what)
    try:
        if group:
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
    finally:
        try:
            p.resume()
        except psutil.Error:   # SIGKILLed
            pass


def _finish(proc: subprocess.Popen) -> tuple[int, str]:
    out, err = proc.communicate(timeout=WAIT_S)
    assert "Traceback" not in err and "Traceback" not in out, err
    return proc.returncode, err


def _temps(folder: Path, pattern: str = ".plan.mcap.*.tmp") -> list[Path]:
    return sorted(folder.glob(pattern))


def _folders(out: Path) -> list[Path]:
    """The mission folders under `out` (none when nothing was written: it is then removed)."""
    return sorted(p for p in out.iterdir() if p.is_dir()) if out.exists() else []


def _assert_complete(mcap: Path, start_ns: int = 0):
    rec = read_mcap(mcap)  # raises ExportError on a truncated or corrupted file
    assert rec.start_time_ns == start_ns
    assert rec.t[-1] > 20.0 and [s.name for s in rec.segments] == ["a", "b"]
    return rec


@pytest.fixture(scope="module")
def missions(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("interrupt")
    paths = {}
    for key, text in (("long", LONG), ("long2", LONG.replace("long_hold", "long_hold_2")),
                      ("mid", MID)):
        paths[key] = d / f"{key}.yaml"
        paths[key].write_text(text)
    return paths


# ------------------------------------------------------------- interrupted writes (issue 8)

@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 128 + signal.SIGTERM),
                                      (signal.SIGINT, 130)], ids=["SIGTERM", "SIGINT"])
def test_signal_while_writing_leaves_nothing(tmp_path, missions, sig, code):
    out = tmp_path / "out"
    folder = out / "long_hold"
    proc = _start([missions["long"]], out)
    signal_when(proc, lambda: _temps(folder), sig, "writing plan.mcap")
    got, err = _finish(proc)
    assert got == code, err   # SIGTERM: amplan.atomic's Terminated; SIGINT: 130 (cli)
    assert "interrupted" in err if sig == signal.SIGINT else f"signal {sig}" in err
    # the temporary file removed; the folder this run created, left empty, removed too
    assert not folder.exists(), sorted(folder.rglob("*"))


def test_interrupted_rerun_keeps_the_previous_plan(tmp_path, missions):
    out = tmp_path / "out"
    folder = out / "long_hold"
    code, err = _finish(_start([missions["long"]], out))
    assert code == 0, err
    before = (folder / "plan.mcap").read_bytes()
    _assert_complete(folder / "plan.mcap")
    # the rerun's file differs (another start time): it must not replace the old one unless
    # it is complete
    proc = _start([missions["long"]], out, "--start-time", 5_000_000_000)
    signal_when(proc, lambda: _temps(folder), signal.SIGTERM, "writing plan.mcap again")
    code, _ = _finish(proc)
    assert code == 128 + signal.SIGTERM
    assert (folder / "plan.mcap").read_bytes() == before
    # the old summary was removed before the plan was to be replaced: what is left agrees
    assert not (folder / "summary.json").exists()
    assert_one_set(folder)


def test_sigterm_while_planning_writes_nothing(tmp_path, missions):
    out = tmp_path / "out"
    folder = out / "long_hold"

    def planning() -> bool:   # the lock is held, nothing written yet
        lock = folder / ".amplan.lock"
        return lock.exists() and f"pid {proc.pid} " in lock.read_text() \
            and not _temps(folder) and not (folder / "plan.mcap").exists()

    proc = _start([missions["long"]], out)
    signal_when(proc, planning, signal.SIGTERM, "planning")
    code, err = _finish(proc)
    assert code == 128 + signal.SIGTERM, err
    assert not folder.exists(), sorted(folder.rglob("*"))


# ----------------------------------------------------- stale or mixed results (issue 14, 4)

def test_rerun_interrupted_during_verification_leaves_one_consistent_set(tmp_path, missions):
    out = tmp_path / "out"
    folder = out / "mid_hold"
    code, err = _finish(_start([missions["mid"]], out, verify=True, plots=True))
    assert code == 0, err
    old = assert_one_set(folder)
    assert (folder / "verify.json").exists() and len(list((folder / "plots").glob("*.png"))) >= 6
    old_summary = (folder / "summary.json").read_bytes()
    old_verify = (folder / "verify.json").read_bytes()

    def verifying() -> bool:  # the new plan and summary are written, verify.json is not
        s, v = folder / "summary.json", folder / "verify.json"
        return s.exists() and s.read_bytes() != old_summary and \
            (not v.exists() or v.read_bytes() == old_verify)

    proc = _start([missions["mid"]], out, "--start-time", 5_000_000_000, verify=True, plots=True)
    signal_when(proc, verifying, signal.SIGINT, "verifying the new plan")
    code, err = _finish(proc)
    assert code == 130 and "interrupted" in err, err
    _assert_complete(folder / "plan.mcap", 5_000_000_000)
    assert assert_one_set(folder) not in (None, old)
    # the previous verification and plots described the previous plan: gone
    assert not (folder / "verify.json").exists()
    assert not list((folder / "plots").glob("*.png"))


def test_second_run_on_a_folder_in_use_exits_2_and_changes_nothing(tmp_path, missions):
    out = tmp_path / "out"
    folder = out / "long_hold"
    first = _start([missions["long"]], out)

    def locked() -> bool:
        lock = folder / ".amplan.lock"
        return lock.exists() and f"pid {first.pid} " in lock.read_text()

    p = freeze_when(first, locked, "holding the mission folder's lock")
    try:
        snapshot = {f: f.read_bytes() for f in folder.rglob("*") if f.is_file()}
        second = subprocess.run([sys.executable, "-m", "amplan.cli", "plan",
                                 str(missions["long"]), "-o", str(out), "--no-verify"],
                                cwd=ROOT, capture_output=True, text=True, timeout=WAIT_S)
        assert second.returncode == 2, (second.stdout, second.stderr)
        assert "Traceback" not in second.stderr
        assert f"error: {folder}: in use by another amplan run (pid {first.pid} on " \
            in second.stderr, second.stderr
        assert {f: f.read_bytes() for f in folder.rglob("*") if f.is_file()} == snapshot
        # the lock is per mission: another mission in the same -o is planned meanwhile
        other = subprocess.run([sys.executable, "-m", "amplan.cli", "plan",
                                str(missions["long2"]), "-o", str(out), "--no-verify",
                                "--no-plots", "--no-toppra"],
                               cwd=ROOT, capture_output=True, text=True, timeout=WAIT_S)
        assert other.returncode == 0, other.stderr
        assert_one_set(out / "long_hold_2")
    finally:
        p.resume()
    code, err = _finish(first)
    assert code == 0, err
    _assert_complete(folder / "plan.mcap")
    assert assert_one_set(folder) is not None
    assert not (folder / ".amplan.lock").exists()


# ------------------------------------------------------------------ leftovers (issue 14, 5)

LIVE_WRITER = """\
import sys
from amplan.atomic import atomic_path
with atomic_path(sys.argv[1]) as tmp:
    print(tmp.name, flush=True)
    sys.stdin.readline()
    raise SystemExit(3)   # an error: the temporary file is removed, nothing published
"""


def test_sigkill_leftover_is_removed_by_the_rerun_but_a_live_writers_is_kept(tmp_path, missions):
    out = tmp_path / "out"
    folder = out / "long_hold"
    proc = _start([missions["long"]], out)
    signal_when(proc, lambda: _temps(folder), signal.SIGKILL, "writing plan.mcap")
    proc.communicate(timeout=WAIT_S)
    assert proc.returncode == -signal.SIGKILL
    (stale,) = _temps(folder)   # what SIGKILL leaves (and the lock file, whose flock is gone)
    assert (folder / ".amplan.lock").exists()
    # another process (e.g. `amplan verify`) is writing verify.json there right now
    live = subprocess.Popen([sys.executable, "-c", LIVE_WRITER, str(folder / "verify.json")],
                            cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        live_tmp = folder / live.stdout.readline().strip()
        assert live_tmp.name.startswith(".verify.json.") and live_tmp.exists()
        code, err = _finish(_start([missions["long"]], out))
        assert code == 0, err
        assert not stale.exists() and not (folder / ".amplan.lock").exists()
        assert live_tmp.exists()   # never another live run's
        _assert_complete(folder / "plan.mcap")
    finally:
        live.communicate("\n", timeout=WAIT_S)
    assert live.returncode == 3 and not live_tmp.exists()
    assert_one_set(folder)


# ------------------------------------------------------------ orphaned workers (issue 14, 6)

def _tree(pid: int) -> dict[str, list[psutil.Process]]:
    """amplan's helper processes with --jobs: resource tracker, forkserver, its workers."""
    out = {"tracker": [], "forkserver": [], "workers": []}
    for c in psutil.Process(pid).children():
        cmd = " ".join(c.cmdline())
        if "multiprocessing.resource_tracker" in cmd:
            out["tracker"].append(c)
        elif "multiprocessing.forkserver" in cmd:
            out["forkserver"].append(c)
            out["workers"] += c.children()
    return out


def _assert_all_end(procs: list[psutil.Process]) -> None:
    _, alive = psutil.wait_procs(procs, timeout=ORPHAN_S)
    for p in alive:
        p.kill()
    assert not alive, [(p.pid, " ".join(p.cmdline())[:80]) for p in alive]


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_killing_the_client_ends_forkserver_tracker_and_workers(tmp_path, missions, sig):
    out = tmp_path / "out"
    proc = _start([missions["long"], missions["long2"]], out, jobs=2)
    seen: dict = {}

    def working() -> bool:
        seen.update(_tree(proc.pid))
        return len(seen["workers"]) == 2 and len(seen["tracker"]) == 1

    signal_when(proc, working, sig, "two workers running")
    helpers = seen["tracker"] + seen["forkserver"] + seen["workers"]
    try:
        out_text, err = proc.communicate(timeout=ORPHAN_S)  # returns once no process holds
        # its pipes: the helpers have ended too
    finally:
        _assert_all_end(helpers)
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL
    else:   # a clean end: workers ended and waited for, locks released
        assert proc.returncode == 128 + signal.SIGTERM, err
        assert "Traceback" not in err and "terminated by signal 15" in err, err
        assert not list(out.rglob(".amplan.lock"))
    for folder in _folders(out):
        assert_one_set(folder)


def _numpy_loaded(p: psutil.Process) -> bool:
    return any("_multiarray_umath" in m.path for m in p.memory_maps())


def _cpu_s(p: psutil.Process) -> float:
    t = p.cpu_times()
    return t.user + t.system


CHECKPOINTS = {
    # amplan.cli imports its commands (numpy first: about half a second) or loads the missions
    "importing": lambda main, t: _numpy_loaded(main) and not t["forkserver"],
    # the forkserver imports PRELOAD (numpy first, then pinocchio, cvxpy, ...: seconds)
    "forkserver preload": lambda main, t: len(t["forkserver"]) == 1 and not t["workers"]
    and _numpy_loaded(t["forkserver"][0]),
    # both workers are past their start (a fresh fork has used no CPU time): planning
    "workers planning": lambda main, t: len(t["workers"]) == 2
    and all(_cpu_s(w) >= 0.3 for w in t["workers"]),
}


@pytest.mark.parametrize("when", list(CHECKPOINTS))
def test_ctrl_c_early_in_a_jobs_2_run_exits_130_cleanly(tmp_path, missions, when):
    out = tmp_path / "out"
    proc = _start([missions["long"], missions["long2"]], out, jobs=2)
    helpers: list = []

    def reached() -> bool:
        t = _tree(proc.pid)
        helpers[:] = t["tracker"] + t["forkserver"] + t["workers"]
        return bool(CHECKPOINTS[when](psutil.Process(proc.pid), t))

    signal_when(proc, reached, signal.SIGINT, when, group=True)   # Ctrl-C: the whole group
    try:
        code, err = _finish(proc)
    finally:
        _assert_all_end(helpers)
    assert code == 130 and "interrupted" in err, err
    assert not list(out.rglob(".amplan.lock"))
    for folder in _folders(out):
        assert_one_set(folder)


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


def test_a_signal_right_after_a_lock_is_taken_leaves_no_lock_behind(tmp_path, monkeypatch):
    """SIGTERM arriving the instant a mission folder's lock is taken, before the run records it
    (what test_sigterm_while_planning_writes_nothing hit once in CI): the run still ends with
    Terminated, and neither the lock file nor the folder it created is left."""
    import amplan.mission_folder as mf

    taken = []
    real = mf._try_lock

    def take_then_signal(folder):
        got = real(folder)
        taken.append(folder)
        os.kill(os.getpid(), signal.SIGTERM)   # delivered before _try_lock's caller goes on
        return got

    monkeypatch.setattr(mf, "_try_lock", take_then_signal)
    folders = [tmp_path / "out" / "a", tmp_path / "out" / "b"]
    with terminate_raises(), pytest.raises(Terminated):
        with mf.FolderLocks(folders):
            pytest.fail("the signal must end the run before it plans")
    assert taken == folders   # both were taken: the signal waited for the second
    assert not (tmp_path / "out").exists(), sorted((tmp_path / "out").rglob("*"))
