"""Where the recorder's bytes go: one MCAP file, and the commands that write it.

:class:`McapFile` creates a new file exclusively at its final path, or replaces an existing
one (``overwrite``) through a temporary file beside it that is moved into place only when
the file is finished, so an existing recording is never left half-written. Every OSError
(a full disk, a vanished folder) becomes a :class:`RecordingError` naming the file.

:class:`FileCommands` is everything the recorder asks of its files, as plain commands
(``open``, ``record``, ``frame``, ``tip``, ``flush``, ``finish``, ...) whose arguments are
records, arrays and numbers, not protobuf messages: a message is built, serialised and (a
frame, an expert pose image) encoded where the command runs. The recorder runs them in a
writer process (:mod:`cathlog.record.process`), or in the caller's thread with
:class:`Inline` (``background=False``); both run the same code in the same order, so they
write the same bytes.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.well_known import MessageEncoding
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_protobuf.schema import register_schema

from cathlog.errors import RecordingError
from cathlog.record import schema as s
from cathlog.record.frames import FrameConfig, FrameEncoder, encode_still, make_encoder

COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}


def check_destination(path: Path, *, overwrite: bool) -> None:
    """Refuse a path that cannot become a recording (a folder, an existing file without
    ``overwrite``), and make its folder."""
    if path.is_dir():
        raise RecordingError(
            f"recording path {path} is a folder; name a .mcap file, or split the run "
            "into run-NNNNN.mcap files with episodes_per_file"
        )
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise RecordingError(
            f"cannot create recording {path}: its folder cannot be made "
            f"({err.strerror or err}); choose a writable --out"
        ) from err
    if path.exists() and not overwrite:
        raise RecordingError(
            f"recording {path} already exists; pass --overwrite (overwrite=True) "
            "to replace it, or choose another --out"
        )


class McapFile:
    """One MCAP file being written: its stream, its channels, and where it will end up."""

    def __init__(
        self,
        path: Path,
        *,
        overwrite: bool,
        chunk_size: int,
        compression: str,
        library: str,
        frame_format: str = "raw",
    ):
        self.path = path
        self._tmp: Path | None = None
        self._finished = False
        self._failed = False
        check_destination(path, overwrite=overwrite)
        try:
            if path.exists():
                fd, tmp = tempfile.mkstemp(
                    prefix=f".{path.name}.", suffix=".partial", dir=path.parent
                )
                self._tmp = Path(tmp)
                self._stream: IO[bytes] = os.fdopen(fd, "wb")
            else:
                self._stream = open(path, "xb")  # closed in finish() / abort()
        except FileExistsError as err:
            raise RecordingError(
                f"recording {path} appeared while opening it; pass --overwrite to replace it"
            ) from err
        except OSError as err:
            raise RecordingError(
                f"cannot create recording {path}: {err.strerror or err}; choose a writable --out"
            ) from err
        self._writer = McapWriter(
            self._stream, chunk_size=chunk_size, compression=COMPRESSION[compression]
        )
        self._channels: dict[str, int] = {}
        with self.guard():
            self._writer.start(profile="", library=library)
            for topic, cls in s.topic_types(frame_format).items():
                schema_id = register_schema(self._writer, cls)
                self._channels[topic] = self._writer.register_channel(
                    topic=topic, message_encoding=MessageEncoding.Protobuf, schema_id=schema_id
                )

    @property
    def writing_to(self) -> Path:
        """The file the bytes go to now (the temporary file while replacing one)."""
        return self._tmp or self.path

    @contextmanager
    def guard(self) -> Iterator[None]:
        """Turn an OSError (disk full, file gone) into a RecordingError naming the file."""
        if self._failed:
            raise RecordingError(
                f"recording {self.writing_to} stopped after a write error; run "
                f"`cathlog recover {self.writing_to}` to keep its complete episodes"
            )
        try:
            yield
        except OSError as err:
            self._failed = True
            self.abort()
            raise RecordingError(
                f"cannot write recording {self.writing_to}: {err.strerror or err}; free disk "
                f"space or choose another --out (`cathlog recover {self.writing_to}` keeps "
                "the episodes written so far)"
            ) from err

    def write(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Add one serialised message of ``topic`` at ``log_time_ns`` (run clock, ns)."""
        with self.guard():
            self._writer.add_message(
                channel_id=self._channels[topic],
                log_time=log_time_ns,
                data=data,
                publish_time=log_time_ns,
            )

    def metadata(self, name: str, data: Mapping[str, str]) -> None:
        with self.guard():
            self._writer.add_metadata(name, dict(data))

    def attachment(self, name: str, media_type: str, data: bytes, log_time_ns: int) -> None:
        with self.guard():
            self._writer.add_attachment(
                create_time=0, log_time=log_time_ns, name=name, media_type=media_type, data=data
            )

    def flush(self) -> None:
        with self.guard():
            self._writer.flush()

    def finish(self) -> None:
        """Write the summary and footer, close, and move a temporary file into place."""
        if self._finished and not self._failed:
            return
        with self.guard():  # after a write error, this raises it again
            self._writer.finish()
            self._stream.close()
            if self._tmp is not None:
                os.replace(self._tmp, self.path)
        self._finished = True

    def abort(self) -> None:
        """Close without a summary: what was flushed stays recoverable."""
        self._finished = True
        try:
            self._stream.close()
        except OSError:
            pass


class FileCommands:
    """The recorder's commands, run in order against the file being written (one at a time).

    Commands carry records, arrays and numbers, never protobuf messages: a message is built
    and serialised where the command runs, so that in the writer process the env's step pays
    for neither (serialising a perception record's polyline alone costs ~70 us).
    """

    def __init__(self) -> None:
        self._file: McapFile | None = None
        self._frames = FrameConfig()
        self._encoder: FrameEncoder = make_encoder(self._frames)

    def _current(self) -> McapFile:
        assert self._file is not None, "the recorder writes only between open and finish"
        return self._file

    def open(
        self,
        path: str,
        overwrite: bool,
        chunk_size: int,
        compression: str,
        library: str,
        frames: FrameConfig,
    ) -> None:
        self._file = McapFile(
            Path(path),
            overwrite=overwrite,
            chunk_size=chunk_size,
            compression=compression,
            library=library,
            frame_format=frames.format,
        )
        self._frames, self._encoder = frames, make_encoder(frames)

    def metadata(self, name: str, data: Mapping[str, str]) -> None:
        self._current().metadata(name, data)

    def attachment(self, name: str, media_type: str, data: bytes, log_time_ns: int) -> None:
        self._current().attachment(name, media_type, data, log_time_ns)

    def record(self, record: Any, log_time_ns: int) -> None:
        """A record of :mod:`cathlog.record.schema` (``Step``, ``Perception``, ...)."""
        data = record.to_proto().SerializeToString()
        self._current().write(record.TOPIC, data, log_time_ns)

    def frame(self, log_time_ns: int, image: np.ndarray, key: bool = False) -> None:
        """Encode a frame by the file's FrameConfig (``key``: a key frame, kept whole)."""
        f = self._current()
        try:
            data = self._encoder.encode(image, log_time_ns, key)
        except RecordingError as err:
            raise RecordingError(f"recording {f.writing_to}: {err}") from err
        f.write(s.TOPIC_IMAGE, data, log_time_ns)

    def image_attachment(self, name: str, image: np.ndarray, log_time_ns: int) -> None:
        """An expert pose image as ``expert/<name>.png`` (lossless frame formats) or
        ``.jpg`` at the key frames' quality (lossy ones)."""
        c = self._frames
        fmt = c.still_format
        data = encode_still(image, fmt, quality=c.key_quality, png_level=c.png_level)
        ext, media = ("jpg", s.MEDIA_JPEG) if fmt == "jpeg" else ("png", s.MEDIA_PNG)
        self.attachment(f"{s.ATTACH_EXPERT_PREFIX}{name}.{ext}", media, data, log_time_ns)

    def tip(self, log_time_ns: int, tip_px: tuple[float, float], heading_deg: float) -> None:
        msg = s.tip_message(tip_px, heading_deg, log_time_ns)
        self._current().write(s.TOPIC_TIP, msg.SerializeToString(), log_time_ns)

    def skeleton(self, log_time_ns: int, points_px: np.ndarray) -> None:
        msg = s.skeleton_message(points_px, log_time_ns)
        self._current().write(s.TOPIC_SKELETON, msg.SerializeToString(), log_time_ns)

    def log(self, log_time_ns: int, text: str, level: str) -> None:
        msg = s.log_message(text, level, log_time_ns)
        self._current().write(s.TOPIC_LOG, msg.SerializeToString(), log_time_ns)

    def flush(self) -> None:
        """An episode's end: its video stream ends, the chunk closes, the file is flushed."""
        self._encoder.end_episode()
        self._current().flush()

    def finish(self) -> None:
        f, self._file = self._current(), None
        f.finish()

    def abort(self) -> None:
        """Close without a summary, as a crash would: what was flushed stays recoverable."""
        if self._file is not None:
            self._file.abort()
            self._file = None


class Inline:
    """Runs the recorder's commands at once, in the caller's thread (``background=False``).

    The same interface as :class:`cathlog.record.process.WriterProcess`."""

    def __init__(self) -> None:
        self._commands = FileCommands()

    def submit(self, command: str, *args: Any) -> None:
        getattr(self._commands, command)(*args)

    def frame(self, log_time_ns: int, image: np.ndarray, key: bool = False) -> None:
        self._commands.frame(log_time_ns, image, key)

    def wait(self) -> None:
        pass

    def checkpoint(self) -> None:
        pass

    def stop(self) -> None:
        pass

    def abort(self) -> None:
        self._commands.abort()
