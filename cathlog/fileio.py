"""Files, three helpers every package uses: a file's hash, a JSON file written whole or not at
all, and the recordings of a folder.

One rule for recovered recordings, everywhere a folder is read (``convert``, ``report``,
``view``, ``replay``, the readers): ``cathlog recover X.mcap`` writes ``X.recovered.mcap``
beside the cut-off file, and where both are in a folder the recovered file stands for the
original (which is kept, never modified, but not read twice). A file named by its path is
always read as named.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

RECOVERED_SUFFIX = ".recovered.mcap"  # what `cathlog recover X.mcap` writes: X.recovered.mcap


def sha256_file(path: str | os.PathLike[str], block: int = 1 << 20) -> str:
    """Hex SHA-256 of a file's bytes, read in blocks of ``block`` bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        while chunk := stream.read(block):
            digest.update(chunk)
    return digest.hexdigest()


def write_json_atomic(path: Path, data: Any) -> None:
    """``data`` as indented JSON at ``path``: written beside it, then renamed over it, so a
    reader (or a crash) sees the old file or the new one, never half of one."""
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text(json.dumps(data, indent=2, default=str) + "\n")
    os.replace(tmp, path)


def recovered_path(path: Path) -> Path:
    """``run.mcap`` -> ``run.recovered.mcap`` beside it."""
    return path.with_name(f"{path.stem}.recovered{path.suffix or '.mcap'}")


def recording_files(folder: Path, *, recursive: bool = False) -> list[Path]:
    """The ``.mcap`` files of ``folder`` (and its sub-folders with ``recursive``), sorted, with
    ``X.recovered.mcap`` in place of ``X.mcap`` where both are there (the module docstring)."""
    found = sorted(folder.rglob("*.mcap") if recursive else folder.glob("*.mcap"))
    recovered = {p for p in found if p.name.endswith(RECOVERED_SUFFIX)}
    return [p for p in found if p in recovered or recovered_path(p) not in recovered]
