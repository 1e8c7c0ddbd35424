"""Rewrite the complete episodes of a cut-off recording into a valid, indexed MCAP file.

A recording cut mid-write (a crash, SIGKILL, a full disk) has no summary or footer, but the
recorder closed a chunk and flushed at every episode's end, so every episode whose
``/episode/summary`` was written lies in complete chunks. ``mcap.stream_reader.StreamReader``
yields the records of complete chunks in order, then raises at the cut. ``recover`` reads the
source twice, never writing to it: once to find the last summary, once to copy schemas,
channels, metadata, attachments and every message up to that summary.

Damaged chunks. Every chunk's CRC is checked (and its data decompressed) on its own: a chunk
that fails is dropped, its byte range reported, and so is every episode whose time span it
overlaps (an episode spans the run clock from the previous summary to its own), counted as
``episodes_damaged``; the other episodes are copied whole.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO, NamedTuple

from mcap.records import Attachment, Channel, Chunk, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from cathlog import untrusted
from cathlog.errors import RecordingError
from cathlog.fileio import recovered_path
from cathlog.record import schema as s


class RecoveryReport(NamedTuple):
    """What ``recover`` kept and dropped."""

    source: Path
    destination: Path
    episodes_kept: int
    messages_kept: int
    episodes_dropped: int  # the episode in flight at the cut (0 or 1)
    messages_dropped: int  # readable messages after the last summary
    bytes_unreadable: int  # bytes after the last readable record (0 at a valid end)
    cut: str  # why reading stopped: "" at a valid end of file, else the error
    episodes_damaged: int = 0  # complete episodes dropped because a chunk of theirs is damaged
    damaged_chunks: tuple[str, ...] = ()  # "bytes START-END" of each chunk that failed its CRC

    def __str__(self) -> str:
        damaged = (
            f", dropped {len(self.damaged_chunks)} damaged chunks ("
            f"{', '.join(self.damaged_chunks[:4])}{', ...' if len(self.damaged_chunks) > 4 else ''}"
            f") holding {self.episodes_damaged} episodes"
            if self.damaged_chunks
            else ""
        )
        return (
            f"kept {self.episodes_kept} complete episodes ({self.messages_kept} messages), "
            f"dropped {self.episodes_dropped} incomplete ({self.messages_dropped} readable "
            f"messages, {self.bytes_unreadable} unreadable bytes){damaged} -> {self.destination}"
        )


def default_destination(src: Path) -> Path:
    """``run.mcap`` -> ``run.recovered.mcap`` beside it."""
    return recovered_path(src)


class _Damaged(NamedTuple):
    start: int  # byte offsets of the chunk record in the file
    end: int
    first_ns: int  # the log times its header says it holds
    last_ns: int


def _records(
    stream: BinaryIO, cut: list[str], damaged: list[_Damaged] | None = None
) -> Iterator[McapRecord]:
    """Every readable record; a chunk whose CRC or data fails is skipped (and put in
    ``damaged``); at the cut, the reason is put in ``cut`` and it stops."""
    try:
        # reads clamped to the file: a damaged length cannot allocate gigabytes
        source = untrusted.ClampedReads(stream)
        for record in StreamReader(source, emit_chunks=True, record_size_limit=1 << 32).records:
            if not isinstance(record, Chunk):
                yield record
                continue
            try:
                inner = breakup_chunk(record, validate_crc=True)
            except Exception:  # CRC, zstd or record parsing: the chunk's bytes are damaged
                if damaged is not None:
                    end = stream.tell()
                    # opcode + length + the chunk's fixed fields, compression name and data
                    size = 9 + 8 * 3 + 4 + 4 + len(record.compression) + 8 + len(record.data)
                    damaged.append(
                        _Damaged(
                            end - size, end, record.message_start_time, record.message_end_time
                        )
                    )
                continue
            yield from inner
    except Exception as err:  # the mcap library raises several kinds at a cut
        cut.append(f"{type(err).__name__}: {err}" if str(err) else type(err).__name__)


class _Scan(NamedTuple):
    keep: int  # messages up to and including the last summary
    episodes: int
    readable: int  # messages read before the cut
    tail_episodes: set[int]  # episodes seen on /step after the last summary
    bytes_unreadable: int
    damaged: list[_Damaged]  # chunks that failed their CRC
    dropped_spans: list[tuple[int, int]]  # [first, last] log ns of episodes they touched
    episodes_damaged: int


def _scan(src: Path) -> _Scan:
    channels: dict[int, str] = {}
    count = last_summary_at = episodes = good_until = 0
    tail_episodes: set[int] = set()
    summaries: list[tuple[int, int]] = []  # (log time ns, episode) of each readable summary
    cut: list[str] = []
    damaged: list[_Damaged] = []
    with open(src, "rb") as stream:
        size = os.fstat(stream.fileno()).st_size
        for record in _records(stream, cut, damaged):
            good_until = stream.tell()
            count, last_summary_at, episodes = _count(
                record, channels, tail_episodes, count, last_summary_at, episodes
            )
            if isinstance(record, Message) and channels.get(record.channel_id) == s.TOPIC_SUMMARY:
                summaries.append(
                    (record.log_time, s.EpisodeSummaryProto.FromString(record.data).episode)
                )
    unreadable = size - good_until if cut else 0
    spans, lost = _damaged_episodes(summaries, damaged)
    return _Scan(
        last_summary_at,
        episodes - len(spans),
        count,
        tail_episodes,
        unreadable,
        damaged,
        spans,
        len(spans) + lost,
    )


def _damaged_episodes(
    summaries: list[tuple[int, int]], damaged: list[_Damaged]
) -> tuple[list[tuple[int, int]], int]:
    """The time spans of the complete episodes a damaged chunk overlaps, and how many episodes
    were lost whole (their summary was in a damaged chunk: a gap in the episode numbers)."""
    if not damaged:
        return [], 0
    spans, start = [], 0
    for log_time, _episode in sorted(summaries):
        if any(d.first_ns <= log_time and d.last_ns >= start for d in damaged):
            spans.append((start, log_time))
        start = log_time + 1  # the next reset comes 1 ns later (see the writer)
    numbers = sorted({episode for _, episode in summaries})
    lost = (numbers[-1] - numbers[0] + 1 - len(numbers)) if numbers else 0
    return spans, lost


def _count(
    record: McapRecord,
    channels: dict[int, str],
    tail_episodes: set[int],
    count: int,
    last_summary_at: int,
    episodes: int,
) -> tuple[int, int, int]:
    if isinstance(record, Channel):
        channels[record.id] = record.topic
    elif isinstance(record, Message):
        count += 1
        topic = channels.get(record.channel_id)
        if topic == s.TOPIC_SUMMARY:
            last_summary_at, episodes = count, episodes + 1
            tail_episodes.clear()
        elif topic == s.TOPIC_STEP:
            tail_episodes.add(s.StepProto.FromString(record.data).episode)
    return count, last_summary_at, episodes


def recover(
    src: str | os.PathLike[str],
    dst: str | os.PathLike[str] | None = None,
    *,
    overwrite: bool = False,
) -> RecoveryReport:
    """Write the complete episodes of ``src`` to ``dst`` (default ``<src>.recovered.mcap``)."""
    src = Path(src)
    dst = Path(dst) if dst is not None else default_destination(src)
    if not src.is_file():
        raise RecordingError(f"cannot recover {src}: no such file")
    if dst.exists() and (not overwrite or dst.samefile(src)):
        why = "is the source" if dst.samefile(src) else "already exists"
        raise RecordingError(
            f"recovery output {dst} {why}; pass -o with another path"
            + ("" if why == "is the source" else " or --overwrite to replace it")
        )
    try:
        with open(src, "rb") as f:
            magic = f.read(8)
    except OSError as err:
        raise RecordingError(f"cannot read {src}: {err.strerror or err}") from err
    if magic != b"\x89MCAP0\r\n":
        raise RecordingError(
            f"{src} is not an MCAP file (invalid magic {magic!r}); nothing to recover"
        )

    scan = _scan(src)
    tmp = dst.with_name(f".{dst.name}.partial")
    cut: list[str] = []
    try:
        with open(tmp, "wb") as out:
            written = _copy(src, out, scan.keep, cut, scan.dropped_spans)
        os.replace(tmp, dst)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise RecordingError(f"cannot write recovery output {dst}: {err.strerror or err}") from err
    return RecoveryReport(
        source=src,
        destination=dst,
        episodes_kept=scan.episodes,
        messages_kept=written,
        # the episode in flight: seen on /step after the last summary, or lost in the cut
        episodes_dropped=len(scan.tail_episodes) or int(scan.bytes_unreadable > 0),
        messages_dropped=scan.readable - written,
        bytes_unreadable=scan.bytes_unreadable,
        cut=cut[0] if cut else "",
        episodes_damaged=scan.episodes_damaged,
        damaged_chunks=tuple(f"bytes {d.start}-{d.end}" for d in scan.damaged),
    )


def _copy(
    src: Path, out: BinaryIO, keep: int, cut: list[str], dropped: list[tuple[int, int]]
) -> None:
    """Copy schemas, channels, metadata, attachments and the first ``keep`` messages but those
    of the ``dropped`` time spans (episodes a damaged chunk touched); returns how many were
    written."""
    copier = _Copier(McapWriter(out, compression=CompressionType.ZSTD), keep, dropped)
    with open(src, "rb") as stream:
        for record in _records(stream, cut):
            copier.copy(record)
    copier.writer.add_metadata(
        s.META_RECOVERY, {"source": src.name, "messages_kept": str(copier.written)}
    )
    copier.writer.finish()
    return copier.written


class _Copier:
    """Re-registers schemas and channels (ids as the new file numbers them) and copies."""

    def __init__(self, writer: McapWriter, keep: int, dropped: list[tuple[int, int]]):
        self.writer = writer
        self.keep = keep
        self.dropped = dropped
        self.copied = 0
        self.written = 0
        self.schema_ids: dict[int, int] = {}
        self.channel_ids: dict[int, int] = {}
        self.summary_channels: set[int] = set()
        writer.start(profile="", library="cathlog recover")

    def copy(self, record: McapRecord) -> None:
        w = self.writer
        if isinstance(record, Schema) and record.id not in self.schema_ids:
            self.schema_ids[record.id] = w.register_schema(
                record.name, record.encoding, record.data
            )
        elif isinstance(record, Channel) and record.id not in self.channel_ids:
            self.channel_ids[record.id] = w.register_channel(
                topic=record.topic,
                message_encoding=record.message_encoding,
                schema_id=self.schema_ids.get(record.schema_id, 0),
                metadata=dict(record.metadata),
            )
            if record.topic == s.TOPIC_SUMMARY:
                self.summary_channels.add(record.id)
        elif isinstance(record, Metadata):
            w.add_metadata(record.name, dict(record.metadata))
        elif isinstance(record, Attachment):
            w.add_attachment(
                record.create_time, record.log_time, record.name, record.media_type, record.data
            )
        elif isinstance(record, Message) and self.copied < self.keep:
            self.copied += 1
            if any(a <= record.log_time <= b for a, b in self.dropped):
                return
            self.written += 1
            w.add_message(
                channel_id=self.channel_ids[record.channel_id],
                log_time=record.log_time,
                data=record.data,
                publish_time=record.publish_time,
                sequence=record.sequence,
            )
            if record.channel_id in self.summary_channels:
                w.flush()  # close the chunk at each episode's end, as the recorder did
