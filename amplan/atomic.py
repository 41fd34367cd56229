"""Atomic file output: write to a temporary file in the same folder, fsync, rename.

Interrupts. While a temporary file exists (inside `atomic_path`), SIGINT, SIGTERM and SIGHUP are
only recorded; the writer stops at its next `check_interrupt()` (long writers call it per
record; otherwise it runs when the body ends), the temporary file is removed, and then the
signal takes effect: KeyboardInterrupt for SIGINT, `Terminated` (a SystemExit with status
128 + signal number, so `finally` blocks still run) for SIGTERM / SIGHUP. Outside these windows
the signals keep their usual behaviour (there is then no temporary file to leave behind), or,
inside `terminate_raises()` (`amplan plan` uses it for the whole batch), SIGTERM and SIGHUP
raise `Terminated` at once. An interrupted run therefore leaves each output file as it was (the
previous complete version, or absent) or complete and new — never truncated, never a stray
`.<name>.*.tmp`.

Signal handlers can only be installed from the main thread; in other threads (e.g. Dask
workers) `atomic_path` still writes atomically, without the deferral. Handlers that are not
Python's defaults (SIG_IGN, an application's own) are left alone.

Leftovers. Only SIGKILL (or a crash of the machine) can leave a temporary file behind. Its name,
`.<name>.<pid>.<8 hex digits>.tmp`, says it is amplan's, and while it is being written its
writer holds an exclusive `flock` on it (released by the kernel when the writer dies, however it
dies). `remove_stale_temporaries(folder, names)` removes the temporaries of `names` in `folder`
that nobody holds and whose writer is no longer a live process: never another live run's.

`file_sha256(path)`: the hex digest that names a written file (summary.json, verify.json and the
plots name the plan.mcap they belong to by it).
"""
from __future__ import annotations

import contextlib
import fnmatch
import hashlib
import os
import re
import secrets
import signal
import threading
from pathlib import Path
from typing import Iterable

try:
    import fcntl
except ImportError:  # not POSIX: temporaries are written without a lock
    fcntl = None

__all__ = ["Terminated", "atomic_path", "check_interrupt", "deferred_signals", "file_sha256",
           "fsync_dir", "remove_stale_temporaries", "terminate_raises", "write_bytes",
           "write_text"]

#: amplan's temporary files: .<name>.<pid>.<8 hex digits>.tmp (see `atomic_path`)
_TEMP = re.compile(r"\.(?P<name>.+)\.(?P<pid>[0-9]+)\.[0-9a-f]{8}\.tmp")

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
    on_signal = None                 # the outer section's callback


def _record(signum, frame) -> None:
    if _State.pending is None:
        _State.pending = signum
        if _State.on_signal is not None:
            _State.on_signal(signum)


def _exception(signum: int) -> BaseException:
    return KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum)


def check_interrupt() -> None:
    """Raise the deferred signal's exception now (KeyboardInterrupt / Terminated), if any.
    Call it regularly in long writes inside `atomic_path` so an interrupt is not delayed."""
    if _State.pending is not None and _State.depth:
        signum, _State.pending = _State.pending, None
        raise _exception(signum)


def _raise_terminated(signum, frame) -> None:
    raise Terminated(signum)


def _is_default(sig, handler) -> bool:
    return handler is signal.default_int_handler if sig == signal.SIGINT else \
        handler == signal.SIG_DFL or handler is _raise_terminated


@contextlib.contextmanager
def terminate_raises():
    """SIGTERM and SIGHUP raise `Terminated` in the main thread instead of ending the process
    at once, so that `finally` blocks run (locks released, worker processes ended); while a file
    is written they are deferred as usual. Replaces the default action only."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {}
    for sig in _SIGNALS:
        if sig != signal.SIGINT and signal.getsignal(sig) == signal.SIG_DFL:
            previous[sig] = signal.signal(sig, _raise_terminated)
    try:
        yield
    finally:
        for sig, prev in previous.items():
            signal.signal(sig, prev)


@contextlib.contextmanager
def deferred_signals(on_signal=None):
    """Record SIGINT/SIGTERM/SIGHUP instead of acting on them; act on the first one on exit.
    on_signal(signum), of the outermost section only, is called when the first one arrives
    (in the signal handler: keep it short)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    outer = _State.depth == 0
    if outer:
        _State.pending = None
        _State.previous = {}
        _State.on_signal = on_signal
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
            _State.on_signal = None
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
        fd = None
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            if fcntl is not None:  # "being written": see remove_stale_temporaries
                fcntl.flock(fd, fcntl.LOCK_EX)
            yield tmp
            with open(tmp, "rb+") as f:
                os.fsync(f.fileno())
            check_interrupt()  # interrupted while writing: do not publish the new file
            os.replace(tmp, path)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise
        finally:
            if fd is not None:
                os.close(fd)
    fsync_dir(path.parent)


def write_bytes(path: str | Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(data)


def write_text(path: str | Path, text: str) -> None:
    write_bytes(path, text.encode("utf-8"))


def file_sha256(path: str | Path) -> str:
    """Hex sha256 of the file's bytes."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def _pid_alive(pid: int) -> bool:
    """True when a process with this pid runs on this machine (perhaps another user's)."""
    if pid <= 0:
        return False      # os.kill(0, …) would address the process group
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OverflowError:
        return False
    return True


def _held(path: Path) -> bool:
    """True when a live writer holds the temporary's lock (or it cannot be told)."""
    if fcntl is None:
        return False
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except OSError:
        return True   # a symlink or unreadable: not a file amplan left, leave it
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)  # also releases the lock just taken
    return False


def remove_stale_temporaries(folder: str | Path, names: Iterable[str] = ("*",)) -> list[Path]:
    """Remove the temporary files that an `atomic_path` killed by SIGKILL left in `folder`
    (not below it): `.<name>.<pid>.<hex>.tmp` whose name matches one of the glob patterns
    `names`, that no live writer holds (its flock is free) and whose pid is not a live process
    here. Returns the removed paths."""
    folder = Path(folder)
    patterns = tuple(names)
    removed = []
    try:
        entries = list(os.scandir(folder))
    except (FileNotFoundError, NotADirectoryError):
        return removed
    for e in entries:
        m = _TEMP.fullmatch(e.name)
        if m is None or not any(fnmatch.fnmatchcase(m["name"], p) for p in patterns):
            continue
        if not e.is_file(follow_symlinks=False) or _pid_alive(int(m["pid"])) \
                or _held(Path(e.path)):
            continue
        try:
            os.unlink(e.path)
        except OSError:   # gone meanwhile, or not ours to remove
            continue
        removed.append(Path(e.path))
    return removed
