"""The replay flow: re-run a recording's episodes, or its perception or corrections, offline.

The library behind ``cathlog replay`` (:mod:`cathlog.commands.replay`): :func:`run` with a
:class:`ReplayConfig`. The modes themselves are :mod:`cathlog.replay.actions`,
:mod:`cathlog.replay.perception` and :mod:`cathlog.replay.correction`.

::

    cathlog replay REC.mcap --mode actions [--episode N ...] [--tolerance X]
    cathlog replay REC.mcap --mode perception [--segmenter threshold|CKPT.pt]
                                              [--perception-config FILE.json]
    cathlog replay REC.mcap --mode correction [--fuzzy-config FILE.json]

Each writes ``OUT/replay.mcap`` (``/replay/...`` topics beside copies of the inputs used, the
source's SHA-256 in its metadata; the source is never modified), a CSV of what it compared,
``OUT/replay-config.json``, and prints one line per episode and a summary. Exit status: 1
when ``actions`` or ``correction`` finds an episode that differs (beyond ``--tolerance``), so
either can gate a change in CI; ``perception`` measures and exits 0.
"""

from __future__ import annotations

import csv
import json
import math
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

from cathlog.errors import ConfigError
from cathlog.progress import progress
from cathlog.replay import correction as C
from cathlog.replay import load
from cathlog.replay import perception as P
from cathlog.replay.actions import replay_actions
from cathlog.replay.output import REPLAY_FILE, ReplayWriter

MODES = ("actions", "perception", "correction")
CONFIG_FILE = "replay-config.json"


@dataclass(frozen=True)
class ReplayConfig:
    recording: str  # the .mcap recording to replay (never modified)
    # actions: re-execute and compare step by step; perception: perceive the recorded frames
    # again; correction: feed the recorded errors to a fuzzy controller
    mode: Literal["actions", "perception", "correction"] = "actions"
    # the episodes to replay (numbered from 0); () = every complete one
    episodes: tuple[int, ...] = ()
    out: str = ""  # output folder; "" = recordings/replay-<recording's folder>-<mode>
    overwrite: bool = False  # replace an earlier replay in the folder
    # absolute tolerance for numbers; None = the mode's default: 0 (bit for bit) for actions
    # and perception, 1e-9 mm/deg for correction (the recorded e_trans is mm, the loop's cm)
    tolerance: float | None = None
    phantom: str = ""  # replace the recording's phantom attachment (NAME or PATH); "" = its own
    segmenter: str = ""  # perception: threshold | CKPT.pt; "" = the recording's
    perception_config: str = ""  # perception: JSON file of PerceptionConfig fields to override
    fuzzy_config: str = ""  # correction: JSON file of FuzzyConfig fields; "" = the recording's

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ConfigError(f"--mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if not self.recording:
            raise ConfigError("give the recording to replay: cathlog replay REC.mcap --mode ...")
        bad = [e for e in self.episodes if e < 0]
        if bad:
            raise ConfigError(f"--episode takes episode numbers >= 0, got {bad}")
        if self.tolerance is not None and not (
            math.isfinite(self.tolerance) and self.tolerance >= 0
        ):
            raise ConfigError(f"--tolerance must be a finite number >= 0, got {self.tolerance}")
        only = {
            "--segmenter": (self.segmenter, "perception"),
            "--perception-config": (self.perception_config, "perception"),
            "--fuzzy-config": (self.fuzzy_config, "correction"),
        }
        for flag, (value, mode) in only.items():
            if value and self.mode != mode:
                raise ConfigError(f"{flag} applies to --mode {mode} only (this is {self.mode})")
        if self.segmenter and not (
            self.segmenter == "threshold" or self.segmenter.endswith((".pt", ".pth"))
        ):
            raise ConfigError(
                f"--segmenter must be 'threshold' or a U-Net checkpoint .pt (made by "
                f"`cathlog vision train`), got {self.segmenter!r}"
            )
        for flag, value in (
            ("--perception-config", self.perception_config),
            ("--fuzzy-config", self.fuzzy_config),
        ):
            if value and not Path(value).is_file():
                raise ConfigError(f"{flag} {value}: no such file (a JSON object of config fields)")

    @property
    def out_dir(self) -> Path:
        rec = Path(self.recording)
        name = rec.parent.name if rec.stem == "run" and rec.parent.name else rec.stem
        return Path(self.out or f"recordings/replay-{name}-{self.mode}")

    @property
    def effective_tolerance(self) -> float:
        if self.tolerance is not None:
            return self.tolerance
        return C.DEFAULT_TOLERANCE if self.mode == "correction" else 0.0


def _read_json_object(flag: str, path: str) -> dict[str, Any]:
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, ValueError) as err:
        raise ConfigError(f"{flag} {path}: cannot read it as JSON ({err})") from err
    if not isinstance(doc, dict):
        raise ConfigError(f"{flag} {path}: expected a JSON object of config fields")
    return doc


def _say(bar: Any, line: str) -> None:
    """A line on stdout that does not break a tqdm bar on the terminal."""
    write = getattr(type(bar), "write", None)
    if write is not None and type(bar).__module__.startswith("tqdm"):
        write(line, file=sys.stdout)
    else:
        print(line, flush=True)


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    if not rows:
        path.write_text("")
        return
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def run(
    config: ReplayConfig, show_progress: bool = True, echo: bool = True
) -> tuple[int, dict[str, Any]]:
    """Replay as ``config`` says; returns (exit status, numbers of the summary). ``echo``:
    print a line per episode (and perception's table)."""
    source = load.open_source(config.recording)
    episodes = load.select_episodes(source, config.episodes)
    out = config.out_dir
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"--out {out}: cannot create the folder ({err.strerror or err})") from err
    tolerance = config.effective_tolerance
    saved = {**asdict(config), "tolerance": tolerance, "source_sha256": source.sha256}
    writer = ReplayWriter(
        out / REPLAY_FILE,
        source,
        mode=config.mode,
        config=saved,
        episodes=episodes,
        overwrite=config.overwrite,
        copies_frames=config.mode == "perception",
    )
    bar = progress(
        total=len(episodes), desc=f"replay {config.mode}", unit="ep", disable=not show_progress
    )

    def done(result: Any) -> None:
        if echo:
            _say(bar, result.line())
        bar.update(1)

    start = time.perf_counter()
    with writer:
        try:
            status, numbers = _MODES[config.mode](config, source, episodes, writer, done, out)
            if echo and "table" in numbers:
                print(numbers["table"])
            if echo and numbers.get("note"):
                print(numbers["note"])
        finally:
            bar.close()
    wall = time.perf_counter() - start
    (out / CONFIG_FILE).write_text(json.dumps(saved, indent=2, default=str) + "\n")
    numbers.update(path=str(out / REPLAY_FILE), wall_s=wall, episodes=len(episodes))
    return status, numbers


def _actions(config, source, episodes, writer, done, out: Path):
    results = replay_actions(
        source,
        episodes,
        tolerance=config.effective_tolerance,
        writer=writer,
        phantom=config.phantom or None,
        on_episode=done,
    )
    rows = []
    for r in results:
        res = r.result()
        rows.append(
            {
                "episode": r.episode,
                "seed": r.seed,
                "verdict": r.verdict,
                "first_step": res.first_step,
                "first_field": res.first_field,
                "recorded": res.recorded,
                "replayed": res.replayed,
                "difference": res.difference,
                "compared": res.compared,
                "differing": res.differing,
                "steps": r.steps,
                "moves": r.moves,
            }
        )
    _write_csv(out / "actions.csv", rows)
    counts = {v: sum(r.verdict == v for r in results) for v in ("identical", "within_tolerance")}
    differ = len(results) - sum(counts.values())
    steps = sum(r.recorded_steps for r in results)
    return int(differ > 0), {
        "identical": counts["identical"],
        "within_tolerance": counts["within_tolerance"],
        "differ": differ,
        "steps": steps,
        "replay_wall_s": sum(r.wall_s for r in results),
    }


def _perception(config, source, episodes, writer, done, out: Path):
    overrides = None
    if config.perception_config:
        overrides = _read_json_object("--perception-config", config.perception_config)
    pconfig = P.resolve_config(source, config.segmenter or None, overrides)
    results = P.replay_perception(
        source,
        episodes,
        config=pconfig,
        tolerance=config.effective_tolerance,
        writer=writer,
        phantom=config.phantom or None,
        on_episode=done,
    )
    rows = P.table(results)
    _write_csv(out / "perception.csv", rows)
    frames = [asdict(d) for r in results for d in r.diffs]
    _write_csv(out / "perception-frames.csv", frames)
    recorded = source.config.get("env", {}).get("perception", {}).get("segmenter", "?")
    title = f"perception replay: segmenter {pconfig.segmenter} on frames recorded with {recorded}"
    P.figure(results, out / "perception.png", title)
    overall = rows[-1]
    encoding = load.frame_schema(source)
    note = ""
    if encoding and encoding != "foxglove.RawImage":
        # a lossy encoding gives other pixels than the live perception saw: say so
        note = (
            f"note: the frames are {encoding}; if their encoding is lossy, the replay "
            "perceives other pixels than the live run did and differs from it by that"
        )
    return 0, {
        "note": note,
        "table": P.format_table(rows),
        "frames": int(overall["frames"]),
        "identical": int(overall["identical"]),
        "failures": int(overall["failures"]),
        "steps": sum(r.steps for r in results),
        "replay_wall_s": sum(r.wall_s for r in results),
    }


def _correction(config, source, episodes, writer, done, out: Path):
    base = C.recorded_fuzzy_config(source)
    fuzzy = C.fuzzy_config_file(config.fuzzy_config, base) if config.fuzzy_config else base
    results = C.replay_correction(
        source,
        episodes,
        config=fuzzy,
        tolerance=config.effective_tolerance,
        writer=writer,
        on_episode=done,
    )
    rows = [asdict(d) for r in results for d in r.diffs]
    _write_csv(out / "correction.csv", rows)
    differ = sum(d["differs"] for d in rows)
    return int(differ > 0), {
        "iterations": len(rows),
        "differing": differ,
        "episodes_differing": sum(r.stats()["differing"] > 0 for r in results),
        "steps": sum(r.steps for r in results),
        "replay_wall_s": sum(r.wall_s for r in results),
    }


_MODES = {"actions": _actions, "perception": _perception, "correction": _correction}
