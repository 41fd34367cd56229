"""Opening an input file that somebody named: regular files only, bounded reads.

A FIFO, a character device (/dev/zero, a terminal) or a socket given as a mission, vehicle,
plan or FMU would block a read forever or never end; `open_regular` opens without blocking,
checks with fstat that the path is a regular file and raises `NotRegularFile` (an OSError
whose message says what it is) otherwise. `read_regular` reads at most `limit` + 1 bytes.
"""
from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import BinaryIO

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


class NotRegularFile(OSError):
    """The path exists but is not a regular file; str() says what it is."""


def kind_of(mode: int) -> str:
    return next((what for test, what in _KINDS if test(mode)), "not a regular file")


def open_regular(path: str | Path) -> BinaryIO:
    """The file at `path` opened for binary reading; NotRegularFile when it is not a regular
    file, other OSErrors (FileNotFoundError, PermissionError) as open() raises them."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise NotRegularFile(kind_of(mode))
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_regular(path: str | Path, limit: int | None = None) -> bytes:
    """The regular file at `path`; at most limit + 1 bytes when a limit is given (callers
    compare the length with it)."""
    with open_regular(path) as fh:
        return fh.read() if limit is None else fh.read(limit + 1)


def describe_oserror(e: OSError) -> str:
    """What an OSError from open_regular/read_regular says, for a message's 'found' part."""
    if isinstance(e, FileNotFoundError):
        return "no such file"
    if isinstance(e, IsADirectoryError):
        return "a directory"
    return e.strerror or str(e)
