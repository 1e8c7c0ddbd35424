"""Named points where a test can hold a running process, so that a test waits for an event
the code signals instead of racing the clock.

Outside the tests this does nothing: :func:`reached` returns at once unless the environment
variable ``CATHLOG_TESTPOINT`` is ``NAME=FIFO`` for this very point. Then, the first time the
process reaches the point, it writes ``NAME PID`` into the named pipe ``FIFO`` (which blocks
until the test opens the pipe to read it: the test now knows which process is there) and opens
the pipe to read, which blocks until the test opens it to write and closes it (the release).
A test that wants to interrupt the process there sends its signal instead of releasing:
Python turns SIGINT in a blocking ``open`` into ``KeyboardInterrupt`` as anywhere else.
``tests/testpoints.py`` holds the test's side.
"""

from __future__ import annotations

import os

ENV = "CATHLOG_TESTPOINT"
_held: set[str] = set()  # each point holds the process once


def reached(name: str) -> None:
    """Signal that the process has got to point ``name``; hold it there if a test asks."""
    point, _, fifo = os.environ.get(ENV, "").partition("=")
    if point != name or name in _held:
        return
    _held.add(name)
    with open(fifo, "w") as pipe:  # blocks until the test listens
        pipe.write(f"{name} {os.getpid()}")
    with open(fifo) as pipe:  # blocks until the test releases
        pipe.read()
