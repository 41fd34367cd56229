"""In read_mcap, replaces mcap-ros2-support's decoder: ≈12× with mcap_scan (bench mcap_fast_paths).

Decode all messages of one channel at once into numpy columns when they share one CDR
layout: `_bulk` gives a `_Table` (or `_Strings` for one-string messages), or raises.

This is read_mcap's fast path: decoding message by message in pure Python (mcap-ros2-support)
made `amplan verify` slow, and every per-sample topic amplan writes has one layout. Anything this
module cannot read exactly as mcap-ros2-support would (another encoding, types it does not
handle, messages of different layouts, strings that do not decode) raises, and the reader
decodes that topic with mcap-ros2-support instead, which gives the same values and errors.

What mcap-ros2-support's CdrReader reads: the encapsulation kind is byte 1 (little-endian when
odd), values are aligned to their size relative to the end of the 4-byte header, strings are a
uint32 length (with the NUL) then the bytes (length ≤ 1: ""), sequences a uint32 count (no
alignment of the elements when empty), fixed arrays have no count, builtin_interfaces
Time/Duration are two uint32 unless the schema text defines them (amplan's does: int32 sec), an
empty message is one uint8. The definitions come from the schema texts stored in the file,
through mcap_ros2's own parser (`_for_each_msgdef`, private in mcap-ros2-support 0.6: should it
change, every topic goes to the decoder, and tests/test_reader_fast.py fails on its bulk trace).
The layout of a message is fixed by its length prefixes; when every message of a topic has the
length and the prefixes of the first, all have its layout and decode as columns of one (N, L)
byte matrix.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from .mcap_scan import _Fallback, _Scan

_PRIMITIVES = {"bool": "u1", "byte": "u1", "char": "i1", "int8": "i1", "uint8": "u1",
               "int16": "<i2", "uint16": "<u2", "int32": "<i4", "uint32": "<u4",
               "int64": "<i8", "uint64": "<u8", "float32": "<f4", "float64": "<f8"}


@lru_cache(maxsize=64)
def _msgdefs(schema_name: str, text: bytes) -> dict:
    """The message definitions mcap-ros2-support's `generate_dynamic` builds from a schema."""
    from mcap_ros2._dynamic import TimeDefinition, _for_each_msgdef

    msgdefs = {"builtin_interfaces/Time": TimeDefinition,
               "builtin_interfaces/Duration": TimeDefinition}

    def handle(cur_schema_name: str, short_name: str, msgdef) -> None:
        msgdefs[cur_schema_name] = msgdef
        msgdefs[short_name] = msgdef

    _for_each_msgdef(schema_name, text.decode(), handle)
    if schema_name not in msgdefs:
        raise _Fallback(f"schema parsing failed for {schema_name!r}")
    return msgdefs


@dataclass
class _Layout:
    """Where CdrReader finds each value of one message.

    num: path → (offset, dtype, count; None for a scalar); text: path → (offset, byte count);
    prefixes: offsets of the uint32 lengths/counts; seqlen: path → element count of arrays.
    """

    num: dict = field(default_factory=dict)
    text: dict = field(default_factory=dict)
    prefixes: list = field(default_factory=list)
    seqlen: dict = field(default_factory=dict)


def _layout(msgdefs: dict, msgdef, d: bytes) -> _Layout:
    """Walk message `d` as mcap_ros2's `_read_complex_type` would, recording offsets instead of
    values; raises _Fallback where that reader would fail or read past the end of `d`."""
    if len(d) < 4 or not d[1] & 1:
        raise _Fallback("no little-endian CDR header")
    w = _Walk(msgdefs, d)
    w.message(msgdef, "")
    return w.lay


class _Walk:
    """The state of one _layout walk: the message bytes, the read offset and the layout so far."""

    def __init__(self, msgdefs: dict, d: bytes):
        self.msgdefs, self.d, self.size = msgdefs, d, len(d)
        self.off = 4   # after the encapsulation header; alignment is relative to it
        self.lay = _Layout()

    def align(self, n: int) -> None:
        r = (self.off - 4) % n
        if r:
            self.off += n - r

    def need(self, n: int) -> None:
        if self.off + n > self.size:
            raise _Fallback("read past the end of the message")

    def count(self) -> int:
        """A uint32 length or element count."""
        self.align(4)
        self.need(4)
        (v,) = struct.unpack_from("<I", self.d, self.off)
        self.lay.prefixes.append(self.off)
        self.off += 4
        if v > self.size:
            raise _Fallback("sequence longer than the message")
        return v

    def string(self, path: str) -> None:
        n = self.count()
        if n <= 1:
            self.lay.text[path] = (self.off, 0)
            self.off += n
            return
        self.need(n - 1)
        self.lay.text[path] = (self.off, n - 1)
        self.off += n

    def message(self, md, prefix: str) -> None:
        if len(md.fields) == 0:   # an empty message is one uint8
            self.need(1)
            self.off += 1
        for f in md.fields:
            self.field(f.type, prefix + f.name)

    def field(self, t, path: str) -> None:
        fixed = t.array_size if t.is_fixed_size_array() and t.array_size is not None else None
        if not t.is_primitive_type():
            nested = self.msgdefs.get(f"{t.pkg_name}/{t.type}")
            if nested is None:
                raise _Fallback(f"no definition of {t.pkg_name}/{t.type}")
            if t.is_array:
                n = self.elements(path, fixed)
                for i in range(n):
                    self.message(nested, f"{path}[{i}].")
            else:
                self.message(nested, path + ".")
        elif t.type == "string":
            if t.is_array:
                for i in range(self.elements(path, fixed)):
                    self.string(f"{path}[{i}]")
            else:
                self.string(path)
        elif t.type in _PRIMITIVES:
            self.number(t, path, fixed)
        else:  # wstring, time, duration: the reference reader raises NotImplementedError
            raise _Fallback(f"type {t.type} not handled")

    def elements(self, path: str, fixed: int | None) -> int:
        n = fixed if fixed is not None else self.count()
        self.lay.seqlen[path] = n
        return n

    def number(self, t, path: str, fixed: int | None) -> None:
        dt = _PRIMITIVES[t.type]
        item = int(dt[-1])
        if t.is_array:
            n = self.elements(path, fixed)
            if n and item > 1:
                self.align(item)
            self.need(n * item)
            self.lay.num[path] = (self.off, dt, n)
            self.off += n * item
        else:
            if item > 1:
                self.align(item)
            self.need(item)
            self.lay.num[path] = (self.off, dt, None)
            self.off += item


class _Table:
    """N messages of one topic with one layout, as an (N, L) byte matrix; in log-time order."""

    def __init__(self, lay: _Layout, m: np.ndarray, log_ns: np.ndarray):
        self.lay, self.m, self.log_ns = lay, m, log_ns
        self.n = int(m.shape[0])

    def require(self, fields) -> "_Table":
        """fields: (path, dtypes, is_array), (path, 'text') or (path, 'texts') (string array),
        dtypes like '<f8' or '<i4|<u4';
        raise _Fallback when one is not in the layout as expected (other type definitions than
        the ones amplan writes)."""
        for path, dt, *arr in fields:
            if dt == "text":
                if path not in self.lay.text:
                    raise _Fallback(f"no string {path}")
                continue
            if dt == "texts":
                n = self.lay.seqlen.get(path)
                if n is None or any(f"{path}[{i}]" not in self.lay.text for i in range(n)):
                    raise _Fallback(f"no string array {path}")
                continue
            got = self.lay.num.get(path)
            if got is None or got[1] not in dt.split("|") \
                    or (got[2] is not None) != bool(arr and arr[0]):
                raise _Fallback(f"{path} is not {dt}")
            if got[1] == "<u8" and self.col(path).max(initial=0) >= 2**63:
                raise _Fallback(f"{path} does not fit int64")
        return self

    def col(self, path: str) -> np.ndarray:
        off, dt, cnt = self.lay.num[path]
        dt = np.dtype(dt)
        k = 1 if cnt is None else cnt
        native = dt.newbyteorder("=")
        if k == 0:
            return np.zeros((self.n, 0), dtype=native)
        a = np.ascontiguousarray(self.m[:, off:off + k * dt.itemsize]).view(dt).astype(native)
        return a.reshape(self.n) if cnt is None else a

    def text_rows(self, path: str) -> np.ndarray:
        off, nb = self.lay.text[path]
        return self.m[:, off:off + nb]

    def text0(self, path: str) -> str:
        return bytes(self.text_rows(path)[0]).decode("utf-8")

    def text_is(self, path: str, value: str) -> bool:
        rows = self.text_rows(path)
        v = np.frombuffer(value.encode("utf-8"), dtype=np.uint8)
        return rows.shape[1] == v.shape[0] and bool((rows == v).all())

    def strings(self, path: str) -> list[str]:
        return [bytes(r).decode("utf-8") for r in self.text_rows(path)]

    def stamp_ns(self, header: str = "header") -> np.ndarray:
        return (self.col(f"{header}.stamp.sec").astype(np.int64) * 1_000_000_000
                + self.col(f"{header}.stamp.nanosec").astype(np.int64))

    # the arrays read_mcap makes, as the reference path makes them from decoded messages
    def vec(self, path: str) -> np.ndarray:
        return np.stack([self.col(f"{path}.{c}") for c in "xyz"], axis=1)

    def quat(self, path: str) -> np.ndarray:
        return np.stack([self.col(f"{path}.{c}") for c in "xyzw"], axis=1)

    def arr(self, path: str, dtype) -> np.ndarray:
        return self.col(path).astype(dtype)

    def seq(self, path: str) -> np.ndarray:
        return self.col(path).astype(float)

    def scalar(self, path: str) -> np.ndarray:
        return self.col(path).astype(float)

    def names0(self, path: str) -> tuple[str, ...]:
        return tuple(self.text0(f"{path}[{i}]") for i in range(self.lay.seqlen[path]))


class _Strings:
    """N std_msgs/String-like messages (one string field), decoded, in log-time order."""

    def __init__(self, path: str, values: list[str], log_ns: np.ndarray):
        self.path, self.values, self.log_ns = path, values, log_ns
        self.n = len(values)

    def require(self, fields) -> "_Strings":
        if any(p != self.path or dt != "text" for p, dt, *_ in fields):
            raise _Fallback("not a one-string message")
        return self

    def strings(self, path: str) -> list[str]:
        return self.values


def _bulk(s: _Scan, cid: int):
    """All messages of channel `cid` as a _Table (or _Strings); raises when the reference
    decoder might read any of them differently (or fail)."""
    ch = s.channels[cid]
    schema = s.schemas.get(ch.schema_id)
    if ch.message_encoding != "cdr" or schema is None or schema.encoding != "ros2msg":
        raise _Fallback("not ros2msg/cdr")
    ms = s.messages.get(cid)
    if ms is None or len(ms) == 0:
        raise _Fallback("no messages")
    msgdefs = _msgdefs(schema.name, bytes(schema.data))
    top = msgdefs[schema.name]
    order = np.lexsort((ms.sequence, ms.log_time))   # stable, like sorted(key=(log, seq))
    log, start, size = ms.log_time[order], ms.start[order], ms.size[order]
    if int(log.max()) >= 2**63:
        raise _Fallback("log time does not fit int64")
    log_ns = log.astype(np.int64)
    buf = ms.buf
    u8 = np.frombuffer(buf, dtype=np.uint8)
    n = start.shape[0]

    f = top.fields[0] if len(top.fields) == 1 else None
    if f is not None and f.type.is_primitive_type() and f.type.type == "string" \
            and not f.type.is_array:
        if int(size.min()) < 8 or not (u8[start + 1] & 1).all():
            raise _Fallback("short or big-endian string message")
        length = np.ascontiguousarray(u8[start[:, None] + np.arange(4, 8)]).view("<u4")
        length = length.reshape(n).astype(np.int64)
        nbytes = np.maximum(length - 1, 0)
        if (8 + nbytes > size).any():
            raise _Fallback("string past the end of the message")
        lo = start + 8
        values = [buf[a:b].decode("utf-8") for a, b in zip(lo.tolist(), (lo + nbytes).tolist())]
        return _Strings(f.name, values, log_ns)

    L = int(size[0])
    if (size != L).any():
        raise _Fallback("messages of different lengths")
    s0 = int(start[0])
    lay = _layout(msgdefs, top, buf[s0:s0 + L])
    m = u8[start[:, None] + np.arange(L)]
    if not (m[:, 1] & 1).all():
        raise _Fallback("big-endian message")
    if lay.prefixes:
        idx = (np.array(lay.prefixes)[:, None] + np.arange(4)).ravel()
        if not (m[:, idx] == m[0, idx]).all():
            raise _Fallback("messages with different string or sequence lengths")
    for off, nb in lay.text.values():   # every string must decode, as the reference decodes it
        if nb:
            rows = m[:, off:off + nb]
            for row in ({rows[0].tobytes()} if (rows == rows[0]).all()
                        else {r.tobytes() for r in rows}):
                row.decode("utf-8")
    return _Table(lay, m, log_ns)

