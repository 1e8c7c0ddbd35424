"""The one place cathlog reads files it did not write in this process: untrusted input.

Researchers share checkpoints, phantom files, recordings and study folders; any of them may
be damaged or crafted. Every loader of such a file reads it through here:

- :func:`read_bytes` opens regular files only (never a device, a FIFO or a socket: the file
  is opened non-blocking and checked with ``fstat`` before a byte is read) and reads at most
  the limit plus one byte, so ``/dev/zero`` or a 200 MB phantom cost nothing;
- :func:`loads` checks the nesting depth of JSON text before ``json`` parses it (a bracket
  count over the text with its strings removed, in C via ``re`` and numpy), so deep nesting
  is a clear error, not a ``RecursionError``;
- :class:`Limits` holds every bound as one frozen config; a user raises one on purpose with
  ``--limit NAME=VALUE`` on any verb (``cathlog replay --limit phantom_bytes=50e6 ...``).

Every violation is one :class:`~cathlog.errors.CathlogError` of the loader's own kind
(:class:`~cathlog.errors.PhantomError`, :class:`~cathlog.errors.CheckpointError`, ...) that
names the file, the field, the limit and the flag that raises it; the CLI prints it and
exits 2. :func:`printable` escapes control characters (ANSI escapes, U+202E) in names that
came from a file before they reach a terminal.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import stat
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cathlog.errors import CathlogError, ConfigError

LIMIT_FLAG = "--limit"


@dataclass(frozen=True)
class Limits:
    """Bounds on what an untrusted file may ask of cathlog; each one raisable with
    ``--limit NAME=VALUE``. Defaults admit every file cathlog writes with room to spare."""

    # --- files -------------------------------------------------------------------------------
    phantom_bytes: int = 4_000_000  # a phantom file or attachment (a 2,000-vessel chain: 0.2 MB)
    json_bytes: int = 16_000_000  # other JSON: recording config, checkpoint members, markers
    json_depth: int = 64  # nesting of [ and { in any JSON (cathlog's files: under 10)
    checkpoint_bytes: int = 2_000_000_000  # a checkpoint .zip on disk
    checkpoint_unpacked_bytes: int = 4_000_000_000  # its members, uncompressed, together
    # --- phantom geometry --------------------------------------------------------------------
    vessels: int = 10_000  # vessels in one phantom
    points: int = 10_000  # centerline points of one vessel
    phantom_points: int = 200_000  # centerline points of all vessels together
    centerline_mm: float = 20_000.0  # all centerlines together (mm); tables cost 56 B per 0.25 mm
    camera_px: int = 4096  # camera width and height (px), each
    mm_per_px_min: float = 1e-3  # camera scale (mm/px), smallest
    mm_per_px_max: float = 10.0  # camera scale (mm/px), largest
    radius_min_mm: float = 1e-3  # vessel radius (mm), smallest
    radius_max_mm: float = 100.0  # vessel radius (mm), largest
    view_margin: float = 2.0  # coordinates within the camera's view widened by this many views
    # on each side (x, y; z within the same span as the larger side)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, int | float) and not isinstance(value, bool)):
                raise ConfigError(f"{LIMIT_FLAG} {f.name}: expected a number, got {value!r}")
            if not (value > 0 and np.isfinite(value)):
                raise ConfigError(f"{LIMIT_FLAG} {f.name}: expected a positive number, got {value}")
        if self.mm_per_px_min > self.mm_per_px_max or self.radius_min_mm > self.radius_max_mm:
            raise ConfigError(f"{LIMIT_FLAG}: a *_min limit is above its *_max")

    def with_flags(self, items: list[str] | tuple[str, ...]) -> Limits:
        """These limits with ``NAME=VALUE`` items (``--limit`` flags) applied."""
        fields = {f.name: f for f in dataclasses.fields(self)}
        changes: dict[str, Any] = {}
        for item in items:
            name, sep, text = str(item).partition("=")
            name = name.strip().replace("-", "_")
            if not sep or name not in fields:
                raise ConfigError(
                    f"{LIMIT_FLAG} {item!r}: expected NAME=VALUE with NAME one of "
                    f"{', '.join(fields)}"
                )
            try:
                number = float(text)
            except ValueError:
                raise ConfigError(f"{LIMIT_FLAG} {name}={text!r}: expected a number") from None
            is_int = isinstance(getattr(self, name), int)
            if is_int and not number.is_integer():
                raise ConfigError(f"{LIMIT_FLAG} {name}={text}: expected a whole number")
            changes[name] = int(number) if is_int else number
        return dataclasses.replace(self, **changes)


_current = Limits()


def limits() -> Limits:
    """The limits in force (the defaults unless ``--limit`` or :func:`using` raised one)."""
    return _current


def set_limits(new: Limits) -> None:
    """Put ``new`` in force for this process (the CLI does, from ``--limit``)."""
    global _current
    _current = new


@contextlib.contextmanager
def using(new: Limits) -> Iterator[Limits]:
    """``new`` in force inside the block (tests, and API users raising one limit)."""
    old = limits()
    set_limits(new)
    try:
        yield new
    finally:
        set_limits(old)


def add_limit_argument(parser) -> None:
    """``--limit NAME=VALUE`` (repeatable) on a verb's argparse parser: every verb reads some
    untrusted file, so the CLI adds it to each (the names: the fields of :class:`Limits`)."""
    defaults = Limits()
    names = ", ".join(f"{f.name}={getattr(defaults, f.name):g}" for f in dataclasses.fields(Limits))
    parser.add_argument(
        LIMIT_FLAG,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="raise a limit on untrusted input files for this command (repeatable; "
        f"docs/reliability.md); the limits: {names} (default: none raised)",
    )


def raise_hint(name: str) -> str:
    """How a user raises limit ``name`` on purpose."""
    return f"if you trust this file, raise the limit with {LIMIT_FLAG} {name}=VALUE"


def over_limit(
    error: type[CathlogError], origin: object, field: str, found: str, name: str
) -> CathlogError:
    """The error for ``field`` of ``origin`` beyond limit ``name``: names all four and the flag
    (a ``*_min`` limit is "below", and is lowered to admit more)."""
    value = getattr(limits(), name)
    shown = f"{value:g}" if isinstance(value, float) else str(value)
    if "_min" in name:
        hint = f"if you trust this file, lower the limit with {LIMIT_FLAG} {name}=VALUE"
        return error(f"{origin}: {field}: {found} is below the limit {name} = {shown}; {hint}")
    return error(
        f"{origin}: {field}: {found} exceeds the limit {name} = {shown}; {raise_hint(name)}"
    )


# --- files ---------------------------------------------------------------------------------
def read_bytes(
    path: str | os.PathLike[str],
    *,
    limit: str,
    error: type[CathlogError],
    what: str = "file",
) -> bytes:
    """The bytes of a regular file of at most ``limits().<limit>`` bytes, else ``error``.

    The file is opened non-blocking (a FIFO without a writer does not hang the open) and
    checked with ``fstat`` on the open descriptor (no race with a swapped path): a device, a
    FIFO or a socket is refused before a byte is read, and at most limit + 1 bytes are read
    (a file that grows while read is caught too)."""
    cap = int(getattr(limits(), limit))
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as err:
        raise error(f"{what} {path}: cannot open it ({err.strerror or err})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise error(
                f"{what} {path}: not a regular file ({_kind(st.st_mode)}); cathlog reads "
                "only regular files: give the path of a file"
            )
        if st.st_size > cap:
            raise over_limit(error, f"{what} {path}", "size", f"{st.st_size} bytes", limit)
        with os.fdopen(os.dup(fd), "rb") as stream:
            data = stream.read(cap + 1)
    except OSError as err:
        raise error(f"{what} {path}: cannot read it ({err.strerror or err})") from None
    finally:
        os.close(fd)
    if len(data) > cap:
        raise over_limit(error, f"{what} {path}", "size", f"more than {cap} bytes", limit)
    return data


def _kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a plain file"


def check_regular(path: str | os.PathLike[str], *, error: type[CathlogError], what: str) -> None:
    """``error`` unless ``path`` is a regular file (for readers that open the file themselves,
    such as the MCAP reader; the size is theirs to bound)."""
    try:
        st = os.stat(path)
    except OSError as err:
        raise error(f"cannot open {what} {path}: {err.strerror or err}") from None
    if not stat.S_ISREG(st.st_mode):
        raise error(
            f"{what} {path}: not a regular file ({_kind(st.st_mode)}); cathlog reads only "
            "regular files: give the path of a file"
        )


def check_size(
    data: bytes | str, origin: object, *, limit: str, error: type[CathlogError], field="size"
) -> None:
    """``error`` when text or bytes already in memory (an attachment, a zip member) are over
    ``limits().<limit>`` bytes."""
    n = len(data.encode() if isinstance(data, str) else data)
    if n > getattr(limits(), limit):
        raise over_limit(error, origin, field, f"{n} bytes", limit)


class ClampedReads:
    """A binary file whose ``read(n)`` never asks for more than the bytes left in it.

    Readers of length-prefixed formats (the mcap library) call ``read(length)`` with a length
    read from the file; Python's buffered ``read(n)`` allocates ``n`` bytes before reading, so
    one damaged length allocates gigabytes. Clamping ``n`` to the file's size bounds memory by
    the file. Everything else is the wrapped file's."""

    def __init__(self, stream: Any):
        self._stream = stream
        self._size = os.fstat(stream.fileno()).st_size

    def read(self, n: int | None = -1) -> bytes:
        if n is None or n < 0:
            return self._stream.read()
        return self._stream.read(min(n, max(0, self._size - self._stream.tell())))

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


# --- JSON ----------------------------------------------------------------------------------
_BRACKET = np.zeros(256, np.int8)
_BRACKET[[ord("["), ord("{")]] = 1
_BRACKET[[ord("]"), ord("}")]] = -1
_QUOTE, _BACKSLASH = ord('"'), ord("\\")


def json_depth(data: bytes | str) -> int:
    """The deepest nesting of ``[`` and ``{`` in JSON text (brackets inside strings do not
    count). Linear and vectorised: the brackets and the unescaped quotes are found with
    numpy, and a bracket after an odd number of quotes is inside a string."""
    raw = data.encode("utf-8", "surrogatepass") if isinstance(data, str) else data
    b = np.frombuffer(raw, np.uint8)
    steps = _BRACKET[b]
    at = np.flatnonzero(steps)
    if not len(at):
        return 0
    quotes = np.flatnonzero(b == _QUOTE)
    if len(quotes) and _BACKSLASH in raw:
        quotes = quotes[~_escaped(b, quotes)]
    outside = np.searchsorted(quotes, at) % 2 == 0
    return int(np.cumsum(steps[at[outside]], dtype=np.int64).max(initial=0))


def _escaped(b: np.ndarray, quotes: np.ndarray) -> np.ndarray:
    """Which quotes follow an odd number of backslashes: the run of backslashes before each
    is its distance to the last other byte before it (a running maximum, vectorised)."""
    index = np.arange(len(b), dtype=np.int64)
    last_other = np.maximum.accumulate(np.where(b != _BACKSLASH, index, -1))
    before = np.maximum(quotes - 1, 0)
    run = np.where(quotes > 0, before - last_other[before], 0)
    return run % 2 == 1


def loads(
    data: bytes | str,
    origin: object,
    *,
    error: type[CathlogError],
    limit: str = "json_bytes",
) -> Any:
    """JSON text of an untrusted file, parsed after its size and depth were checked; any
    failure is one ``error`` naming ``origin`` (never a ``RecursionError`` or a traceback)."""
    check_size(data, origin, limit=limit, error=error)
    depth = json_depth(data)
    if depth > limits().json_depth:
        raise over_limit(error, origin, "JSON nesting", f"depth {depth}", "json_depth")
    try:
        return json.loads(data)
    except json.JSONDecodeError as err:
        raise error(
            f"{origin}: not valid JSON at line {err.lineno}, column {err.colno}: {err.msg}"
        ) from None
    except (ValueError, RecursionError, UnicodeDecodeError) as err:
        # ValueError: an integer of more than 4300 digits; RecursionError: a stack smaller
        # than the depth limit allows
        raise error(f"{origin}: not readable JSON ({printable(str(err), 120)})") from None


def read_json(
    path: str | os.PathLike[str],
    *,
    error: type[CathlogError],
    limit: str = "json_bytes",
    what: str = "file",
) -> Any:
    """The JSON document of an untrusted file: :func:`read_bytes` then :func:`loads`."""
    return loads(
        read_bytes(path, limit=limit, error=error, what=what), path, error=error, limit=limit
    )


def read_json_object(
    path: str | os.PathLike[str], *, error: type[CathlogError], what: str = "file"
) -> dict[str, Any]:
    """:func:`read_json`, which must be a JSON object."""
    doc = read_json(path, error=error, what=what)
    if not isinstance(doc, dict):
        raise error(f"{what} {path}: expected a JSON object, found {type(doc).__name__}")
    return doc


class _Refused(CathlogError):
    """A study marker or summary that cannot be trusted (read by :func:`trusted_marker`)."""


def trusted_marker(path: Path) -> dict[str, Any] | None:
    """A study's marker or summary JSON object, or None when it is missing, not a regular
    file, too large, too deep, corrupt or not an object: such a file proves nothing, so what it
    would mark is redone."""
    try:
        return read_json_object(path, error=_Refused, what="marker")
    except _Refused:
        return None


# --- printing ------------------------------------------------------------------------------
def printable(text: object, max_chars: int = 200, *, newlines: bool = False) -> str:
    """``text`` safe to print on a terminal: control and format characters (ANSI escapes,
    U+202E right-to-left override, newlines unless ``newlines``) written as ``\\x1b`` /
    ``\\u202e``; cut to ``max_chars`` with ``...``."""
    s = str(text)
    cut = len(s) > max_chars
    s = s[:max_chars]
    if not s.isprintable():
        keep = "\n" if newlines else ""
        s = "".join(c if c.isprintable() or c in keep else _escape(c) for c in s)
    return s + ("..." if cut else "")


def _escape(c: str) -> str:
    n = ord(c)
    return f"\\x{n:02x}" if n < 0x100 else (f"\\u{n:04x}" if n < 0x10000 else f"\\U{n:08x}")
