"""The test's side of :mod:`cathlog.testpoint`: hold a process at a named point, know that it
got there, then release or interrupt it. No clock: the only timeout is a guard against a
process that dies (or hangs) before the point, and it fails the test loudly."""

from __future__ import annotations

import os
import threading
from pathlib import Path

from cathlog import testpoint


class Hold:
    """``Hold(tmp_path, "convert.episode-saved")``: ``env`` is the environment entry to give
    the process; :meth:`wait` returns once it has reached the point (:attr:`pid` is then the
    process that did); :meth:`release` lets it go on."""

    def __init__(self, folder: Path, name: str) -> None:
        self.name = name
        self.fifo = Path(folder) / f"testpoint-{name}"
        os.mkfifo(self.fifo)
        self.env = {testpoint.ENV: f"{name}={self.fifo}"}
        self._said: list[str] = []
        self.pid = 0
        self._listener = threading.Thread(target=self._listen, daemon=True)
        self._listener.start()

    def _listen(self) -> None:
        with open(self.fifo) as pipe:  # blocks until the process reaches the point
            self._said.append(pipe.read())

    def wait(self, guard_s: float = 600.0, alive=lambda: True) -> None:
        """Block until the process is at the point. ``alive()`` false (the process ended
        without getting there) or ``guard_s`` passing fails the test."""
        while self._listener.is_alive():
            self._listener.join(1.0)
            guard_s -= 1.0
            assert alive(), f"the process ended before it reached test point {self.name!r}"
            assert guard_s > 0, f"the process never reached test point {self.name!r}"
        said, pid = self._said[0].split()
        assert said == self.name, said
        self.pid = int(pid)

    def release(self) -> None:
        with open(self.fifo, "w"):  # the process's read returns: it goes on
            pass
