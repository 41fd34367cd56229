"""One mission's output folder, OUTPUT/<mission>/: always one consistent set of files.

The set: plan.mcap, and summary.json, verify.json and plots/*.png, which name the plan.mcap they
belong to by its sha256 (`plan_sha256` in both JSON files, the PNG text chunk
`amplan:plan_sha256`). An infeasible mission has summary.json (`plan_sha256` null) and perhaps
plots/margins.png, and no plan.mcap.

How a run replaces a set, each file written atomically (amplan.atomic):

1. `FolderLocks` (in the client, for the whole batch, before anything is planned): one run per
   folder. A second run on a folder in use exits 2 naming the folder and the run that holds it
   (nothing is planned or written); it does not wait: a CI job should fail fast rather than
   hang behind a stuck run. Temporaries that a killed run left are removed here.
2. plan, in memory;
3. `clear_for_new_plan`: summary.json, verify.json, plots/*.png, and plan.mcap when no plan
   replaces it, are removed: nothing left names the plan that is about to be replaced;
4. plan.mcap → summary.json → verify.json → plots/*.png (`PUBLISH_ORDER`).

An interrupt between any two steps leaves the files written so far: a subset of one set.
The lock is an flock on OUTPUT/<mission>/.amplan.lock, which the kernel releases however the
run ends (SIGKILL included); the file is removed when the run ends normally.
"""
from __future__ import annotations

import contextlib
import errno
import logging
import os
import socket
import time
from pathlib import Path
from typing import Iterable

from .atomic import deferred_signals, remove_stale_temporaries, write_bytes
from .errors import InputError

try:
    import fcntl
except ImportError:  # not POSIX: no locking
    fcntl = None

log = logging.getLogger(__name__)

LOCK_NAME = ".amplan.lock"
PLOTS = "plots"
#: files of a mission folder in the order a run writes them (then plots/*.png)
PUBLISH_ORDER = ("plan.mcap", "summary.json", "verify.json")


class FolderBusyError(InputError):
    """A mission folder is in use by another amplan run, or cannot be created. Exit code 2."""


def clear_for_new_plan(out: Path, keep_plan: bool) -> None:
    """Remove what names the plan in `out` before it is replaced: summary.json, verify.json,
    plots/*.png, and plan.mcap too unless `keep_plan` (a new plan.mcap then replaces it
    atomically)."""
    names = [n for n in PUBLISH_ORDER if not (keep_plan and n == "plan.mcap")]
    victims = [out / n for n in names]
    plots = out / PLOTS
    if plots.is_dir():
        victims += sorted(p for p in plots.glob("*.png") if not p.is_dir())
    for p in victims:
        with contextlib.suppress(FileNotFoundError):
            p.unlink()
            log.debug("removed %s (replaced by this run)", p)


def _order(rel: str) -> tuple[int, str]:
    return (PUBLISH_ORDER.index(rel) if rel in PUBLISH_ORDER else len(PUBLISH_ORDER), rel)


def publish(out: Path, files: dict[str, bytes]) -> None:
    """Replace the set in `out` by `files` ({relative path: bytes}, as a worker made them
    elsewhere), in the order of the module docstring."""
    clear_for_new_plan(out, keep_plan="plan.mcap" in files)
    for rel in sorted(files, key=_order):
        write_bytes(out / rel, files[rel])


def remove_leftovers(out: Path) -> list[Path]:
    """The temporaries of amplan's own files that a killed run left in `out` (see
    amplan.atomic.remove_stale_temporaries: never a live writer's)."""
    removed = remove_stale_temporaries(out, PUBLISH_ORDER) + \
        remove_stale_temporaries(out / PLOTS, ("*.png",))
    for p in removed:
        log.info("removed %s, left by an interrupted run", p)
    return removed


# ---------------------------------------------------------------------------------- locks

def _holder_text() -> bytes:
    when = time.strftime("%Y-%m-%d %H:%M:%S %Z", time.localtime())
    return f"pid {os.getpid()} on {socket.gethostname()}, since {when}\n".encode()


def _missing_dirs(folder: Path) -> list[Path]:
    """folder and those of its parents that do not exist yet."""
    out = []
    p = folder
    while not p.exists() and p != p.parent:
        out.append(p)
        p = p.parent
    return out


def _try_lock(folder: Path) -> int | str:
    """An fd holding folder's lock, or the holder's description when another run holds it."""
    path = folder / LOCK_NAME
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                os.close(fd)
                raise
            holder = os.read(fd, 200).decode("utf-8", "replace").strip()
            os.close(fd)
            return holder or "starting up"
        try:   # its previous holder may have removed the file between our open and lock
            same = os.stat(path, follow_symlinks=False).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            os.ftruncate(fd, 0)
            os.write(fd, _holder_text())
            return fd
        os.close(fd)


class FolderLocks:
    """Hold the lock of every folder in `folders` (a context manager). Raises FolderBusyError,
    naming every folder in use and its holder (or that cannot be created or locked), when any
    of them cannot be held; then it holds none and removes the folders it created."""

    def __init__(self, folders: Iterable[Path]):
        self.folders = sorted({Path(f) for f in folders})
        self._held: list[tuple[Path, int]] = []
        self._created: list[Path] = []

    def __enter__(self) -> FolderLocks:
        if fcntl is None:
            return self
        problems = []
        try:
            # a signal between taking a lock and recording it would leave that lock file
            # behind: signals wait until every lock taken is recorded (then _release runs)
            with deferred_signals():
                for folder in self.folders:
                    got = self._lock(folder)
                    if isinstance(got, int):
                        self._held.append((folder, got))
                    else:
                        problems.append(got)
        except BaseException:
            self._release()
            raise
        if problems:
            self._release()
            raise FolderBusyError("\n".join(problems))
        for folder, _ in self._held:
            remove_leftovers(folder)
        return self

    def __exit__(self, *exc) -> None:
        self._release()

    def _lock(self, folder: Path) -> int | str:
        """An fd holding folder's lock, or what stands in the way."""
        if folder.exists() and not folder.is_dir():
            return f"{folder}: expected a mission folder, found a file"
        try:
            self._created += _missing_dirs(folder)
            folder.mkdir(parents=True, exist_ok=True)
            got = _try_lock(folder)
        except OSError as e:
            return (f"{folder}: expected a mission folder amplan can create and lock, found "
                    f"{e.strerror or e}" + (f" ({e.filename})" if e.filename else ""))
        if isinstance(got, int):
            return got
        return f"{folder}: in use by another amplan run ({got}); wait for it to end or write " \
               f"elsewhere (-o)"

    def _release(self) -> None:
        with deferred_signals():   # all of it, or a lock file and its folder stay behind
            self._release_all()

    def _release_all(self) -> None:
        for folder, fd in reversed(self._held):
            with contextlib.suppress(OSError):
                os.unlink(folder / LOCK_NAME)   # while still held: see _try_lock
            os.close(fd)
        self._held = []
        for d in sorted(set(self._created), key=lambda p: len(p.parts), reverse=True):
            with contextlib.suppress(OSError):   # only the ones left empty
                d.rmdir()
        self._created = []
