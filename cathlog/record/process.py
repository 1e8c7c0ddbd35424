"""The writer process: the recorder's MCAP work on a core of its own.

Why a process. A recorded step hands over a 960x720 mono8 frame (691 KB) and a few small
records. On a thread, the mcap library copies each frame several times into its chunks while
holding the GIL, and building and serialising the protobuf messages holds it too: frames
every step cost 20-25% of a 5 ms env step. In a process, all of that runs on another core,
and so does encoding frames (JPEG, PNG, H.264; :mod:`cathlog.record.frames`) and expert pose
images: the step pays for one copy of the frame into shared memory (~0.1 ms), for pickling
its records (~0.07 ms) and for one write to a pipe.

Protocol. Commands (the methods of :class:`~cathlog.record.sink.FileCommands` and their
arguments: records, arrays, numbers) travel pickled over one pipe in batches (one write and
one wake-up of the process per 8 commands) and run in order. A frame's
pixels go into a ring of shared memory; the process answers "read" once it has copied them
out, and that place is written again. A ``sync`` is answered once everything before it has
run: :meth:`~WriterProcess.wait` waits for the answer to its own sync (``close``, and each
episode's end by default: the episode is then in the file, whatever process dies next),
:meth:`~WriterProcess.checkpoint` for the previous one (each episode's end with the
recorder's ``fast``: the env does not wait while the last frames of an episode are written,
the process is never more than an episode behind, and a writer process that dies may take
the previous episode with it). The process sends its first error at once, the recorder's
next call raises it, and the process drops the commands that follow.

Dying with the parent. The process reads the pipe to its end. A parent that dies without
closing the recorder (SIGKILL, a crash) leaves what it has sent in the pipe and the ring: the
process runs it (every episode ended, its flush included), closes the file without a summary
and exits, and ``cathlog recover`` keeps those episodes. It runs in a session of its own, so
a Ctrl-C in the terminal reaches only the parent, which then closes the recording.

A fresh interpreter from ``subprocess`` (~0.3 s to start, while the caller's first steps
run), not ``multiprocessing``: forking a process that runs OpenCV's threads may deadlock the
child, and spawn and forkserver re-import the caller's ``__main__``. Linux only (``memfd``);
elsewhere record with ``background=False``.
"""

from __future__ import annotations

import fcntl
import math
import mmap
import os
import pickle
import resource
import select
import struct
import subprocess
import sys
import traceback
from collections import deque
from pathlib import Path
from typing import IO, Any

import numpy as np

from cathlog.errors import RecordingError
from cathlog.record.sink import FileCommands

# commands and their small records: a step's fit many times over
PIPE_BYTES = 1 << 20
# commands are sent once this many wait (a step's, with a frame, are 5), or at a sync: one
# write, one wake-up of the process, for 1-2 steps, and the process is never far behind
BATCH_COMMANDS = 8
# frames: shared memory the process reads them from, a ring of 12 960x720 mono8 frames; a
# larger ring copies slower (its pages fall out of the caches: at 32 MB, 2x slower)
FRAME_BYTES = 8 << 20
_LENGTH = struct.Struct("<Q")
_CHILD = "import sys; from cathlog.record.process import serve; serve(*map(int, sys.argv[1:]))"


def _write_all(fd: int, data: Any) -> None:
    view = memoryview(data).cast("B")
    while view:
        view = view[os.write(fd, view) :]


def _encode(message: Any) -> bytes:
    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    return _LENGTH.pack(len(data)) + data


def _read_fd(fd: int, n: int) -> bytes:
    parts = []
    while n:
        part = os.read(fd, n)
        if not part:
            raise EOFError
        parts.append(part)
        n -= len(part)
    return b"".join(parts)


def _read_stream(stream: IO[bytes], n: int) -> bytes:
    data = stream.read(n)
    if len(data) < n:
        raise EOFError
    return data


def _child_env() -> dict[str, str]:
    """This environment, with this cathlog first on the path: the process runs our code.

    glibc's malloc returns a freed buffer of a frame's size to the kernel, and the next one is
    faulted in again, page by page: ~340 page faults a frame in a small process. Kept in the
    heap (the thresholds below, bytes), the buffers are reused. The process does no linear
    algebra: one OpenBLAS thread, not one per core polling for work.
    """
    root = str(Path(__file__).resolve().parents[2])
    path = [root, *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
    return {
        "MALLOC_MMAP_THRESHOLD_": str(32 << 20),
        "MALLOC_TRIM_THRESHOLD_": str(128 << 20),
        "OPENBLAS_NUM_THREADS": "1",
        **os.environ,
        "PYTHONPATH": os.pathsep.join(path),
    }


def ring_bytes(wanted: int) -> int:
    """The frame ring's size: ``wanted`` bytes, within the process's file-size limit.

    A memfd is a file: ``ulimit -f`` (RLIMIT_FSIZE) caps it as it caps the recording, and a
    larger ring would fail to start. Frames that do not fit the ring go through the pipe."""
    soft = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    limit = wanted if soft == resource.RLIM_INFINITY else min(wanted, soft)
    return max(mmap.PAGESIZE, limit)


class WriterProcess:
    """Runs the recorder's commands in a writer process; the interface of ``sink.Inline``.

    ``frame_bytes``: the size of the frame ring (a page when no frames are recorded)."""

    def __init__(self, frame_bytes: int | None = None) -> None:
        if not hasattr(os, "memfd_create"):
            raise RecordingError(
                "the recorder's writer process needs Linux (memfd); pass background=False "
                "to write in this process"
            )
        self._size = ring_bytes(FRAME_BYTES if frame_bytes is None else frame_bytes)
        command_r, command_w = os.pipe()
        reply_r, reply_w = os.pipe()
        frames = os.memfd_create("cathlog-frames")
        try:
            try:
                fcntl.fcntl(command_w, fcntl.F_SETPIPE_SZ, PIPE_BYTES)
            except OSError:
                pass  # above /proc/sys/fs/pipe-max-size: a smaller pipe only waits more
            os.ftruncate(frames, self._size)
            self._frames = mmap.mmap(frames, self._size)
            fds = (command_r, reply_w, frames)
            self._process = subprocess.Popen(
                [sys.executable, "-c", _CHILD, *map(str, fds), str(self._size)],
                pass_fds=fds,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                start_new_session=True,
                env=_child_env(),
            )
        except OSError as err:
            for fd in (command_w, reply_r):
                os.close(fd)
            raise RecordingError(
                f"cannot start the recorder's writer process ({err}); pass background=False "
                "to write in this process"
            ) from err
        finally:
            for fd in (command_r, reply_w, frames):
                os.close(fd)
        self._commands = command_w
        self._replies = reply_r
        self._poll = select.poll()
        self._poll.register(reply_r, select.POLLIN)
        self._pending: list[tuple[str, tuple[Any, ...]]] = []  # commands not sent yet
        # the frame ring, in bytes written since the start: frames go at head (modulo its
        # size); those before tail are read
        self._head = self._tail = 0
        self._unread: deque[int] = deque()  # where each frame not read yet ends
        self._syncs = 0  # syncs not answered yet
        self._error: BaseException | None = None
        self._path = ""  # the file being written, for messages
        self._stopped = False

    @property
    def pid(self) -> int:
        return self._process.pid

    def submit(self, command: str, *args: Any) -> None:
        if self._error is not None:
            raise self._error
        if command == "open":
            self._path = args[0]
        self._pending.append((command, args))
        if len(self._pending) >= BATCH_COMMANDS:
            self._flush()

    def frame(self, log_time_ns: int, image: np.ndarray, key: bool = False) -> None:
        """Copy the frame into the ring and send its place (too large: the pixels); the
        process encodes it (``key``: a key frame, see :mod:`cathlog.record.frames`)."""
        n, size = image.nbytes, self._size
        if n > size:
            self._pending.append(("frame", (log_time_ns, image.shape, None, key)))
            self._flush(image)
            return
        at = self._head % size
        if at + n > size:  # a frame is never split: skip to the ring's start
            self._head += size - at
            at = 0
        self.check()  # reads what the process has answered: frames it has read
        while self._head + n - self._tail > size:  # the ring is full: wait for a read
            if not self._unread:  # every frame was read: all of the ring is free
                self._tail = self._head
                break
            self._receive()
            self.check()
        self._frames[at : at + n] = memoryview(image).cast("B")
        self._head += n
        self._unread.append(self._head)
        self.submit("frame", log_time_ns, image.shape, at, key)

    def check(self) -> None:
        """Raise the process's first error, if it has sent one (never blocks)."""
        while self._error is None and not self._stopped and self._poll.poll(0):
            self._receive()
        if self._error is not None:
            raise self._error

    def wait(self) -> None:
        """Block until the process has run every command so far; raise its first error."""
        self._sync()
        self._answered(0)

    def checkpoint(self) -> None:
        """Mark the commands so far; block until those before the previous mark have run.

        The end of an episode: the process is one episode behind at most, so the step does
        not wait for the last frame to be written, and a parent that dies loses nothing it
        handed over (the process reads the pipe to its end)."""
        self._sync()
        self._answered(1)

    def stop(self) -> None:
        """End the process once it has run every command (safe to call twice). A file still
        open (no ``finish``) is closed without a summary, as after a crash."""
        if self._stopped:
            return
        self._stopped = True
        try:
            _write_all(self._commands, _encode([*self._pending, ("stop", ())]))
        except OSError:
            pass  # already gone
        os.close(self._commands)
        self._process.wait()
        os.close(self._replies)
        self._frames.close()

    abort = stop

    # --- the pipes -------------------------------------------------------------------------
    def _sync(self) -> None:
        self._pending.append(("sync", ()))
        self._flush()
        self._syncs += 1

    def _answered(self, pending: int) -> None:
        """Read replies until at most ``pending`` syncs are unanswered; raise an error."""
        while self._syncs > pending and self._error is None:
            self._receive()
        self.check()

    def _flush(self, payload: np.ndarray | None = None) -> None:
        """Send the commands queued so far: one pickle, one write, one wake-up of the process
        (and ``payload`` raw after them)."""
        self.check()
        data, self._pending = _encode(self._pending), []
        try:
            _write_all(self._commands, data)
            if payload is not None:
                _write_all(self._commands, payload)
        except OSError as err:  # the process is gone (BrokenPipeError)
            self._error = self._died()
            raise self._error from err

    def _receive(self) -> None:
        """Read one reply (blocking): a frame read, a sync's answer, the process's error; or
        its end."""
        try:
            (n,) = _LENGTH.unpack(_read_fd(self._replies, _LENGTH.size))
            kind, error = pickle.loads(_read_fd(self._replies, n))
        except EOFError:
            self._error = self._error or self._died()
            return
        if kind == "read":
            self._tail = self._unread.popleft()
        elif kind == "ack":
            self._syncs -= 1
        elif self._error is None:
            self._error = error

    def _died(self) -> RecordingError:
        code = self._process.wait()
        return RecordingError(
            f"the writer process of recording {self._path} exited (code {code}) before the "
            f"recording was closed; run `cathlog recover {self._path}` to keep its complete "
            "episodes"
        )


def _portable(err: Exception) -> Exception:
    """``err`` as it can travel to the parent: with the process's traceback as a note."""
    if not isinstance(err, RecordingError):
        err.add_note("in the recorder's writer process:\n" + traceback.format_exc())
    try:
        pickle.loads(pickle.dumps(err))
    except Exception:
        return RecordingError(f"the recorder's writer process failed: {type(err).__name__}: {err}")
    return err


def serve(command_fd: int, reply_fd: int, frames_fd: int, frames_size: int) -> None:
    """The writer process: run commands from ``command_fd`` until ``stop`` or the pipe ends;
    answer on ``reply_fd``; read frames from the shared memory ``frames_fd``."""
    commands = FileCommands()
    failed = False
    frames = memoryview(mmap.mmap(frames_fd, frames_size, access=mmap.ACCESS_READ))
    os.close(frames_fd)
    with os.fdopen(command_fd, "rb") as stream:
        try:
            while True:
                (n,) = _LENGTH.unpack(_read_stream(stream, _LENGTH.size))
                for command, args in pickle.loads(_read_stream(stream, n)):
                    in_ring = command == "frame" and args[2] is not None
                    if command == "frame":
                        args = _frame_args(args, frames, stream)
                    if command == "sync":
                        _write_all(reply_fd, _encode(("ack", None)))
                    elif command == "stop":
                        return
                    elif not failed:
                        try:
                            getattr(commands, command)(*args)
                        except Exception as err:  # re-raised in the parent
                            failed = True
                            _write_all(reply_fd, _encode(("error", _portable(err))))
                    if in_ring:  # its place in the ring may be written again
                        _write_all(reply_fd, _encode(("read", None)))
        except (EOFError, BrokenPipeError):
            pass  # the parent is gone, and everything it sent has run
        finally:
            commands.abort()


def _frame_args(
    args: tuple[int, tuple[int, ...], int | None, bool], frames: memoryview, stream: IO[bytes]
) -> tuple[int, np.ndarray, bool]:
    """(log time, image, key) of a frame command: the pixels from shared memory (or the
    pipe)."""
    log_time_ns, shape, at, key = args
    size = math.prod(shape)
    pixels = frames[at : at + size] if at is not None else _read_stream(stream, size)
    return log_time_ns, np.frombuffer(pixels, np.uint8).reshape(shape), key
