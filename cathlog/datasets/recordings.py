"""Recordings as the converter reads them: checked sources, whole episodes, their frames.

Everything goes through :mod:`cathlog.record.reader` (``open_recording``, ``read_info``,
``iter_frames``) and the schema's records, so every frame format the reader decodes works
here too. Memory holds one recorded episode's step records (a few hundred bytes a step) and
one or two frames, never the file: steps and frames are streamed by two readers of the same
file, in log-time order, and paired step by step.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from contextlib import closing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cathlog import untrusted
from cathlog.constants import SOURCE_EXPERT, SOURCE_FUZZY
from cathlog.errors import RecordingError
from cathlog.fileio import sha256_file
from cathlog.record import reader
from cathlog.record import schema as s
from cathlog.record.recover import RecoveryReport, recover

MCAP_MAGIC = b"\x89MCAP0\r\n"
EXPERT_SOURCES = (SOURCE_EXPERT, SOURCE_FUZZY)


@dataclass(frozen=True)
class Source:
    """One recording file to convert, opened and checked once.

    ``path`` is the file read: the recording itself, or with ``--recover`` the rewritten copy
    of a cut-off one (``recovery`` then says what was kept); ``original`` is the file named.
    """

    original: Path
    path: Path
    info: reader.RecordingInfo
    sha256: str  # of ``original``
    bytes: int  # of ``original``
    recovery: RecoveryReport | None = None

    @property
    def names(self) -> dict[str, tuple[str, ...]]:
        return self.info.names

    @property
    def phantom(self) -> str:
        """The phantom's name (from its file), else what the run record calls it."""
        meta = self.info.metadata
        name = meta.get(s.META_RECORDING, {}).get(s.KEY_PHANTOM_NAME, "")
        return name or meta.get(s.META_RUN, {}).get(s.KEY_RUN_PHANTOM, "")

    @property
    def steps(self) -> int:
        return self.info.message_counts.get(s.TOPIC_STEP, 0)

    @property
    def frames(self) -> int:
        return self.info.message_counts.get(s.TOPIC_IMAGE, 0)


def recording_files(paths: Iterable[str | os.PathLike[str]]) -> list[Path]:
    """The ``.mcap`` files of ``paths`` (a run folder expands to its sorted ``*.mcap``).

    In a folder, ``X.mcap`` is replaced by ``X.recovered.mcap`` when both are there
    (:func:`cathlog.fileio.recording_files`, the rule every reader of a folder follows).
    """
    files: list[Path] = []
    for item in map(Path, paths):
        if not item.exists():
            raise RecordingError(
                f"recording {item} does not exist; pass .mcap files or run folders of them"
            )
        if not item.is_dir():
            files.append(item)
            continue
        files.extend(reader.recording_files(item))
    # a file named twice (itself and its folder) would put its episodes in twice
    unique: dict[Path, Path] = {}
    for f in files:
        unique.setdefault(f.resolve(), f)
    return list(unique.values())


def _is_cut_off(path: Path) -> bool:
    """An MCAP file whose summary cannot be read (what ``cathlog recover`` is for)."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                return False
            f.seek(0)
            return make_reader(untrusted.ClampedReads(f)).get_summary() is None
    except Exception:  # the mcap library raises several kinds at a cut
        return True


def open_source(path: Path, *, recover_into: Path | None = None) -> Source:
    """Check one recording; with ``recover_into`` (a folder), a cut-off one is first
    rewritten there with :func:`cathlog.record.recover.recover` (the file is never touched)."""
    recovery = None
    read = path
    if recover_into is not None and _is_cut_off(path):
        recover_into.mkdir(parents=True, exist_ok=True)
        dst = recover_into / f"{len(list(recover_into.iterdir())):03d}-{path.stem}.recovered.mcap"
        recovery = recover(path, dst)
        read = dst
    try:
        info = reader.read_info(read)
    except RecordingError as err:
        if recover_into is None and _is_cut_off(path):
            raise RecordingError(
                f"{err}; or pass --recover to convert its complete episodes "
                "(recover=True in ConvertConfig)"
            ) from err
        raise
    return Source(path, read, info, sha256_file(path), path.stat().st_size, recovery)


def phantom_attachment(source: Source) -> bytes:
    """The phantom file attached to a recording (b"" when there is none)."""
    name = source.info.metadata.get(s.META_RECORDING, {}).get(s.KEY_PHANTOM_FILE, "")
    if not name or name not in source.info.attachments:
        return b""
    return reader.read_attachment(source.path, name)


def phantom_target(phantom: bytes) -> str:
    """The target vessel a phantom file names ("" when it names none)."""

    try:
        origin = "phantom attachment"
        limit = "phantom_bytes"
        doc = untrusted.loads(phantom, origin, error=RecordingError, limit=limit) if phantom else {}
        return str(doc.get("target", {}).get("vessel", ""))
    except (RecordingError, AttributeError):  # untrusted bytes: no target is "" (as none)
        return ""


# --- episodes ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Outcome:
    """What the expert's corrections did within one step (zeros where none ran)."""

    iterations: int = 0
    converged: bool = False
    e_trans_final_mm: float = 0.0
    e_rot_final_deg: float = 0.0
    translation_mm: float = 0.0  # summed fuzzy commands, mm (the push after them excluded)
    rotation_deg: float = 0.0  # summed fuzzy commands, deg


@dataclass
class Episode:
    """One complete recorded episode: its steps in order, its summary, its corrections."""

    steps: list[s.Step]
    summary: s.EpisodeSummary
    outcomes: dict[int, Outcome] = field(default_factory=dict)  # step -> outcome

    @property
    def index(self) -> int:
        return self.summary.episode

    def next_observations(self) -> list[tuple[float, ...]]:
        """s_{t+1} of every step: the next step's observation, the final one at the end."""
        after = [step.observation for step in self.steps[1:]]
        return [*after, self.summary.final_observation]


def iter_episodes(source: Source, dropped: list[int] | None = None) -> Iterator[Episode]:
    """The complete episodes of a source in order; steps left without a summary (an episode
    in flight when a recording was closed) are skipped, their episode put in ``dropped``."""
    topics = [s.TOPIC_STEP, s.TOPIC_CORRECTION, s.TOPIC_FUZZY, s.TOPIC_SUMMARY]
    steps: list[s.Step] = []
    corrections: dict[int, list[s.ExpertCorrection]] = {}
    fuzzy: dict[int, list[s.FuzzyStep]] = {}
    with reader.open_recording(source.path) as mcap:
        for _, channel, _, decoded in mcap.iter_decoded_messages(topics=topics):
            record = s.RECORD_TYPES[channel.topic].from_proto(decoded)
            if isinstance(record, s.Step):
                if steps and record.episode != steps[-1].episode:  # it never got a summary
                    if dropped is not None:
                        dropped.append(steps[-1].episode)
                    steps, corrections, fuzzy = [], {}, {}
                steps.append(record)
            elif isinstance(record, s.ExpertCorrection):
                corrections.setdefault(record.step, []).append(record)
            elif isinstance(record, s.FuzzyStep):
                fuzzy.setdefault(record.step, []).append(record)
            else:
                _check_episode(source, record, steps)
                yield Episode(steps, record, _outcomes(corrections, fuzzy))
                steps, corrections, fuzzy = [], {}, {}
    if steps and dropped is not None:
        dropped.append(steps[-1].episode)


def _check_episode(source: Source, summary: s.EpisodeSummary, steps: list[s.Step]) -> None:
    indices = [step.step for step in steps if step.episode == summary.episode]
    if len(indices) != len(steps) or indices != list(range(summary.length)):
        raise RecordingError(
            f"recording {source.original}: episode {summary.episode} has steps {indices[:5]}... "
            f"({len(indices)}) but its summary says {summary.length}; expected steps 0..length-1 "
            "as `cathlog record` writes them"
        )
    width = len(source.names[s.KEY_OBS_NAMES])
    actions = len(source.names[s.KEY_ACTION_NAMES])
    if len(summary.final_observation) != width or any(
        len(step.observation) != width
        or len(step.action) != actions
        or len(step.policy_action) not in (0, actions)
        for step in steps
    ):
        raise RecordingError(
            f"recording {source.original}: episode {summary.episode} has observations or "
            f"actions that are not {width} and {actions} long (its observation and action "
            "names); expected one value per name"
        )


def _outcomes(
    corrections: dict[int, list[s.ExpertCorrection]], fuzzy: dict[int, list[s.FuzzyStep]]
) -> dict[int, Outcome]:
    out: dict[int, Outcome] = {}
    for step, records in corrections.items():
        moves = fuzzy.get(step, [])
        last = records[-1]
        out[step] = Outcome(
            iterations=sum(r.iterations for r in records),
            converged=all(r.success for r in records),
            e_trans_final_mm=last.e_trans_final_mm,
            e_rot_final_deg=last.e_rot_final_deg,
            translation_mm=float(sum(m.translation for m in moves)),
            rotation_deg=float(sum(m.rotation for m in moves)),
        )
    return out


# --- frames ------------------------------------------------------------------------------
class EpisodeFrames:
    """Pairs the frames of one streamed ``iter_frames`` with steps, episode by episode.

    A step gets the frame of its own state ``s_t``. A recording made with
    ``--frame-every N`` has frames only every N-th state: a step without its own frame gets
    the latest earlier frame of its episode, and its ``age`` (steps between the two) says so.
    """

    def __init__(self, path: Path):
        self._it = reader.iter_frames(path)
        self._next: reader.Frame | None = None
        self._done = False

    def _peek(self) -> reader.Frame | None:
        if self._next is None and not self._done:
            self._next = next(self._it, None)
            self._done = self._next is None
        return self._next

    def steps(self, episode: int, length: int, path: Path) -> Iterator[tuple[np.ndarray, int]]:
        """(image, age) for steps 0..length-1 of ``episode``; frames before it are skipped."""
        held: np.ndarray | None = None
        held_step = -1
        for k in range(length):
            while (f := self._peek()) is not None and (
                f.episode < episode or (f.episode == episode and f.step < k)
            ):
                self._next = None  # frames of skipped episodes, orphans, final states
            if f is not None and f.episode == episode and f.step == k:
                held, held_step = f.image, k
                self._next = None
            if held is None:
                raise RecordingError(
                    f"recording {path}: episode {episode} has no camera frame at or before step "
                    f"{k}; convert with --images none, or record frames (--frame-every >= 1)"
                )
            yield held, k - held_step

    def close(self) -> None:
        self._it.close()  # closes the recording


def first_frame(source: Source) -> np.ndarray:
    """The first camera frame of a recording (its shape and encoding set the image feature)."""
    with closing(reader.iter_frames(source.path)) as frames:
        for frame in frames:
            return frame.image
    raise RecordingError(
        f"recording {source.original} has no camera frames (recorded with --frame-every 0); "
        "convert it with --images none"
    )


def run_record(source: Source) -> dict[str, Any]:
    """The source's ``run`` metadata record (kind, algorithm, policy, phantom, seed, ...)."""
    return dict(source.info.metadata.get(s.META_RUN, {}))
