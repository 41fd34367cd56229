"""Local worker processes (`amplan plan --jobs N`) that never outlive the run that started them.

Why it needs care: a ProcessPoolExecutor worker waits for work on a pipe whose write end it
holds itself, and the forkserver waits until every process holding its "alive" pipe has ended,
the workers included. When the client process dies (SIGKILL, or SIGTERM: a CI runner's timeout)
they all wait forever, and hold the runner's stdout and stderr open. And a Ctrl-C reaches the
whole process group: the forkserver, while it imports `PRELOAD`, and the workers print a
KeyboardInterrupt traceback each.

- `Lifeline`: the client keeps the only write end of a pipe; each worker watches the read end
  in a daemon thread (`init_worker`). End of file means the client is gone, or ended the batch
  (Ctrl-C): the worker sends itself SIGTERM (an output file being written is removed first,
  `amplan.atomic`) and exits after `GRACE_S` at the latest. Once the workers have ended, the
  forkserver and the resource tracker see their own pipes close and exit as well.
- Linux: prctl(PR_SET_PDEATHSIG, SIGTERM), so a worker also ends when its parent (the
  forkserver) dies.
- `start_servers`: the forkserver is started with SIGINT blocked (the resource tracker blocks
  it itself). A signal mask is inherited through fork and exec, so neither the forkserver nor
  the workers forked from it ever see Ctrl-C; the client alone handles it (cuts the lifeline,
  stops the forkserver, waits for the workers, exits 130).
- `starting_workers`: while the client starts workers, a Ctrl-C or SIGTERM waits until the
  start is complete (a worker whose start is cut short prints a traceback), except while the
  forkserver still imports PRELOAD: then it is stopped, before any worker exists.
- `in_worker`: a worker that was interrupted while writing a file (the temporary is removed
  first) ends there, instead of returning to the pool to wait for work that will not come.
"""
from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import signal
import sys
import threading
import time

log = logging.getLogger(__name__)

#: seconds a worker has to stop after its client is gone (SIGTERM first; amplan.atomic removes
#: a file being written at its next check, within a few records) before it is ended outright
GRACE_S = 5.0
#: modules the forkserver imports once before it forks workers (imports only, no solver or
#: model state in use: the workers start warm without inheriting anything mid-use)
PRELOAD = ["amplan.batch", "amplan.plan.planner", "amplan.report.summary", "amplan.export",
           "pinocchio", "cvxpy", "toppra", "matplotlib"]
_PR_SET_PDEATHSIG = 1   # <linux/prctl.h>


def mp_context():
    """forkserver (a clean server process that imported amplan once; workers fork from it,
    never from a process with solver or model state in use), else spawn."""
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(PRELOAD)
        return ctx
    return multiprocessing.get_context("spawn")


@contextlib.contextmanager
def sigint_blocked():
    """Block SIGINT in this thread (processes started meanwhile inherit the mask); a Ctrl-C
    received meanwhile is delivered when the block ends."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def start_servers(ctx) -> None:
    """Start the forkserver (and with it the resource tracker) of `ctx` with SIGINT blocked,
    before any worker is requested."""
    from multiprocessing import forkserver, resource_tracker

    # the tracker first: it blocks SIGINT and SIGTERM while it starts its own process, then
    # unblocks them, which would undo the block below; once it runs, the forkserver's start
    # leaves the mask alone
    resource_tracker.ensure_running()
    if ctx.get_start_method() == "forkserver":
        with sigint_blocked():
            forkserver.ensure_running()


@contextlib.contextmanager
def starting_workers():
    """Around the submits that start the workers; yields a callable to call once the first
    submit has returned (its worker has started).

    SIGINT, SIGTERM and SIGHUP are recorded meanwhile and take effect when the block ends
    (amplan.atomic.deferred_signals): a worker whose start is cut short when the client unwinds
    prints a traceback. Until the first worker has started, the forkserver may still be
    importing PRELOAD for seconds: a signal then stops it (no worker exists yet), so that the
    submit waiting for it ends at once."""
    from .atomic import deferred_signals

    started = []

    def on_signal(signum: int) -> None:
        if not started:
            stop_forkserver()

    with deferred_signals(on_signal):
        yield lambda: started.append(True)


def stop_forkserver() -> None:
    """End this process's forkserver (on Ctrl-C or SIGTERM, once the workers are told to end):
    while it still imports PRELOAD it holds the terminal and would then fork the workers asked
    for, which find the client's queues gone and print a traceback. A later batch starts a new
    one (multiprocessing notices it is gone)."""
    from multiprocessing import forkserver

    pid = getattr(getattr(forkserver, "_forkserver", None), "_forkserver_pid", None)
    if pid:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGTERM)


class Lifeline:
    """A pipe from the client to its workers that carries nothing: its end of file tells the
    workers that the client is gone. `reader` goes to the workers (`init_worker`); `cut()`
    (or the client's death) closes the only write end."""

    def __init__(self, ctx):
        self.reader, self._writer = ctx.Pipe(duplex=False)

    def cut(self) -> None:
        if not self._writer.closed:
            self._writer.close()

    def __enter__(self) -> Lifeline:
        return self

    def __exit__(self, *exc) -> None:
        self.cut()


def _die_with_parent() -> None:
    """Linux: SIGTERM to this process when its parent dies (best effort)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
            log.debug("prctl(PR_SET_PDEATHSIG) failed: errno %d", ctypes.get_errno())
    except (OSError, AttributeError) as e:
        log.debug("prctl(PR_SET_PDEATHSIG) unavailable: %s", e)


def _watch(reader, grace_s: float) -> None:
    try:
        while True:
            reader.recv_bytes()   # the client never sends: this returns only at end of file
    except (EOFError, OSError):
        pass
    log.debug("the client is gone: ending worker %d", os.getpid())
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(grace_s)
    os._exit(128 + signal.SIGTERM)


def in_worker(fn, *args):
    """Call fn(*args) in a worker; an interrupt that amplan.atomic deferred while a file was
    written (the temporary is removed by then) ends the process instead of returning to the
    pool, which would wait for more work from a client that is gone."""
    from .atomic import Terminated

    try:
        return fn(*args)
    except (Terminated, KeyboardInterrupt) as e:
        log.debug("worker %d: %r", os.getpid(), e)
        os._exit(e.code if isinstance(e, Terminated) else 128 + signal.SIGINT)


def init_worker(reader, grace_s: float = GRACE_S) -> None:
    """In a worker process, first thing: end with the client (`Lifeline`) and with the parent."""
    _die_with_parent()
    threading.Thread(target=_watch, args=(reader, grace_s), name="amplan-lifeline",
                     daemon=True).start()
