"""MCAP recordings -> one LeRobot v3 dataset, written by LeRobot's own ``LeRobotDataset``.

::

    convert(ConvertConfig(sources=("recordings/expert",), out="datasets/expert"))

One recorded episode becomes one LeRobot episode and one env step one frame (features:
:mod:`cathlog.datasets.features`). ``fps`` is the control rate: LeRobot needs a constant
rate, while a cathlog step lasts as long as its rotation, translation and decision take in
simulated time (seconds, varying), so the dataset's clock counts decisions: by default
``fps = 1`` and a frame's ``timestamp`` is its index in the episode, so ``delta_timestamps``
of ``[-1, 0]`` mean the previous and the current step. The simulated time of each state is
kept in ``complementary_info.sim_time_s``.

Selection (``select``): ``all`` every complete episode; ``success`` the successful ones;
``expert`` the episodes in which the expert or the fuzzy loop acted (a step whose source is
expert or fuzzy), whole, so that the policy steps around a correction stay as context;
``interventions`` only the correction transitions (``is_intervention``), each episode's as a
short LeRobot episode (``complementary_info.recorded_step`` says which step each was; ``s'``
is exact because it is stored).

Safety. The dataset is built in a hidden folder beside ``out`` (``.NAME.partial-PID``) and
moved into place after ``finalize()``: a conversion that fails or is interrupted leaves
nothing at ``out`` (a SIGKILL leaves the hidden folder, which the next conversion to the
same ``out`` removes). An existing ``out`` is replaced only with ``overwrite`` and only if
everything in it is what a conversion wrote: the files ``meta/cathlog.json`` lists (every
dataset cathlog writes lists its own files there), or, for a dataset without that list, files
of LeRobot's exact layout beside a LeRobot ``meta/info.json``. Any other file (a user's notes,
a recording) makes ``--overwrite`` refuse, listing them; nothing is deleted.

Provenance. ``meta/cathlog.json`` (LeRobot's ``info.json`` drops keys it does not know when
it is rewritten) holds the convert config, per source file its name, SHA-256, size,
cathlog version, git commit, ``run`` record, config and recovery, per dataset episode the
source and recorded episode it came from, and the counts the loader checks
(:func:`cathlog.datasets.load.dataset_info`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cathlog import constants as K
from cathlog import testpoint, untrusted
from cathlog.datasets import features as F
from cathlog.datasets.recordings import (
    EXPERT_SOURCES,
    Episode,
    EpisodeFrames,
    Source,
    first_frame,
    iter_episodes,
    open_source,
    phantom_attachment,
    phantom_target,
    recording_files,
    run_record,
)
from cathlog.errors import ConfigError, DatasetError, RecordingError
from cathlog.progress import progress
from cathlog.record import schema as s

SELECTS = ("all", "expert", "success", "interventions")
CATHLOG_META = "meta/cathlog.json"  # provenance beside LeRobot's meta/info.json
CATHLOG_FORMAT = "cathlog.dataset/1"
CONFIG_FILE = "convert-config.json"  # the config, beside the output as every verb saves it
_REPO_ID = re.compile(r"^[A-Za-z0-9][\w.-]*/[\w.-]+$")


@dataclass(frozen=True)
class ConvertConfig:
    sources: tuple[str, ...]  # .mcap files or run folders (folders expand to their *.mcap)
    out: str  # the dataset folder to create
    repo_id: str = "local/cathlog"  # LeRobot's repo id, OWNER/NAME (nothing is pushed)
    select: str = "all"  # all | expert | success | interventions (see the module docstring)
    images: str = "video"  # video (AV1 mp4) | image (lossless PNG) | none
    overwrite: bool = False  # replace an existing dataset at `out`
    recover: bool = False  # convert the complete episodes of cut-off recordings
    progress: bool = True  # a progress bar (plain lines when not on a terminal)
    fps: int = 1  # LeRobot's frame rate: decisions per dataset second (see above)
    image_scale: float = 1.0  # stored image size / recorded size; < 1 downscales (INTER_AREA)

    def __post_init__(self) -> None:
        if isinstance(self.sources, str | os.PathLike):
            object.__setattr__(self, "sources", (str(self.sources),))
        object.__setattr__(self, "sources", tuple(str(p) for p in self.sources))
        if not self.sources:
            raise ConfigError("no recording given: pass one or more .mcap files or run folders")
        if not str(self.out):
            raise ConfigError("--out is required: the folder the dataset is written to")
        if not _REPO_ID.match(self.repo_id):
            raise ConfigError(
                "--repo-id must look like OWNER/NAME (letters, digits, _ . -), got "
                f"{self.repo_id!r}"
            )
        if self.select not in SELECTS:
            raise ConfigError(f"--select must be one of {', '.join(SELECTS)}, got {self.select!r}")
        if self.images not in F.IMAGE_MODES:
            raise ConfigError(
                f"--images must be one of {', '.join(F.IMAGE_MODES)}, got {self.images!r}"
            )
        if not isinstance(self.fps, int) or self.fps < 1:
            raise ConfigError(f"--fps must be a whole number >= 1, got {self.fps!r}")
        if not 0.0 < float(self.image_scale) <= 1.0:
            raise ConfigError(f"--image-scale must be in (0, 1], got {self.image_scale!r}")


@dataclass(frozen=True)
class ConvertResult:
    """What a conversion wrote (``seconds`` is wall time, for the summary line only)."""

    episodes: int
    frames: int
    bytes: int  # the dataset folder's size
    seconds: float
    path: Path
    source_bytes: int = 0  # the source recordings' size
    source_steps: int = 0  # steps read from complete episodes
    dropped_episodes: int = 0  # incomplete episodes skipped (cut-off or never ended)

    def __str__(self) -> str:
        return (
            f"converted {self.episodes} episodes, {self.frames} frames, "
            f"{self.bytes / 1e6:.1f} MB, {self.seconds:.1f} s -> {self.path}"
        )


# --- the output folder -------------------------------------------------------------------
def _folder_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def _remove_empty(folder: Path) -> None:
    if folder.is_dir() and not any(p.is_file() for p in folder.rglob("*")):
        shutil.rmtree(folder)


def _check_out(out: Path, overwrite: bool, files: list[Path]) -> None:
    if out.exists() and not out.is_dir():
        raise DatasetError(f"--out {out} is a file; expected a folder for the dataset")
    for f in files:
        if out.resolve() in f.resolve().parents:
            raise DatasetError(
                f"--out {out} holds the recording {f}; write the dataset to another folder"
            )
    if not out.exists():
        return
    if not overwrite:
        raise DatasetError(
            f"dataset folder {out} already exists; pass --overwrite to replace it, or choose "
            "another --out"
        )
    check_replaceable(out)


# LeRobot v3's own files (lerobot.datasets.utils: INFO_PATH, STATS_PATH, DEFAULT_*_PATH)
_LEROBOT_LAYOUT = re.compile(
    r"meta/(info|stats)\.json|meta/tasks\.parquet|README\.md"
    r"|meta/episodes/chunk-\d{3,}/file-\d{3,}\.parquet"
    r"|data/chunk-\d{3,}/file-\d{3,}\.parquet"
    r"|videos/[^/]+/chunk-\d{3,}/file-\d{3,}\.mp4"
    r"|images/[^/]+/episode-\d{6,}/frame-\d{6,}\.png"
)


def _files(folder: Path) -> list[str]:
    """Every file and link under ``folder`` (links not followed), as sorted relative paths."""
    found = []
    for top, dirs, names in os.walk(folder, followlinks=False):
        base = Path(top).relative_to(folder)
        links = [d for d in dirs if (Path(top) / d).is_symlink()]
        found += [(base / n).as_posix() for n in [*names, *links]]
    return sorted(found)


def check_replaceable(out: Path) -> None:
    """A :class:`DatasetError` listing the files in ``out`` that no conversion wrote (module
    docstring): ``--overwrite`` deletes only what cathlog (or LeRobot) wrote."""

    present = _files(out)
    marker = out / CATHLOG_META
    doc = untrusted.trusted_marker(marker) if marker.exists() else None
    listed = doc.get("files") if doc and doc.get("format") == CATHLOG_FORMAT else None
    if isinstance(listed, list) and all(isinstance(f, str) for f in listed):
        foreign = sorted(set(present) - set(listed))
        what = f"files {CATHLOG_META} does not list"
    else:
        info = untrusted.trusted_marker(out / "meta" / "info.json")
        lerobot = info is not None and "codebase_version" in info
        allowed = {CATHLOG_META, CONFIG_FILE} if lerobot else set()
        foreign = [f for f in present if f not in allowed and not _is_lerobot(f, lerobot)]
        what = "files that are not LeRobot's" if lerobot else "files, and is not a LeRobot dataset"
    if foreign:
        shown = ", ".join(untrusted.printable(f, 80) for f in foreign[:10])
        more = f" and {len(foreign) - 10} more" if len(foreign) > 10 else ""
        raise DatasetError(
            f"--out {out} exists and holds {what} ({shown}{more}); --overwrite deletes only "
            "what a conversion wrote: move those files away, or choose another --out"
        )


def _is_lerobot(path: str, lerobot: bool) -> bool:
    return lerobot and _LEROBOT_LAYOUT.fullmatch(path) is not None


class _Staging:
    """A hidden folder beside ``out`` where the dataset is built, then moved into place."""

    def __init__(self, out: Path):
        self.out = out
        out.parent.mkdir(parents=True, exist_ok=True)
        self._remove_stale()
        self.dir = out.parent / f".{out.name}.partial-{os.getpid()}"
        shutil.rmtree(self.dir, ignore_errors=True)
        self.dir.mkdir()
        self.root = self.dir / "dataset"  # LeRobot creates it (it must not exist)
        self.scratch = self.dir / "recovered"  # rewritten cut-off recordings (--recover)

    def _remove_stale(self) -> None:
        """Remove the staging folders of conversions to ``out`` that were killed."""
        for stale in self.out.parent.glob(f".{self.out.name}.partial-*"):
            pid = stale.name.rsplit("-", 1)[-1]
            if pid.isdigit() and not _alive(int(pid)):
                shutil.rmtree(stale, ignore_errors=True)

    def commit(self, overwrite: bool) -> None:
        if self.out.exists():
            if not overwrite:  # appeared while converting
                raise DatasetError(f"dataset folder {self.out} appeared while converting")
            check_replaceable(self.out)  # again: files may have been added while converting
            os.rename(self.out, self.dir / "replaced")
        os.rename(self.root, self.out)
        shutil.rmtree(self.dir, ignore_errors=True)

    def abort(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


# --- sources -----------------------------------------------------------------------------
def _check_compatible(sources: list[Source]) -> None:
    """One dataset has one observation layout and one phantom."""
    first = sources[0]
    for other in sources[1:]:
        for key in (s.KEY_OBS_NAMES, s.KEY_ACTION_NAMES, s.KEY_REWARD_TERMS):
            if other.names[key] != first.names[key]:
                raise DatasetError(
                    f"recordings {first.original} and {other.original} name their {key} "
                    f"elements differently: {list(first.names[key])} vs "
                    f"{list(other.names[key])}; convert them into separate datasets"
                )
        if other.phantom != first.phantom:
            raise DatasetError(
                f"recordings {first.original} (phantom {first.phantom!r}) and {other.original} "
                f"(phantom {other.phantom!r}) ran in different phantoms; convert each phantom "
                "into its own dataset"
            )


def _image_shape(sources: list[Source], config: ConvertConfig) -> tuple[int, int, int] | None:
    if config.images == "none":
        return None
    shapes = {}
    for src in sources:
        if src.frames == 0:
            raise RecordingError(
                f"recording {src.original} has no camera frames (recorded with --frame-every "
                "0); convert it with --images none"
            )
        shapes[src.original] = first_frame(src).shape
    if len(set(shapes.values())) > 1:
        listed = ", ".join(f"{p.name}: {shape}" for p, shape in shapes.items())
        raise DatasetError(
            f"recordings have camera frames of different sizes ({listed}); one dataset has one "
            "image size: convert them separately"
        )
    return F.image_shape(next(iter(shapes.values())), config.image_scale)


def _keep(select: str, episode: Episode) -> list[int]:
    """The steps of an episode that the selection keeps."""
    steps = range(len(episode.steps))
    if select == "success":
        return list(steps) if episode.summary.success else []
    if select == "expert":
        expert = any(step.source in EXPERT_SOURCES for step in episode.steps)
        return list(steps) if expert else []
    if select == "interventions":
        return [k for k in steps if episode.steps[k].is_intervention]
    return list(steps)


def task_text(source: Source, phantom: bytes) -> str:
    """The ``task`` of a source's frames: the phantom and the target vessel."""
    target = phantom_target(phantom) or "the target"
    return f"steer the catheter to {target} in the {source.phantom or 'unnamed'} phantom"


# --- writing -----------------------------------------------------------------------------
class _Counts:
    def __init__(self) -> None:
        self.frames = self.interventions = self.successes = self.steps = 0
        self.episodes: list[dict[str, Any]] = []  # one per dataset episode
        self.dropped = 0


def _write_source(ds: Any, src_index: int, src: Source, config: ConvertConfig, shape, counts, bar):
    names = src.names
    task = task_text(src, phantom_attachment(src))
    frames = EpisodeFrames(src.path) if shape is not None else None
    dropped: list[int] = []
    try:
        for episode in iter_episodes(src, dropped):
            counts.steps += len(episode.steps)
            keep = _keep(config.select, episode)
            if keep:
                _write_episode(ds, episode, keep, names, task, frames, shape, src, counts)
                counts.episodes.append(
                    {
                        "source": src_index,
                        "recorded_episode": episode.index,
                        "seed": episode.summary.seed if episode.summary.has_seed else None,
                        "success": episode.summary.success,
                        "recorded_length": episode.summary.length,
                        "frames": len(keep),
                    }
                )
            bar.update(len(episode.steps))
            bar.set_postfix(episodes=len(counts.episodes))
    finally:
        if frames is not None:
            frames.close()
    counts.dropped += len(dropped)
    return len(dropped)


def _write_episode(ds, episode, keep, names, task, frames, shape, src, counts) -> None:
    rows = F.step_frames(episode, keep, names, task)
    wanted = set(keep)
    if frames is not None:
        images = frames.steps(episode.index, len(episode.steps), src.original)
        for k, (image, age) in enumerate(images):
            if k in wanted:
                rows[k][K.LR_OBS_IMAGE] = F.to_rgb(image, shape)
                rows[k][K.LR_FRAME_AGE] = np.array([age], dtype=np.int64)
                ds.add_frame(rows.pop(k))
            if not rows:
                break
    else:
        for k in keep:
            ds.add_frame(rows.pop(k))
    ds.save_episode()
    testpoint.reached("convert.episode-saved")  # a test interrupts a conversion here
    counts.frames += len(keep)
    counts.interventions += sum(episode.steps[k].is_intervention for k in keep)
    counts.successes += int(episode.summary.success)


def _provenance(src: Source, converted: int, dropped: int) -> dict[str, Any]:
    meta = src.info.metadata
    phantom = phantom_attachment(src)
    recording = meta.get(s.META_RECORDING, {})
    recovery = None
    if src.recovery is not None:
        r = src.recovery
        recovery = {
            "episodes_kept": r.episodes_kept,
            "episodes_dropped": r.episodes_dropped,
            "bytes_unreadable": r.bytes_unreadable,
            "cut": r.cut,
        }
    return {
        "file": src.original.name,
        "path": str(src.original),
        "sha256": src.sha256,
        "bytes": src.bytes,
        "schema_version": recording.get(s.KEY_SCHEMA_VERSION, ""),
        "cathlog_version": meta.get(s.META_VERSIONS, {}).get("cathlog", ""),
        "git_commit": recording.get(s.KEY_GIT_COMMIT, ""),
        "seed": recording.get(s.KEY_SEED, ""),
        "phantom": src.phantom,
        "phantom_file": recording.get(s.KEY_PHANTOM_FILE, ""),
        "phantom_sha256": hashlib.sha256(phantom).hexdigest() if phantom else "",
        "task": task_text(src, phantom),
        "run": run_record(src),
        "versions": meta.get(s.META_VERSIONS, {}),
        "config": src.info.config,
        "steps": src.steps,
        "episodes_converted": converted,
        "episodes_incomplete": dropped,
        "recovered": recovery,
    }


def _write_meta(root: Path, config: ConvertConfig, sources, per_source, counts) -> None:
    policies = sorted({run_record(src).get(s.KEY_RUN_POLICY, "") for src in sources})
    doc = {
        "format": CATHLOG_FORMAT,
        "repo_id": config.repo_id,
        "config": dataclasses.asdict(config),
        "select": config.select,
        "images": config.images,
        **F.observation_meta(sources[0].names[s.KEY_OBS_NAMES]),
        "action_names": list(sources[0].names[s.KEY_ACTION_NAMES]),
        "reward_terms": list(sources[0].names[s.KEY_REWARD_TERMS]),
        "phantom": sources[0].phantom,
        "task": per_source[0]["task"],
        "counts": {
            "episodes": len(counts.episodes),
            "frames": counts.frames,
            "intervention_frames": counts.interventions,
            "successful_episodes": counts.successes,
        },
        "source_policies": policies,
        "sources": per_source,
        "episodes": counts.episodes,
        # every file of the dataset: what a later --overwrite may delete (module docstring)
        "files": sorted({*_files(root), CATHLOG_META, CONFIG_FILE}),
    }
    path = root / CATHLOG_META
    path.write_text(json.dumps(doc, indent=1, sort_keys=True, default=str) + "\n")
    cfg = json.dumps(dataclasses.asdict(config), indent=2, default=str)
    (root / CONFIG_FILE).write_text(cfg + "\n")


def convert(config: ConvertConfig) -> ConvertResult:
    """Convert ``config.sources`` into a LeRobot dataset at ``config.out`` (see the module)."""
    start = time.monotonic()
    out = Path(config.out)
    files = recording_files(config.sources)
    _check_out(out, config.overwrite, files)
    staging = _Staging(out)
    ds = None
    try:
        recover_into = staging.scratch if config.recover else None
        sources = [open_source(f, recover_into=recover_into) for f in files]
        _check_compatible(sources)
        shape = _image_shape(sources, config)
        names = sources[0].names
        ds = _create(config, staging.root, F.build_features(names, shape, config.images))
        counts = _Counts()
        per_source = []
        total = sum(src.steps for src in sources)
        with progress(total=total, desc="convert", unit="step", disable=not config.progress) as bar:
            for i, src in enumerate(sources):
                before = len(counts.episodes)
                dropped = _write_source(ds, i, src, config, shape, counts, bar)
                per_source.append(_provenance(src, len(counts.episodes) - before, dropped))
        if not counts.episodes:
            raise DatasetError(
                f"no episode of {', '.join(str(f) for f in files)} matches --select "
                f"{config.select} (read {counts.steps} steps, {counts.dropped} incomplete "
                "episodes); nothing was written"
            )
        ds.finalize()
        _remove_empty(staging.root / "images")  # LeRobot's staging folder of PNG frames
        _write_meta(staging.root, config, sources, per_source, counts)
        staging.commit(config.overwrite)
    except BaseException:
        _stop(ds)
        staging.abort()
        raise
    return ConvertResult(
        episodes=len(counts.episodes),
        frames=counts.frames,
        bytes=_folder_bytes(out),
        seconds=time.monotonic() - start,
        path=out,
        source_bytes=sum(src.bytes for src in sources),
        source_steps=counts.steps,
        dropped_episodes=counts.dropped,
    )


def _create(config: ConvertConfig, root: Path, features: dict[str, dict]) -> Any:
    """An empty LeRobot dataset (LeRobot costs seconds to import: imported only here)."""
    os.environ.setdefault("SVT_LOG", "1")  # the AV1 encoder's banner and notes: errors only
    import av
    import datasets
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    datasets.disable_progress_bars()  # one bar per episode otherwise; ours counts steps
    # FFmpeg prints its muxer notes at every episode's video once LeRobot restores its callback
    av.logging.set_libav_level(av.logging.ERROR)
    video = config.images == "video"
    return LeRobotDataset.create(
        config.repo_id,
        fps=config.fps,
        features=features,
        root=root,
        use_videos=video,
        # frames go straight into the encoder (a thread) instead of PNG files read back
        streaming_encoding=video,
        video_backend="pyav",
    )


def _stop(ds: Any) -> None:
    """Stop a half-written dataset's encoder and image threads and close its files, so that
    nothing writes into its folder once that is removed (LeRobot's writer would finalize
    itself when collected)."""
    writer = getattr(ds, "writer", None)
    if writer is None:
        return
    for stop in (writer.cancel_pending_videos, writer.stop_image_writer, ds.finalize):
        try:
            stop()
        except Exception:  # best effort: the folder goes anyway
            pass
