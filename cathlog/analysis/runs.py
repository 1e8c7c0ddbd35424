"""Runs from recordings: which files make one run, what the run is, and its episodes.

Everything here reads MCAP recordings through :mod:`cathlog.record.reader`, so a study can be
analysed by anyone who has the files. A *run* is one recording: a single ``.mcap`` file, or
the ``run-NNNNN.mcap`` files of one split run in one folder (``--episodes-per-file``). The
arguments of :func:`load_runs` may be files, run folders or study folders (searched
recursively); each file is hashed (SHA-256) so a report names exactly what it was made from.

What a run is comes from its ``run`` metadata record (``schema.META_RUN``: kind, algorithm,
policy, phantom, seed, train_phantom, run_id). Recordings written before that record existed
fall back to their config's policy and the ``cathlog`` record's seed.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cathlog import untrusted
from cathlog.errors import RecordingError
from cathlog.fileio import recording_files, sha256_file
from cathlog.record import reader
from cathlog.record import schema as s

SPLIT_FILE = re.compile(r"run-\d{5}\.mcap$")
LEARNING_KINDS = ("train", "record", "demo")  # Table I; "eval" gets its own table
# `cathlog replay` files copy their source's episode summaries beside the /replay topics:
# counting them would count the source's episodes twice, so the analysis leaves them out
SKIPPED_KINDS = ("replay",)
# px geometry of recordings that do not carry px errors (written before BifurcationError.kind):
# the paper's calibration and the default catheter's largest bend offset
DEFAULT_MM_PER_PX = 0.1163
DEFAULT_D_MAX_MM = 12.0 * (1 - np.cos(np.radians(35.0))) / np.radians(35.0)


@dataclass(frozen=True)
class RunFile:
    """One input file: its path, size (bytes) and SHA-256."""

    path: Path
    bytes: int
    sha256: str


@dataclass
class Run:
    """One recorded run: what it is, its files, one row per episode and per bifurcation error.

    ``episodes`` columns: episode, length (steps), episode_return, success, sim_time_s (s),
    failure, interventions, corrections, seed, file. ``errors`` columns: episode, kind,
    bifurcation, e_trans_px, e_rot_px, e_trans_mm, e_rot_deg (magnitudes), entered, daughter,
    intended, source, step.
    """

    label: str  # unique within a study: run_id, else the path
    kind: str
    algorithm: str
    policy: str
    phantom: str
    seed: str
    train_phantom: str
    files: tuple[RunFile, ...]
    episodes: pd.DataFrame
    errors: pd.DataFrame
    config: dict[str, Any]

    @property
    def is_eval(self) -> bool:
        return self.kind == "eval"


def find_recordings(paths: Iterable[str | os.PathLike[str]]) -> list[list[Path]]:
    """The runs named by ``paths``: each a list of files (one, or a split run's parts).

    A folder is searched recursively; in each folder the ``run-NNNNN.mcap`` files form one
    run and every other ``.mcap`` file is a run of its own; ``X.recovered.mcap`` stands for
    ``X.mcap`` where both are there (:func:`cathlog.fileio.recording_files`)."""
    items = [Path(p) for p in paths]
    if not items:
        raise RecordingError("no recording given; pass .mcap files or folders of them")
    files: list[Path] = []
    for item in items:
        if item.is_dir():
            found = recording_files(item, recursive=True)
            if not found:
                partial = sorted(item.rglob("*.partial"))
                hint = (
                    f"; it holds {partial[0].name}, a recording cut off while it was being "
                    f"written: `cathlog recover {partial[0]}` rewrites its complete episodes"
                    if partial
                    else ""
                )
                raise RecordingError(
                    f"folder {item} holds no .mcap recording; pass the run folders that "
                    "`cathlog record` or `cathlog train` wrote (or the .mcap files themselves)"
                    + hint
                )
            files.extend(found)
        elif item.exists():
            files.append(item)
        else:
            raise RecordingError(f"recording {item} does not exist; check the path")
    runs: dict[tuple[Path, str], list[Path]] = {}
    for f in dict.fromkeys(p.resolve() for p in files):
        key = (f.parent, "split") if SPLIT_FILE.search(f.name) else (f.parent, f.name)
        runs.setdefault(key, []).append(f)
    return [sorted(group) for group in runs.values()]


def _run_record(info: reader.RecordingInfo) -> dict[str, str]:
    run = dict(info.metadata.get(s.META_RUN, {}))
    if not run:  # recorded before the run record: what the config and metadata say
        record = info.config.get("record", {})
        policy = str(record.get("policy", info.config.get("policy", "")))
        run = {
            s.KEY_RUN_KIND: "record",
            s.KEY_RUN_ALGORITHM: Path(policy).stem if policy.endswith(".zip") else policy,
            s.KEY_RUN_POLICY: policy,
            s.KEY_RUN_PHANTOM: str(record.get("phantom", "")),
            s.KEY_RUN_SEED: info.metadata.get(s.META_RECORDING, {}).get(s.KEY_SEED, ""),
        }
    meta = info.metadata.get(s.META_RECORDING, {})
    run.setdefault(s.KEY_RUN_PHANTOM, "")
    if not run[s.KEY_RUN_PHANTOM]:
        run[s.KEY_RUN_PHANTOM] = meta.get(s.KEY_PHANTOM_NAME, "")
    return run


def _px_scale(info: reader.RecordingInfo) -> tuple[float, float]:
    """(mm per px, D_max px) of a recording, from its config and phantom (else the defaults)."""
    env = info.config.get("env", {})
    mm_per_px = DEFAULT_MM_PER_PX
    name = info.metadata.get(s.META_RECORDING, {}).get(s.KEY_PHANTOM_FILE, "")
    if name and name in info.attachments:
        try:
            raw = reader.read_attachment(info.path, name)  # untrusted: size and depth bounded
            doc = untrusted.loads(raw, name, error=RecordingError, limit="phantom_bytes")
            mm_per_px = float(doc["camera"]["mm_per_px"])
            width = env.get("camera", {}).get("width_px")
            if width:
                mm_per_px *= float(doc["camera"]["width_px"]) / float(width)
        except (RecordingError, ValueError, KeyError, TypeError):
            pass
    catheter = env.get("catheter", {})
    length = float(catheter.get("bend_length_mm", 12.0))
    phi = np.radians(float(catheter.get("bend_angle_deg", 35.0)))
    d_max_mm = length * (1 - np.cos(phi)) / phi if phi > 0 else DEFAULT_D_MAX_MM
    return mm_per_px, d_max_mm / mm_per_px


ERROR_COLUMNS = (
    "episode",
    "kind",
    "bifurcation",
    "e_trans_px",
    "e_rot_px",
    "e_trans_mm",
    "e_rot_deg",
    "entered",
    "daughter",
    "intended",
    "source",
    "step",
)


def _errors(episodes: pd.DataFrame, mm_per_px: float, d_max_px: float) -> pd.DataFrame:
    """One row per recorded bifurcation error, magnitudes in px, mm and deg.

    Errors without ``kind`` (recorded before it) are corrections' final errors without px
    values: their px follow from mm (the camera's scale) and deg (the paper's E <-> e map,
    90 deg over D_max)."""
    rows = []
    for episode, errors in zip(episodes["episode"], episodes["bifurcation_errors"], strict=True):
        for e in errors:
            kind = e.get("kind") or s.ERROR_CORRECTION
            trans_px, rot_px = abs(e.get("e_trans_px", 0.0)), abs(e.get("e_rot_px", 0.0))
            if not e.get("kind"):
                trans_px = abs(e["e_trans_mm"]) / mm_per_px
                rot_px = abs(e["e_rot_deg"]) * d_max_px / 90.0
            rows.append(
                {
                    "episode": int(episode),
                    "kind": kind,
                    "bifurcation": e["bifurcation"],
                    "e_trans_px": trans_px,
                    "e_rot_px": rot_px,
                    "e_trans_mm": abs(e["e_trans_mm"]),
                    "e_rot_deg": abs(e["e_rot_deg"]),
                    "entered": e.get("entered", ""),
                    "daughter": e.get("daughter", ""),
                    "intended": bool(e.get("intended", False)),
                    "source": e.get("source", ""),
                    "step": int(e.get("step", 0)),
                }
            )
    return pd.DataFrame(rows, columns=list(ERROR_COLUMNS))


EPISODE_COLUMNS = (
    "episode",
    "length",
    "episode_return",
    "success",
    "sim_time_s",
    "failure",
    "interventions",
    "corrections",
    "seed",
    "file",
)


def load_run(files: list[Path]) -> Run:
    """One run from its files (checked: cathlog recordings, complete, one run record)."""
    infos = [reader.read_info(f) for f in files]
    runs = [_run_record(i) for i in infos]
    if any(r != runs[0] for r in runs[1:]):
        raise RecordingError(
            f"files {files[0]} and the others in {files[0].parent} belong to different runs "
            "(their run metadata differ); keep each run's run-NNNNN.mcap files in a folder "
            "of their own"
        )
    run = runs[0]
    episodes = reader.read_episodes(files)
    if episodes.empty:
        raise RecordingError(
            f"recording {files[0]} holds no complete episode; if the run was cut off, "
            f"`cathlog recover {files[0]}` keeps the episodes it finished"
        )
    mm_per_px, d_max_px = _px_scale(infos[0])
    errors = _errors(episodes, mm_per_px, d_max_px)
    label = run.get(s.KEY_RUN_ID) or str(files[0] if len(files) == 1 else files[0].parent)
    return Run(
        label=label,
        kind=run.get(s.KEY_RUN_KIND, "record"),
        algorithm=run.get(s.KEY_RUN_ALGORITHM) or run.get(s.KEY_RUN_POLICY) or "unknown",
        policy=run.get(s.KEY_RUN_POLICY, ""),
        phantom=run.get(s.KEY_RUN_PHANTOM) or "unknown",
        seed=run.get(s.KEY_RUN_SEED, ""),
        train_phantom=run.get(s.KEY_RUN_TRAIN_PHANTOM, ""),
        files=tuple(RunFile(f, f.stat().st_size, sha256_file(f)) for f in files),
        episodes=episodes[[c for c in EPISODE_COLUMNS if c in episodes.columns]].copy(),
        errors=errors,
        config=infos[0].config,
    )


def load_runs(paths: Iterable[str | os.PathLike[str]]) -> list[Run]:
    """Every run named by ``paths`` (files, run folders or study folders), in path order.

    A truncated file, a file that is not a cathlog recording, or a folder without recordings
    gets one :class:`~cathlog.errors.RecordingError` naming it (with ``cathlog recover``
    suggested where it helps)."""
    found = [load_run(files) for files in find_recordings(paths)]
    runs = [run for run in found if run.kind not in SKIPPED_KINDS]
    if found and not runs:
        raise RecordingError(
            f"{found[0].files[0].path} and the other inputs are `cathlog replay` outputs, which "
            "copy their source's episodes; pass the source recordings instead"
        )
    seen: dict[str, int] = {}
    for run in runs:  # labels must tell runs apart in tables and figures
        seen[run.label] = seen.get(run.label, 0) + 1
    for run in runs:
        if seen[run.label] > 1:
            run.label = f"{run.label} ({run.files[0].path})"
    return runs
