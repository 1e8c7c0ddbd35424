"""Rewrite a recording with one thing changed (a message, a metadata record, an attachment)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import Writer


def rewrite(
    src: Path,
    dst: Path,
    *,
    message: Callable[[str, bytes], bytes] | None = None,
    metadata: Callable[[str, dict], dict] | None = None,
    attachment: Callable[[str, bytes], bytes] | None = None,
) -> Path:
    """Copy ``src`` to ``dst``; each callback may replace a message's bytes (by topic), a
    metadata record (by name) or an attachment's bytes (by name)."""
    topics: dict[int, str] = {}
    schemas: dict[int, int] = {}
    channels: dict[int, int] = {}
    with open(src, "rb") as stream, open(dst, "wb") as out:
        w = Writer(out)
        w.start(profile="", library="test edit")
        for record in StreamReader(stream).records:
            if isinstance(record, Schema) and record.id not in schemas:
                schemas[record.id] = w.register_schema(record.name, record.encoding, record.data)
            elif isinstance(record, Channel) and record.id not in channels:
                topics[record.id] = record.topic
                channels[record.id] = w.register_channel(
                    record.topic,
                    record.message_encoding,
                    schemas.get(record.schema_id, 0),
                    dict(record.metadata),
                )
            elif isinstance(record, Message):
                data = record.data
                if message is not None:
                    data = message(topics[record.channel_id], data)
                w.add_message(
                    channels[record.channel_id],
                    record.log_time,
                    data,
                    record.publish_time,
                    record.sequence,
                )
            elif isinstance(record, Metadata):
                values = dict(record.metadata)
                if metadata is not None:
                    values = metadata(record.name, values)
                w.add_metadata(record.name, values)
            elif isinstance(record, Attachment):
                data = record.data
                if attachment is not None:
                    data = attachment(record.name, data)
                w.add_attachment(
                    record.create_time, record.log_time, record.name, record.media_type, data
                )
        w.finish()
    return dst
