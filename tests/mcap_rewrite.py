"""Rewrite a plan.mcap record by record with the mcap library (a hostile sender's tool).

`rewrite_mcap(src, dst, attachments=..., metadata=..., message=...)` copies every schema,
channel, message, attachment and metadata record of `src` into a new, valid MCAP file `dst`
(every CRC correct), replacing attachment data by name, metadata records by name and, through
`message(topic, data) -> data`, message payloads. Used by the tests of untrusted plan files.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer


def rewrite_mcap(src: Path, dst: Path, *, attachments: dict[str, bytes] | None = None,
                 metadata: dict[str, dict[str, str]] | None = None,
                 message: Callable[[str, bytes], bytes] | None = None) -> Path:
    attachments, metadata = attachments or {}, metadata or {}
    with open(src, "rb") as fin, open(dst, "wb") as fout:
        reader = make_reader(fin)
        header = reader.get_header()
        w = Writer(fout, compression=CompressionType.NONE)
        w.start(profile=header.profile, library=header.library)
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for schema, channel, msg in reader.iter_messages(log_time_order=False):
            if schema is not None and schema.id not in schema_ids:
                schema_ids[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channel_ids:
                channel_ids[channel.id] = w.register_channel(
                    channel.topic, channel.message_encoding,
                    schema_ids.get(channel.schema_id, 0), dict(channel.metadata))
            data = message(channel.topic, bytes(msg.data)) if message else bytes(msg.data)
            w.add_message(channel_ids[channel.id], msg.log_time, data, msg.publish_time,
                          msg.sequence)
        for a in reader.iter_attachments():
            w.add_attachment(a.create_time, a.log_time, a.name, a.media_type,
                             attachments.get(a.name, bytes(a.data)))
        for m in reader.iter_metadata():
            w.add_metadata(m.name, metadata.get(m.name, dict(m.metadata)))
        w.finish()
    return dst
