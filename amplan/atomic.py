"""Atomic file output: write to a temporary file in the same folder, fsync, rename.

Interrupts. While a temporary file exists (inside `atomic_path`), SIGINT, SIGTERM and SIGHUP are
only recorded; the writer stops at its next `check_interrupt()` (long writers call it per
record; otherwise it runs when the body ends), the temporary file is removed, and then the
signal takes effect: KeyboardInterrupt for SIGINT, `Terminated` (a SystemExit with status
128 + signal number, so `finally` blocks still run) for SIGTERM / SIGHUP. Outside these windows
the signals keep their usual behaviour: there is then no temporary file to leave behind. An
interrupted run therefore leaves each output file as it was (the previous complete version, or
absent) or complete and new — never truncated, never a stray `.<name>.*.tmp`.

Signal handlers can only be installed from the main thread; in other threads (e.g. Dask
workers) `atomic_path` still writes atomically, without the deferral. Handlers that are not
Python's defaults (SIG_IGN, an application's own) are left alone.
"""
from __future__ import annotations

import contextlib
import os
import secrets
import signal
import threading
from pathlib import Path

__all__ = ["Terminated", "atomic_path", "check_interrupt", "deferred_signals", "fsync_dir",
           "write_bytes", "write_text"]

_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


class Terminated(SystemExit):
    """A termination signal (SIGTERM, SIGHUP) received while an output file was being written;
    raised once the temporary file is removed. Exit status 128 + the signal number."""

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(128 + signum)


class _State:
    depth = 0                        # nesting of deferred_signals() in the main thread
    pending: int | None = None       # first signal received while deferred
    previous: dict = {}              # signal → handler to restore


def _record(signum, frame) -> None:
    if _State.pending is None:
        _State.pending = signum


def _exception(signum: int) -> BaseException:
    return KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum)


def check_interrupt() -> None:
    """Raise the deferred signal's exception now (KeyboardInterrupt / Terminated), if any.
    Call it regularly in long writes inside `atomic_path` so an interrupt is not delayed."""
    if _State.pending is not None and _State.depth:
        signum, _State.pending = _State.pending, None
        raise _exception(signum)


def _is_default(sig, handler) -> bool:
    return handler is signal.default_int_handler if sig == signal.SIGINT else \
        handler == signal.SIG_DFL


@contextlib.contextmanager
def deferred_signals():
    """Record SIGINT/SIGTERM/SIGHUP instead of acting on them; act on the first one on exit."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    outer = _State.depth == 0
    if outer:
        _State.pending = None
        _State.previous = {}
        for sig in _SIGNALS:
            prev = signal.getsignal(sig)
            if _is_default(sig, prev):
                signal.signal(sig, _record)
                _State.previous[sig] = prev
    _State.depth += 1
    try:
        yield
    finally:
        _State.depth -= 1
        if outer:
            for sig, prev in _State.previous.items():
                signal.signal(sig, prev)
            _State.previous = {}
            signum, _State.pending = _State.pending, None
            if signum is not None:
                raise _exception(signum)


def fsync_dir(folder: Path) -> None:
    """fsync a folder so a rename in it is durable (best effort: not every OS allows it)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | Path):
    """Yield a temporary path next to `path` (an empty file, mode 0666 & ~umask); when the body
    ends it is fsynced and renamed over `path`. On any exception or interrupt it is removed and
    `path` is left as it was."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    with deferred_signals():
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            yield tmp
            with open(tmp, "rb+") as f:
                os.fsync(f.fileno())
            check_interrupt()  # interrupted while writing: do not publish the new file
            os.replace(tmp, path)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise
    fsync_dir(path.parent)


def write_bytes(path: str | Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(data)


def write_text(path: str | Path, text: str) -> None:
    write_bytes(path, text.encode("utf-8"))
