"""Where the recorder's bytes go: one MCAP file, and the thread that writes it.

:class:`McapFile` creates a new file exclusively at its final path, or replaces an existing
one (``overwrite``) through a temporary file beside it that is moved into place only when
the file is finished, so an existing recording is never left half-written. Every OSError
(a full disk, a vanished folder) becomes a :class:`RecordingError` naming the file.

:class:`BackgroundWriter` runs the file's work (serialising into chunks, compressing,
checksumming, writing) on one thread, in submission order, so the env's step pays only for
handing the message over: a 960x720 frame costs ~0.9 ms to put into a chunk and write, more
than half an env step. ``wait()`` blocks until everything submitted is done and re-raises the
first error the thread met; every later call re-raises it too.
"""

from __future__ import annotations

import os
import queue
import tempfile
import threading
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

from mcap.well_known import MessageEncoding
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_protobuf.schema import register_schema

from cathlog.errors import RecordingError
from cathlog.record import schema as s

COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}


class McapFile:
    """One MCAP file being written: its stream, its channels, and where it will end up."""

    def __init__(
        self, path: Path, *, overwrite: bool, chunk_size: int, compression: str, library: str
    ):
        self.path = path
        self._tmp: Path | None = None
        self._finished = False
        self._failed = False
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
            for topic, cls in s.TOPIC_TYPES.items():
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

    def write(self, topic: str, message: Any, log_time_ns: int) -> None:
        with self.guard():
            self._writer.add_message(
                channel_id=self._channels[topic],
                log_time=log_time_ns,
                data=message.SerializeToString(),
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


class BackgroundWriter:
    """Runs submitted calls on one thread, in order; a bounded queue applies backpressure."""

    def __init__(self, max_pending: int = 64):
        self._queue: queue.Queue[tuple[Callable[..., None], tuple[Any, ...]] | None] = queue.Queue(
            max_pending
        )
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="cathlog-recorder", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while (item := self._queue.get()) is not None:
            fn, args = item
            try:
                if self._error is None:  # after an error, drop the rest
                    fn(*args)
            except BaseException as err:  # re-raised in the caller's thread by check()
                self._error = err
            finally:
                self._queue.task_done()
        self._queue.task_done()

    def check(self) -> None:
        if self._error is not None:
            raise self._error

    def submit(self, fn: Callable[..., None], *args: Any) -> None:
        self.check()
        self._queue.put((fn, args))

    def wait(self) -> None:
        self._queue.join()
        self.check()

    def stop(self) -> None:
        """Finish what was submitted and end the thread (safe to call twice)."""
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()


class Immediate:
    """The same interface as :class:`BackgroundWriter`, running each call at once."""

    def check(self) -> None:
        pass

    def submit(self, fn: Callable[..., None], *args: Any) -> None:
        fn(*args)

    def wait(self) -> None:
        pass

    def stop(self) -> None:
        pass
