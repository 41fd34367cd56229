"""In read_mcap, replaces mcap's StreamReader scan: ≈12× faster (bench mcap_fast_paths).

Read and validate the records of an MCAP file: the raw schemas, channels, messages, metadata,
attachments and statistics that `mcap_info` sums up and `read_mcap` decodes (as a `_Scan`).

Every record is read linearly with the mcap library's CRC checks (chunk CRCs and the data
section CRC in DataEnd), plus the summary-section CRC in the Footer and each attachment's CRC,
which the library does not check.

Two scans give the same _Scan: the mcap library's StreamReader (`_scan_library`, the reference)
and `_scan_fast`, which walks the same records with struct/numpy over the file bytes (no
per-message Python objects) and checks the same CRCs: with cdr_bulk it is what keeps
`amplan verify`, which reads whole plans, from spending its time in per-message Python work. It
only accepts what it can read exactly as the library would (uncompressed chunks, records that
parse within their length); on anything else, corruption included, it gives up and the library
scan runs, so every error message is the library's.
"""
from __future__ import annotations

import io
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ExportError

FOOTER_SIZE = 1 + 8 + 8 + 8 + 4   # opcode, length, summary_start, summary_offset_start, crc
MAGIC = b"\x89MCAP0\r\n"


class _Fallback(Exception):
    """The fast path cannot handle this input exactly like the reference path: use that one."""


class _Msgs:
    """The messages of one channel, in file order: payload k is buf[start[k]:start[k] + size[k]].

    log_time, publish_time, sequence: uint64 arrays; start, size: int64 arrays.
    """

    __slots__ = ("buf", "log_time", "publish_time", "sequence", "start", "size")

    def __init__(self, buf, log_time, publish_time, sequence, start, size):
        self.buf, self.log_time, self.publish_time = buf, log_time, publish_time
        self.sequence, self.start, self.size = sequence, start, size

    def __len__(self) -> int:
        return int(self.log_time.shape[0])

    @classmethod
    def from_records(cls, msgs: list) -> "_Msgs":
        """From mcap Message records (the library scan)."""
        size = np.array([len(m.data) for m in msgs], dtype=np.int64)
        start = np.zeros(len(msgs), dtype=np.int64)
        if len(msgs) > 1:
            np.cumsum(size[:-1], out=start[1:])
        u64 = np.uint64
        return cls(b"".join(m.data for m in msgs),
                   np.array([m.log_time for m in msgs], dtype=u64),
                   np.array([m.publish_time for m in msgs], dtype=u64),
                   np.array([m.sequence for m in msgs], dtype=u64), start, size)

    def records(self) -> list[tuple[int, int, bytes]]:
        """(log_time, sequence, payload) per message, file order, as Python ints and bytes."""
        buf = self.buf
        return [(lt, sq, buf[a:a + n]) for lt, sq, a, n in
                zip(self.log_time.tolist(), self.sequence.tolist(), self.start.tolist(),
                    self.size.tolist())]


@dataclass
class _Scan:
    header: object = None
    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    messages: dict = field(default_factory=dict)   # channel id → _Msgs
    attachments: list = field(default_factory=list)
    metadata: dict = field(default_factory=dict)
    statistics: object = None
    chunk_count: int = 0
    compressions: set = field(default_factory=set)


def _read_file(path: Path) -> bytes:
    name = str(path)
    from ..inputfile import describe_oserror, read_regular

    try:  # a regular file only: a FIFO or a device would block forever
        data = read_regular(path)
    except OSError as e:
        raise ExportError(name, f"cannot read the file: expected an MCAP file, found "
                                f"{describe_oserror(e)}") from None
    if len(data) < 2 * len(MAGIC) + FOOTER_SIZE or not data.startswith(MAGIC):
        raise ExportError(name, "not an MCAP file (no MCAP magic at the start)")
    if not data.endswith(MAGIC):
        raise ExportError(name, "truncated MCAP file (no MCAP magic at the end)")
    return data


def _scan_file(path: Path, fast: bool = True) -> _Scan:
    """CRC-validated scan. fast=False: the mcap library's StreamReader only (reference)."""
    data = _read_file(path)
    s = None
    if fast:
        try:
            s = _scan_fast(data)
        except Exception:  # noqa: BLE001 – anything unusual: the library decides, words errors
            s = None
    if s is None:
        s = _scan_library(str(path), data)
    return s


def _scan_library(name: str, data: bytes) -> _Scan:
    from mcap.records import (Attachment, AttachmentIndex, Channel, Chunk, Header, Message,
                              Metadata, Schema, Statistics)
    from mcap.stream_reader import StreamReader, breakup_chunk

    s = _Scan()
    att_index = []
    messages: dict[int, list] = {}
    try:
        # emit_chunks: count and CRC-check chunks ourselves so compressions are known
        for r in StreamReader(io.BytesIO(data), emit_chunks=True, validate_crcs=True).records:
            if isinstance(r, Chunk):
                s.chunk_count += 1
                s.compressions.add(r.compression)
                for cr in breakup_chunk(r, validate_crc=True):
                    _take(s, messages, cr, Schema, Channel, Message)
            elif isinstance(r, Header):
                s.header = r
            elif isinstance(r, Attachment):
                s.attachments.append(r)
            elif isinstance(r, AttachmentIndex):
                att_index.append(r)
            elif isinstance(r, Metadata):
                s.metadata[r.name] = dict(r.metadata)
            elif isinstance(r, Statistics):
                s.statistics = r
            else:
                _take(s, messages, r, Schema, Channel, Message)
        _check_summary_crc(data)
        for ai in att_index:
            _check_attachment_crc(data, ai)
    except ExportError:
        raise
    except Exception as e:  # mcap raises CRCValidationError, McapError, EndOfFile, struct.error…
        raise ExportError(name, f"corrupted MCAP file: {type(e).__name__}: {e}") from None
    if s.header is None:
        raise ExportError(name, "corrupted MCAP file: no Header record")
    s.messages = {cid: _Msgs.from_records(ms) for cid, ms in messages.items()}
    return s


def _take(s: _Scan, messages: dict, r, Schema, Channel, Message) -> None:
    if isinstance(r, Schema):
        s.schemas[r.id] = r
    elif isinstance(r, Channel):
        s.channels[r.id] = r
    elif isinstance(r, Message):
        messages.setdefault(r.channel_id, []).append(r)


class _View:
    """A read-only stream over `data` from `pos` (what ReadDataStream needs), without copying."""

    __slots__ = ("data", "pos")

    def __init__(self, data: bytes, pos: int):
        self.data, self.pos = data, pos

    def read(self, n: int) -> bytes:
        b = self.data[self.pos:self.pos + n] if n >= 0 else self.data[self.pos:]
        self.pos += len(b)
        return b


_RECORD_HEAD = struct.Struct("<BQ")
_CHUNK_HEAD = struct.Struct("<QQQII")   # start, end, uncompressed size, crc, compression length
_MESSAGE_HEAD = np.dtype([("opcode", "u1"), ("length", "<u8"), ("channel_id", "<u2"),
                          ("sequence", "<u4"), ("log_time", "<u8"), ("publish_time", "<u8")])
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 1, 2, 3, 4, 5, 6
_OP_MESSAGE_INDEX, _OP_ATTACHMENT, _OP_ATTACHMENT_INDEX, _OP_STATISTICS = 7, 9, 10, 11
_OP_METADATA, _OP_DATA_END = 12, 15


def _scan_fast(data: bytes) -> _Scan:
    """The library scan's result, read with struct/numpy; raises (anything) where the library
    might read the file differently or fail: corruption, compressed chunks, odd records."""
    records = _top_records(data)
    parse = _parser(data)
    u8 = np.frombuffer(data, dtype=np.uint8)
    s = _Scan()
    att_index: list = []
    message_at: list = []   # file offsets of the Message records, in file order (ints, arrays)
    for i, (op, pos, length) in enumerate(records):
        if op == _OP_CHUNK:
            _scan_chunk(data, u8, s, records, i, parse, message_at)
        else:
            _scan_record(data, s, op, pos, length, parse, message_at, att_index)
    _check_summary_crc(data)
    for ai in att_index:
        _check_attachment_crc(data, ai)
    if s.header is None:
        raise _Fallback("no Header record")
    _group_messages(data, u8, s, message_at)
    return s


def _parsers() -> dict:
    from mcap.records import (Attachment, AttachmentIndex, Channel, ChunkIndex, DataEnd, Footer,
                              Header, Metadata, MetadataIndex, Schema, Statistics, SummaryOffset)

    return {_OP_HEADER: Header, _OP_FOOTER: Footer, _OP_SCHEMA: Schema, _OP_CHANNEL: Channel,
            8: ChunkIndex, _OP_ATTACHMENT: Attachment, _OP_ATTACHMENT_INDEX: AttachmentIndex,
            _OP_STATISTICS: Statistics, _OP_METADATA: Metadata, 13: MetadataIndex,
            14: SummaryOffset, _OP_DATA_END: DataEnd}


def _parser(data: bytes):
    """parse(op, body, length, exact): the record at `body` parsed by the library's own reader;
    it must stay within its length (exact: use all of it, as inside a chunk, where the library
    does not skip padding)."""
    from mcap.data_stream import ReadDataStream

    parsers = _parsers()

    def parse(op: int, body: int, length: int, exact: bool):
        stream = ReadDataStream(_View(data, body))
        r = parsers[op].read(stream)
        if stream.count > length or (exact and stream.count != length):
            raise _Fallback(f"record {op:#x} at {body - 9} is not {length} bytes")
        return r

    parse.known = parsers   # the opcodes it parses
    return parse


def _top_records(data: bytes) -> list[tuple[int, int, int]]:
    """Top-level records up to the first Footer: (opcode, offset, length), bounds checked."""
    head = _RECORD_HEAD.unpack_from
    size = len(data)
    records = []
    pos = len(MAGIC)
    while True:
        if size - pos < 9:
            raise _Fallback("record header past the end of the file")
        op, length = head(data, pos)
        if length > size - pos - 9:
            raise _Fallback("record past the end of the file")
        records.append((op, pos, length))
        pos += 9 + length
        if op == _OP_FOOTER:
            break
    if data[pos:pos + len(MAGIC)] != MAGIC:
        raise _Fallback("no magic after the footer")
    return records


def _scan_chunk(data: bytes, u8: np.ndarray, s: _Scan, records: list, i: int, parse,
                message_at: list) -> None:
    """Chunk records[i]: CRC, then its records (messages by offset, schemas, channels)."""
    _, pos, length = records[i]
    body = pos + 9
    end = body + length
    _, _, _, c_crc, c_len = _CHUNK_HEAD.unpack_from(data, body)
    at = body + 32 + c_len
    compression = str(data[body + 32:at], "utf-8")
    if compression in ("zstd", "lz4"):
        raise _Fallback("compressed chunk")
    (d_len,) = struct.unpack_from("<Q", data, at)
    d0 = at + 8
    d1 = d0 + d_len
    if d1 > end:
        raise _Fallback("chunk data past the chunk record")
    if c_crc != 0 and zlib.crc32(memoryview(data)[d0:d1]) != c_crc:
        raise _Fallback("chunk CRC")
    s.chunk_count += 1
    s.compressions.add(compression)
    # the chunk's message indexes: the records between it and the next chunk
    hints = []
    for op2, pos2, _ in records[i + 1:]:
        if op2 == _OP_CHUNK:
            break
        if op2 == _OP_MESSAGE_INDEX:
            (n,) = struct.unpack_from("<I", data, pos2 + 11)
            hints.append(np.frombuffer(data, "<u8", n // 8, pos2 + 15)[1::2])
    for kind, r in _walk_chunk(data, u8, d0, d1, hints, parse):
        if kind == _OP_MESSAGE:
            message_at.append(r)
        elif kind == _OP_SCHEMA:
            s.schemas[r.id] = r
        else:
            s.channels[r.id] = r


def _scan_record(data: bytes, s: _Scan, op: int, pos: int, length: int, parse,
                 message_at: list, att_index: list) -> None:
    """One top-level record other than a chunk."""
    body = pos + 9
    if op == _OP_MESSAGE:
        if length < 22:
            raise _Fallback("short message record")
        message_at.append(pos)
    elif op == _OP_MESSAGE_INDEX:
        # the library reads every (time, offset) entry; all that can go wrong is the size
        if length < 6:
            raise _Fallback("short message index")
        (n,) = struct.unpack_from("<I", data, body + 2)
        if n % 16 or 6 + n > length:
            raise _Fallback("message index size")
    elif op in parse.known:
        r = parse(op, body, length, False)
        if op == _OP_DATA_END:
            if r.data_section_crc != 0 \
                    and zlib.crc32(memoryview(data)[:pos]) != r.data_section_crc:
                raise _Fallback("data section CRC")
        elif op == _OP_HEADER:
            s.header = r
        elif op == _OP_SCHEMA:
            s.schemas[r.id] = r
        elif op == _OP_CHANNEL:
            s.channels[r.id] = r
        elif op == _OP_ATTACHMENT:
            s.attachments.append(r)
        elif op == _OP_ATTACHMENT_INDEX:
            att_index.append(r)
        elif op == _OP_METADATA:
            s.metadata[r.name] = dict(r.metadata)
        elif op == _OP_STATISTICS:
            s.statistics = r


def _group_messages(data: bytes, u8: np.ndarray, s: _Scan, message_at: list) -> None:
    """s.messages: the Message records at `message_at`, per channel, in file order."""
    at = np.concatenate([np.atleast_1d(np.asarray(a, dtype=np.int64)) for a in message_at]) \
        if message_at else np.zeros(0, dtype=np.int64)
    heads = u8[at[:, None] + np.arange(_MESSAGE_HEAD.itemsize)].view(_MESSAGE_HEAD)[:, 0]
    channel = heads["channel_id"]
    start = at + 31
    length = heads["length"].astype(np.int64) - 22
    cids = np.flatnonzero(np.bincount(channel)).tolist()   # (np.unique would import numpy.ma)
    for cid in cids:
        k = np.flatnonzero(channel == cid) if len(cids) > 1 else slice(None)
        h = heads[k]
        s.messages[cid] = _Msgs(data, h["log_time"].copy(), h["publish_time"].copy(),
                                h["sequence"].astype(np.uint64), start[k].copy(), length[k].copy())


def _walk_chunk(data: bytes, u8: np.ndarray, d0: int, d1: int, hints: list, parse):
    """The records of the chunk data data[d0:d1], as breakup_chunk reads them one after the
    other: yields (MESSAGE, file offset or array of offsets) and (SCHEMA or CHANNEL, record).

    hints: arrays of record offsets relative to d0 (the chunk's message indexes) where message
    records may start. A record's length gives where the next starts; wherever the hinted
    offsets chain up like that, the run is taken at once (checked with numpy), and the walk
    goes on record by record elsewhere. Wrong or missing hints only make it slower.
    """
    head = _RECORD_HEAD.unpack_from
    c = np.zeros(0, dtype=np.int64)   # candidate record offsets in the file, sorted, unique
    if hints and d1 - d0 >= 9:
        off = np.concatenate(hints)
        c = np.sort(off[off <= np.uint64(d1 - d0 - 9)]).astype(np.int64) + d0
        c = c[np.concatenate(([True], c[1:] != c[:-1]))]
    if c.shape[0]:
        h = np.ascontiguousarray(u8[c[:, None] + np.arange(9)])
        lengths = h[:, 1:].view("<u8")[:, 0]
        ok = (h[:, 0] == _OP_MESSAGE) & (lengths >= 22) & (lengths <= np.uint64(d1))
        ends = c + 9 + np.where(ok, lengths, 0).astype(np.int64)
        ok &= ends <= d1
        link = np.zeros(c.shape[0], dtype=bool)   # record k is valid and ends where k + 1 starts
        link[:-1] = ok[:-1] & ok[1:] & (ends[:-1] == c[1:])
        breaks = np.flatnonzero(~link)
    n_hints = c.shape[0]
    p = d0
    while p < d1:
        k = int(np.searchsorted(c, p)) if n_hints else 0
        if k < n_hints and c[k] == p and ok[k]:
            j = int(breaks[np.searchsorted(breaks, k)])   # last record of the run from k
            yield _OP_MESSAGE, c[k:j + 1]
            p = int(ends[j])
            continue
        if d1 - p < 9:
            raise _Fallback("chunk record header past the chunk end")
        op, length = head(data, p)
        body = p + 9
        end = body + length
        if end > d1:
            raise _Fallback("chunk record past the chunk end")
        if op == _OP_MESSAGE:
            if length < 22:
                raise _Fallback("short message record")
            yield _OP_MESSAGE, p
        elif op == _OP_SCHEMA or op == _OP_CHANNEL:
            yield op, parse(op, body, length, True)
        p = end


def _check_summary_crc(data: bytes) -> None:
    """Footer summary_crc: CRC32 of the summary section through the footer's offset field."""
    footer = len(data) - len(MAGIC) - FOOTER_SIZE
    summary_start, _, crc = struct.unpack_from("<QQI", data, footer + 9)
    if summary_start and crc:
        actual = zlib.crc32(data[summary_start:footer + FOOTER_SIZE - 4])
        if actual != crc:
            raise ValueError(f"summary section CRC mismatch (expected {crc:#010x}, "
                             f"calculated {actual:#010x})")


def _check_attachment_crc(data: bytes, index) -> None:
    """An Attachment record ends with the CRC32 of its fields before it (0 = not computed)."""
    start, length = index.offset, index.length
    body = data[start + 9:start + length]
    (crc,) = struct.unpack_from("<I", body, len(body) - 4)
    if crc and zlib.crc32(body[:-4]) != crc:
        raise ValueError(f"CRC mismatch in attachment '{index.name}'")

