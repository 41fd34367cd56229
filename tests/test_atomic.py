"""amplan/atomic.py in this process: what a reader of the folder sees before, during and after a
write, and the deferral of SIGINT / SIGTERM while a temporary file exists (signals sent to this
process with os.kill; tests/test_interrupt.py does the same to real `amplan` processes)."""
from __future__ import annotations

import os
import signal
import stat
import threading

import pytest

from amplan.atomic import Terminated, atomic_path, check_interrupt, deferred_signals, write_text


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
