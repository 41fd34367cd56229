"""In write_mcap, replaces rosbags per message: writes ≈6× faster (bench mcap_fast_paths).

Serialize every sample's message of one topic at once: the writer's fast path.

The writer describes each per-sample topic by ONE message object whose per-sample fields are
`PerSample` columns (`take(obj, i)` is sample i's ordinary rosbags message). When no string or
sequence length changes from sample to sample, every message has the CDR layout of sample 0's;
`encode_rows` then serializes sample 0 with rosbags (the reference serializer), finds where each
per-sample field sits in it (cdr_bulk's layout walk over the schema text), and writes the
columns into an (N, L) byte matrix with numpy. Before it is used, the matrix is checked against
rosbags on the middle and last samples; a topic with per-sample strings, a layout the walk does
not know, or any mismatch gets None, and the writer serializes it message by message as before.
tests/test_export.py checks that both paths write byte-identical files.
"""
from __future__ import annotations

import dataclasses
import logging

import numpy as np

log = logging.getLogger(__name__)


class PerSample:
    """A message field whose value differs per sample: values[i] is sample i's (an array with
    one row per sample, or a list)."""

    __slots__ = ("values",)

    def __init__(self, values):
        self.values = values


def take(obj, i: int):
    """Sample i's message: `obj` with every PerSample field replaced by its i-th value (numpy
    scalars as Python numbers, rows as arrays of their own)."""
    if isinstance(obj, PerSample):
        v = obj.values[i]
        if isinstance(v, np.ndarray):
            return v.copy()
        return v.item() if isinstance(v, np.generic) else v
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return type(obj)(**{f.name: take(getattr(obj, f.name), i)
                            for f in dataclasses.fields(obj) if f.init})
    if isinstance(obj, list):
        return [take(x, i) for x in obj]
    return obj


def leaves(obj, prefix: str = ""):
    """(path, values) of every PerSample field, paths named as cdr_bulk's layout names them
    ("header.stamp.sec", "transforms[1].transform.rotation.w", "position")."""
    if isinstance(obj, PerSample):
        yield prefix, obj.values
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            if f.init:
                yield from leaves(getattr(obj, f.name), f"{prefix}.{f.name}" if prefix else f.name)
    elif isinstance(obj, list):
        for j, x in enumerate(obj):
            yield from leaves(x, f"{prefix}[{j}]")


def encode_rows(store, msgtype: str, definition: str, obj, n: int) -> np.ndarray | None:
    """The CDR bytes of the n messages `take(obj, i)` as an (n, L) uint8 matrix, row i equal to
    rosbags' serialize_cdr of sample i; None when they cannot be written as one layout."""
    from .cdr_bulk import _layout, _msgdefs

    try:
        cols = list(leaves(obj))
        if n < 1 or any(not isinstance(v, np.ndarray) or v.shape[:1] != (n,) for _, v in cols):
            return None  # strings, or not one row per sample
        tmpl = bytes(store.serialize_cdr(take(obj, 0), msgtype))
        defs = _msgdefs(msgtype, definition.encode("utf-8"))
        lay = _layout(defs, defs[msgtype], tmpl)
        m = np.tile(np.frombuffer(tmpl, dtype=np.uint8), (n, 1))
        for path, v in cols:
            off, dt, cnt = lay.num[path]
            width = 1 if cnt is None else cnt
            if int(np.prod(v.shape[1:], dtype=int)) != width or (cnt is None) != (v.ndim == 1):
                return None
            b = np.ascontiguousarray(v.reshape(n, width).astype(np.dtype(dt)))
            m[:, off:off + b.itemsize * width] = b.view(np.uint8).reshape(n, -1)
        for i in sorted({n // 2, n - 1}):
            if bytes(store.serialize_cdr(take(obj, i), msgtype)) != m[i].tobytes():
                log.debug("%s: bulk CDR differs from rosbags at sample %d", msgtype, i)
                return None
        return m
    except Exception as e:  # noqa: BLE001 — any surprise: the message-by-message path
        log.debug("%s: no bulk CDR (%s: %s)", msgtype, type(e).__name__, e)
        return None
