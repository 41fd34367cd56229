"""amplan/atomic.py in this process: what a reader of the folder sees before, during and after a
write, and the deferral of SIGINT / SIGTERM while a temporary file exists (signals sent to this
process with os.kill; tests/test_interrupt.py does the same to real `amplan` processes)."""
from __future__ import annotations

import hashlib
import os
import signal
import stat
import subprocess
import sys
import threading

import psutil
import pytest

from amplan.atomic import (Terminated, _held, _pid_alive, atomic_path, check_interrupt,
                           deferred_signals, file_sha256, remove_stale_temporaries,
                           terminate_raises, write_text)


@pytest.fixture(autouse=True)
def default_dispositions():
    """Every test starts from Python's default signal dispositions (atomic.py replaces only
    those; a test runner may have its own SIGINT handler — mutmut has — or nohup may ignore
    SIGHUP), and the runner's are restored after it."""
    sigs = [s for s in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None)) if s]
    before = {s: signal.getsignal(s) for s in sigs}
    for s in sigs:
        signal.signal(s, signal.default_int_handler if s == signal.SIGINT else signal.SIG_DFL)
    yield
    for s, h in before.items():
        signal.signal(s, h)


def _names(folder):
    return sorted(p.name for p in folder.iterdir())


def test_the_new_file_appears_whole_and_only_at_the_end(tmp_path):
    target = tmp_path / "sub" / "f.txt"
    with atomic_path(target) as tmp:
        assert tmp.parent == target.parent and tmp.name.startswith(".f.txt.")
        assert tmp.name.endswith(".tmp") and str(os.getpid()) in tmp.name
        assert tmp.is_file() and tmp.stat().st_size == 0 and not target.exists()
        tmp.write_text("new")
        assert not target.exists()
    assert target.read_text() == "new" and _names(target.parent) == ["f.txt"]
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask


def test_an_error_leaves_the_previous_file_and_no_temporary(tmp_path):
    target = tmp_path / "f.txt"
    target.write_text("old")
    with pytest.raises(ValueError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise ValueError("boom")
    assert target.read_text() == "old" and _names(tmp_path) == ["f.txt"]
    # a temporary the body already removed is no error of the writer's
    with pytest.raises(KeyError):
        with atomic_path(target) as tmp:
            tmp.unlink()
            raise KeyError("gone")
    assert _names(tmp_path) == ["f.txt"]


def test_two_writers_get_their_own_temporary_and_the_last_rename_wins(tmp_path):
    target = tmp_path / "f.txt"
    with atomic_path(target) as a, atomic_path(target) as b:
        assert a != b
        a.write_text("a")
        b.write_text("b")
    assert target.read_text() == "a"   # the outer body ends last
    write_text(target, "é\n")
    assert target.read_bytes() == "é\n".encode("utf-8")


@pytest.mark.parametrize("sig, exc", [(signal.SIGINT, KeyboardInterrupt), (signal.SIGTERM, Terminated),
                                      (signal.SIGHUP, Terminated)])
def test_a_signal_while_writing_waits_for_the_cleanup(tmp_path, sig, exc):
    target = tmp_path / "f.txt"
    target.write_text("old")
    # from the default disposition (a run under nohup starts with SIGHUP ignored, which
    # atomic_path rightly leaves alone)
    outer = signal.signal(sig, signal.default_int_handler if sig == signal.SIGINT else signal.SIG_DFL)
    before = signal.getsignal(sig)
    went_on = []
    with pytest.raises(exc) as ei:
        with atomic_path(target) as tmp:
            tmp.write_text("new")
            os.kill(os.getpid(), sig)           # recorded, not acted on
            went_on.append(tmp.read_text())     # the body goes on
    assert went_on == ["new"]
    assert target.read_text() == "old" and _names(tmp_path) == ["f.txt"]
    if exc is Terminated:
        assert ei.value.signum == sig and ei.value.code == 128 + sig
    assert signal.getsignal(sig) == before     # the handler is restored
    signal.signal(sig, outer)


def test_check_interrupt_stops_a_long_writer_early(tmp_path):
    target = tmp_path / "f.txt"
    written = []
    with pytest.raises(Terminated):
        with atomic_path(target) as tmp:
            for i in range(100):
                if i == 3:
                    os.kill(os.getpid(), signal.SIGTERM)
                check_interrupt()
                written.append(i)
    assert written == [0, 1, 2] and _names(tmp_path) == []
    check_interrupt()   # nothing pending outside a write: a no-op
    # raised once: a writer that handles it may go on, and the file is then published
    with atomic_path(target) as tmp:
        os.kill(os.getpid(), signal.SIGINT)
        with pytest.raises(KeyboardInterrupt):
            check_interrupt()
        check_interrupt()
        tmp.write_text("done")
    assert target.read_text() == "done"


def test_nested_deferral_acts_once_on_the_first_signal_at_the_outer_end():
    with pytest.raises(KeyboardInterrupt):
        with deferred_signals():
            with deferred_signals():
                os.kill(os.getpid(), signal.SIGINT)
                os.kill(os.getpid(), signal.SIGTERM)   # the first one counts
            # the inner exit does not act
        pytest.fail("the outer exit must raise")  # pragma: no cover


def test_handlers_that_are_not_the_defaults_are_left_alone(tmp_path):
    seen = []
    old = signal.signal(signal.SIGTERM, lambda s, f: seen.append(s))
    try:
        with atomic_path(tmp_path / "f.txt") as tmp:
            assert signal.getsignal(signal.SIGINT) is not signal.default_int_handler  # deferred
            os.kill(os.getpid(), signal.SIGTERM)   # the application's own handler runs
            tmp.write_text("x")
        assert seen == [signal.SIGTERM] and (tmp_path / "f.txt").read_text() == "x"
    finally:
        signal.signal(signal.SIGTERM, old)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_in_another_thread_it_writes_atomically_without_deferral(tmp_path):
    errors = []

    def work():
        try:
            with atomic_path(tmp_path / "t.txt") as tmp:
                assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
                tmp.write_text("thread")
        except BaseException as e:  # pragma: no cover - reported below
            errors.append(e)

    th = threading.Thread(target=work)
    th.start()
    th.join()
    assert not errors and (tmp_path / "t.txt").read_text() == "thread"


# ------------------------------------------------ leftovers of SIGKILL, digests, SIGTERM

def test_remove_stale_temporaries_only_dead_unheld_own_ones(tmp_path):
    import fcntl

    dead = int(subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                              capture_output=True, text=True, check=True).stdout)
    assert not psutil.pid_exists(dead)
    names = {"stale": f".plan.mcap.{dead}.0123abcd.tmp",
             "held": f".plan.mcap.{dead}.4567cdef.tmp",         # its writer's lock is held
             "alive": f".plan.mcap.{os.getpid()}.89ab0123.tmp",  # its writer is alive
             "other_name": f".notes.txt.{dead}.0123abcd.tmp",    # not a name asked for
             "not_ours": ".plan.mcap.tmp", "plain": "plan.mcap.1.0123abcd.tmp"}
    for n in names.values():
        (tmp_path / n).write_bytes(b"x")
    (tmp_path / f".plan.mcap.{dead}.aaaaaaaa.tmp").symlink_to(tmp_path / names["plain"])
    fd = os.open(tmp_path / names["held"], os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        removed = remove_stale_temporaries(tmp_path, ["plan.mcap", "summary.json"])
    finally:
        os.close(fd)
    assert removed == [tmp_path / names["stale"]]
    left = {p.name for p in tmp_path.iterdir()}
    assert left == set(names.values()) - {names["stale"]} | {f".plan.mcap.{dead}.aaaaaaaa.tmp"}


def _dead_pid() -> int:
    pid = int(subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                             capture_output=True, text=True, check=True).stdout)
    assert not psutil.pid_exists(pid)
    return pid


def test_stale_temporaries_of_every_name_by_default_and_of_no_folder(tmp_path):
    dead = _dead_pid()
    names = [f".plan.mcap.{dead}.0123abcd.tmp", f".notes.txt.{dead}.89abcdef.tmp"]
    for n in names:
        (tmp_path / n).write_bytes(b"x")
    (tmp_path / f".dir.{dead}.01234567.tmp").mkdir()          # a folder: not a file amplan left
    got = remove_stale_temporaries(tmp_path)
    assert sorted(p.name for p in got) == sorted(names)
    assert all(p.parent == tmp_path for p in got)
    assert [p.name for p in tmp_path.iterdir()] == [f".dir.{dead}.01234567.tmp"]
    assert remove_stale_temporaries(tmp_path / "missing") == []
    (tmp_path / "file").write_text("")
    assert remove_stale_temporaries(tmp_path / "file") == []


def test_pid_alive_against_psutil():
    assert _pid_alive(os.getpid()) and _pid_alive(os.getppid())
    assert _pid_alive(1) is psutil.pid_exists(1) is True   # init: a process, not a group
    dead = _dead_pid()
    assert _pid_alive(dead) is psutil.pid_exists(dead) is False
    # 0 and negative pids address process groups in kill(2), never one process
    assert _pid_alive(0) is False and _pid_alive(-1) is False
    assert _pid_alive(2 ** 70) is False                # beyond pid_t: no such process


def test_held_only_while_a_writer_holds_the_lock(tmp_path):
    import fcntl

    f = tmp_path / "t"
    f.write_bytes(b"x")
    assert _held(f) is False
    fd = os.open(f, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        # another open file description (as another process would have) cannot take it
        assert _held(f) is True
    finally:
        os.close(fd)
    assert _held(f) is False
    (tmp_path / "link").symlink_to(f)
    assert _held(tmp_path / "link") is True        # not followed: a symlink is left alone
    assert _held(tmp_path / "missing") is True     # cannot be told: left alone


def test_file_sha256_is_the_fips_180_digest(tmp_path):
    # FIPS 180-2, appendix B.1 ("abc") and the empty message
    (tmp_path / "abc").write_bytes(b"abc")
    assert file_sha256(tmp_path / "abc") == \
        "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    (tmp_path / "empty").write_bytes(b"")
    assert file_sha256(str(tmp_path / "empty")) == \
        "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
    data = bytes(range(256)) * 5000                 # more than one read buffer
    (tmp_path / "big").write_bytes(data)
    assert file_sha256(tmp_path / "big") == hashlib.sha256(data).hexdigest()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_terminate_raises_turns_a_termination_into_terminated(sig):
    with terminate_raises():
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # SIGINT left
        with pytest.raises(Terminated) as ei:
            os.kill(os.getpid(), sig)
            for _ in range(100):
                pass
        assert ei.value.signum == sig and ei.value.code == 128 + sig
    assert signal.getsignal(sig) == signal.SIG_DFL       # restored


def test_terminate_raises_leaves_an_applications_handler_alone():
    got = []
    signal.signal(signal.SIGTERM, lambda signum, frame: got.append(signum))
    with terminate_raises():
        os.kill(os.getpid(), signal.SIGTERM)
    assert got == [signal.SIGTERM]


def test_terminate_raises_in_another_thread_changes_nothing():
    seen = []

    def body():
        with terminate_raises():
            seen.append(signal.getsignal(signal.SIGTERM))

    t = threading.Thread(target=body)
    t.start()
    t.join()
    assert seen == [signal.SIG_DFL]


def test_write_text_is_utf8(tmp_path):
    write_text(tmp_path / "t.txt", "τ ≤ 1 N·m")
    assert (tmp_path / "t.txt").read_bytes() == "τ ≤ 1 N·m".encode("utf-8")


def test_on_signal_is_told_the_first_signal_of_the_outer_section_only():
    got, inner = [], []
    with pytest.raises(Terminated):
        with deferred_signals(on_signal=got.append):
            with deferred_signals(on_signal=inner.append):
                os.kill(os.getpid(), signal.SIGTERM)
                os.kill(os.getpid(), signal.SIGINT)
    assert got == [signal.SIGTERM] and inner == []
