"""Progress that reads well in a terminal and in a CI log.

On a terminal, :func:`progress` is a tqdm bar (carriage-return updates). When the stream is
not a terminal (a CI log, ``| tee``, a file), carriage returns would flood the log with one
line per update, so it prints a plain line at most every ``every_s`` seconds of wall time
(and always the last one)::

    train sac seed 0: 120/300 ep (40%) 14.2 s, ~21 s left | success=0.41 interventions=12

``CATHLOG_PROGRESS_EVERY_S`` (seconds, e.g. ``30`` for a quieter log, ``0`` for a line per
update) changes the interval for every verb. Wall-clock time is used only here, for the
display; nothing recorded ever reads it.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterable, Iterator
from typing import IO, Any

from cathlog.errors import ConfigError

PLAIN_EVERY_S = 5.0  # seconds between plain lines when the stream is not a terminal
ENV_EVERY_S = "CATHLOG_PROGRESS_EVERY_S"  # overrides PLAIN_EVERY_S


def plain_every_s() -> float:
    """Seconds between plain lines: ``$CATHLOG_PROGRESS_EVERY_S``, else ``PLAIN_EVERY_S``."""
    text = os.environ.get(ENV_EVERY_S, "").strip()
    if not text:
        return PLAIN_EVERY_S
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value >= 0:  # also NaN
        raise ConfigError(f"{ENV_EVERY_S} must be a number of seconds >= 0, got {text!r}")
    return value


def _is_terminal(stream: IO[str]) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class PlainProgress:
    """A tqdm-like progress that writes a plain line every ``every_s`` seconds."""

    def __init__(
        self,
        iterable: Iterable[Any] | None = None,
        *,
        total: int | None = None,
        desc: str = "",
        unit: str = "it",
        stream: IO[str] | None = None,
        every_s: float | None = None,
        disable: bool = False,
    ):
        self.iterable = iterable
        if total is None and iterable is not None and hasattr(iterable, "__len__"):
            total = len(iterable)  # type: ignore[arg-type]
        self.total, self.desc, self.unit = total, desc, unit
        self.stream = stream or sys.stderr
        self.every_s = plain_every_s() if every_s is None else every_s
        self.disable = disable
        self.n = 0
        self._postfix = ""
        self._start = time.monotonic()
        self._last_print = self._start
        self._printed: tuple[int, str] | None = None  # (n, postfix) of the last line
        self._closed = False

    def __iter__(self) -> Iterator[Any]:
        assert self.iterable is not None, "PlainProgress was built without an iterable"
        try:
            for item in self.iterable:
                yield item
                self.update(1)
        finally:
            self.close()

    def __enter__(self) -> PlainProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def set_postfix(self, ordered_dict: dict[str, Any] | None = None, **kwargs: Any) -> None:
        items = {**(ordered_dict or {}), **kwargs}
        self._postfix = " ".join(f"{k}={v}" for k, v in items.items())

    def set_description(self, desc: str) -> None:
        self.desc = desc

    def update(self, n: int = 1) -> None:
        self.n += n
        now = time.monotonic()
        if now - self._last_print >= self.every_s:
            self._print(now)

    def line(self, now: float | None = None) -> str:
        now = time.monotonic() if now is None else now
        elapsed = now - self._start
        head = f"{self.desc}: " if self.desc else ""
        if self.total:
            frac = self.n / self.total
            text = f"{head}{self.n}/{self.total} {self.unit} ({frac:.0%}) {elapsed:.1f} s"
            if 0 < self.n < self.total:
                text += f", ~{elapsed / self.n * (self.total - self.n):.0f} s left"
        else:
            text = f"{head}{self.n} {self.unit} {elapsed:.1f} s"
        return f"{text} | {self._postfix}" if self._postfix else text

    def _print(self, now: float) -> None:
        self._last_print = now
        if not (self.disable or self._closed):
            print(self.line(now), file=self.stream, flush=True)
            self._printed = (self.n, self._postfix)

    def close(self) -> None:
        """Print the last state once, unless just printed (safe to call twice)."""
        if not self._closed:
            if self._printed != (self.n, self._postfix):
                self._print(time.monotonic())
            self._closed = True

    def write(self, text: str) -> None:
        if not self.disable:
            print(text, file=self.stream, flush=True)


def progress[T](
    iterable: Iterable[T] | None = None,
    *,
    total: int | None = None,
    desc: str = "",
    unit: str = "it",
    disable: bool = False,
    stream: IO[str] | None = None,
    every_s: float | None = None,
) -> Any:
    """A tqdm bar on a terminal, else a :class:`PlainProgress` (same ``update``,
    ``set_postfix``, ``close``, iteration and context-manager use) that prints a line every
    ``every_s`` seconds (default: :func:`plain_every_s`)."""
    stream = stream or sys.stderr
    if _is_terminal(stream):
        from tqdm import tqdm

        return tqdm(iterable, total=total, desc=desc, unit=unit, disable=disable, file=stream)
    return PlainProgress(
        iterable, total=total, desc=desc, unit=unit, stream=stream, every_s=every_s, disable=disable
    )
