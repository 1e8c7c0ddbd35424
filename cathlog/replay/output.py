"""The file a replay writes: a new MCAP with ``/replay/...`` topics beside copies of its inputs.

The copies are the source's own messages, byte for byte on their own topics, schemas and log
times, so the original and the replay lie side by side in rerun and Foxglove (``/step`` beside
``/replay/step``, ``/camera/image`` under ``/replay/catheter/skeleton``). The file carries the
usual metadata records (so :mod:`cathlog.record.reader` opens it), a ``run`` record of kind
``replay`` (the source's algorithm, policy, phantom and seed), and a ``replay`` record naming the
source and its SHA-256; the phantom attachment is copied. It is written to a temporary file
beside its destination and moved into place when finished: a replay that fails leaves no
half-written file, and the source is only ever read.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterable, Mapping
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import pandas as pd
from mcap.reader import make_reader
from mcap.well_known import MessageEncoding
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_protobuf.schema import register_schema

from cathlog import untrusted
from cathlog.errors import ReplayError
from cathlog.record import reader
from cathlog.record import schema as s
from cathlog.record.writer import git_commit
from cathlog.replay.load import Source

REPLAY_FILE = "replay.mcap"
CHUNK_SIZE = 1 << 20


def _version(name: str) -> str:
    try:
        return version(name)
    except PackageNotFoundError:
        return ""


class ReplayWriter:
    """Writes one replay file for ``source`` (see the module docstring).

    Args:
        path: the ``.mcap`` to write; refused when it is the source, or exists without
            ``overwrite``.
        source: the recording replayed.
        mode: actions | perception | correction.
        config: the replay's own config (JSON-serialisable), stored with the source's.
        episodes: the episodes replayed.
        copies_frames: frames are copied (raw frames do not compress: chunks stay uncompressed).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        source: Source,
        *,
        mode: str,
        config: Mapping[str, Any],
        episodes: Iterable[int],
        overwrite: bool = False,
        copies_frames: bool = False,
    ):
        self.path = Path(path)
        self.source = source
        if self.path.exists() and self.path.resolve() == source.path.resolve():
            raise ReplayError(f"replay output {self.path} is the source recording; choose --out")
        if self.path.exists() and not overwrite:
            raise ReplayError(
                f"replay output {self.path} already exists; pass --overwrite or choose --out"
            )
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(
            prefix=f".{self.path.name}.", suffix=".partial", dir=self.path.parent
        )
        self._tmp = Path(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(self._tmp, 0o666 & ~umask)  # mkstemp's 0600 would stay after the rename
        self._stream = os.fdopen(fd, "wb")
        compression = CompressionType.NONE if copies_frames else CompressionType.ZSTD
        self._writer = McapWriter(self._stream, chunk_size=CHUNK_SIZE, compression=compression)
        self._writer.start(profile="", library=f"cathlog {_version('cathlog')} replay")
        self._channels: dict[str, int] = {}
        self._copied: dict[int, int] = {}  # source channel id -> channel id here
        self._copied_schemas: dict[int, int] = {}
        self._source_stream = open(source.path, "rb")  # read-only; closed in close()
        # the source is untrusted: CRCs checked, reads clamped (cathlog.record.reader)
        self._source = reader.CheckedReader(
            make_reader(untrusted.ClampedReads(self._source_stream), validate_crcs=True),
            source.path,
        )
        self._closed = False
        self._write_metadata(mode, config, list(episodes))

    # --- setup -----------------------------------------------------------------------------
    def _write_metadata(self, mode: str, config: Mapping[str, Any], episodes: list[int]) -> None:
        meta = self.source.info.metadata
        recording = dict(meta.get(s.META_RECORDING, {}))
        recording.update(
            {
                s.KEY_SCHEMA_VERSION: s.SCHEMA_VERSION,
                s.KEY_GIT_COMMIT: git_commit(),
                s.KEY_FILE_INDEX: "0",
                s.KEY_EPISODES_PER_FILE: "",
            }
        )
        w = self._writer
        w.add_metadata(s.META_RECORDING, recording)
        w.add_metadata(s.META_VERSIONS, {d: _version(d) for d in s.VERSIONED_DISTRIBUTIONS})
        both = {"replay": dict(config), "source": self.source.config}
        w.add_metadata(s.META_CONFIG, {s.KEY_CONFIG_JSON: json.dumps(both, sort_keys=True)})
        if s.META_NAMES in meta:
            w.add_metadata(s.META_NAMES, dict(meta[s.META_NAMES]))
        run = {**meta.get(s.META_RUN, {}), s.KEY_RUN_KIND: "replay"}
        w.add_metadata(s.META_RUN, run)
        w.add_metadata(
            s.META_REPLAY,
            {
                s.KEY_REPLAY_MODE: mode,
                s.KEY_REPLAY_SOURCE: str(self.source.path),
                s.KEY_REPLAY_SOURCE_SHA256: self.source.sha256,
                s.KEY_REPLAY_EPISODES: json.dumps(episodes),
            },
        )
        phantom = recording.get(s.KEY_PHANTOM_FILE, "")
        for attachment in self._source.iter_attachments():
            if attachment.name == phantom:
                w.add_attachment(
                    attachment.create_time,
                    attachment.log_time,
                    attachment.name,
                    attachment.media_type,
                    attachment.data,
                )

    # --- writing ---------------------------------------------------------------------------
    def copy(self, topics: Iterable[str], start_ns: int, end_ns: int) -> int:
        """Copy the source's messages of ``topics`` in [start_ns, end_ns]; returns how many."""
        n = 0
        messages = self._source.iter_messages(
            topics=list(topics), starting_at=start_ns, ending_at=end_ns
        )
        for schema, channel, message in messages:
            if channel.id not in self._copied:
                schema_id = 0
                if schema is not None:
                    if schema.id not in self._copied_schemas:
                        self._copied_schemas[schema.id] = self._writer.register_schema(
                            schema.name, schema.encoding, schema.data
                        )
                    schema_id = self._copied_schemas[schema.id]
                self._copied[channel.id] = self._writer.register_channel(
                    topic=channel.topic,
                    message_encoding=channel.message_encoding,
                    schema_id=schema_id,
                    metadata=dict(channel.metadata),
                )
            self._writer.add_message(
                channel_id=self._copied[channel.id],
                log_time=message.log_time,
                data=message.data,
                publish_time=message.publish_time,
                sequence=message.sequence,
            )
            n += 1
        return n

    def write(self, topic: str, message: Any, log_time_ns: int) -> None:
        """A protobuf message on a replay topic (``schema.REPLAY_TOPIC_TYPES``)."""
        if topic not in self._channels:
            cls = s.REPLAY_TOPIC_TYPES[topic]
            schema_id = register_schema(self._writer, cls)
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding=MessageEncoding.Protobuf, schema_id=schema_id
            )
        self._writer.add_message(
            channel_id=self._channels[topic],
            log_time=int(log_time_ns),
            data=message.SerializeToString(),
            publish_time=int(log_time_ns),
        )

    def write_record(self, topic: str, record: Any, log_time_ns: int) -> None:
        """A schema record (Step, Perception, ReplayResult, ...) on a replay topic."""
        self.write(topic, record.to_proto(), log_time_ns)

    def flush(self) -> None:
        """Close the open chunk (at each episode's end, as the recorder does)."""
        self._writer.flush()

    def close(self) -> Path:
        """Finish the file and move it into place; returns its path."""
        if not self._closed:
            self._closed = True
            self._writer.finish()
            self._stream.close()
            self._source_stream.close()
            os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        """Drop the file being written (after an error)."""
        if not self._closed:
            self._closed = True
            self._stream.close()
            self._source_stream.close()
            self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> ReplayWriter:
        return self

    def __exit__(self, exc_type, *exc) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


# --- reading a replay file back -----------------------------------------------------------------
def read_replay(path: str | os.PathLike[str], topic: str) -> pd.DataFrame:
    """One row per message of a replay topic (``/replay/step``, ``/replay/result``, ...),
    flattened as :mod:`cathlog.record.reader` flattens the source's tables."""
    if topic not in s.REPLAY_RECORD_TYPES:
        raise ReplayError(
            f"topic {topic!r} is not a replay record topic; expected one of "
            f"{sorted(s.REPLAY_RECORD_TYPES)}"
        )
    record_type = s.REPLAY_RECORD_TYPES[topic]
    proto = s.REPLAY_TOPIC_TYPES[topic]
    names = reader.read_info(path).names
    rows = []
    with reader.open_recording(path) as mcap:
        for _, _, message in mcap.iter_messages(topics=[topic]):
            row = reader.flatten(record_type.from_proto(proto.FromString(message.data)), names)
            for key, value in list(row.items()):
                if isinstance(value, dict):  # ReplayResult.stats: one column per figure
                    row.update({f"{key}.{k}": v for k, v in row.pop(key).items()})
            row["log_time_ns"] = message.log_time
            rows.append(row)
    return pd.DataFrame(rows)
