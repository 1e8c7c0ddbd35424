"""The Python records of cathlog's own messages: frozen dataclasses with ``to_proto()`` and
``from_proto()``, so a record reads back as the record that was written."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from cathlog.constants import SOURCE_POLICY
from cathlog.errors import RecordingError
from cathlog.record.schema.constants import (
    SOURCES,
    TOPIC_CORRECTION,
    TOPIC_FUZZY,
    TOPIC_PERCEPTION,
    TOPIC_REPLAY_FUZZY,
    TOPIC_REPLAY_FUZZY_DIFF,
    TOPIC_REPLAY_PERCEPTION,
    TOPIC_REPLAY_PERCEPTION_DIFF,
    TOPIC_REPLAY_RESULT,
    TOPIC_REPLAY_STEP,
    TOPIC_REPLAY_SUMMARY,
    TOPIC_STEP,
    TOPIC_SUMMARY,
)
from cathlog.record.schema.proto import PROTO, Pose2Proto, Vec2Proto


def _floats(values: Any) -> list[float]:
    return [float(v) for v in np.asarray(values, dtype=np.float64).ravel()]


@dataclass(frozen=True)
class Pose2:
    """A catheter pose in the image: tip (px), heading (deg, y up, CCW) and bend offset D (px).

    ``tip_px`` is (x, y) with x right and y down, as every image coordinate here.
    """

    tip_px: tuple[float, float] = (0.0, 0.0)
    heading_deg: float = 0.0
    bend_offset_px: float = 0.0

    def to_proto(self) -> Any:
        x, y = self.tip_px
        return Pose2Proto(
            tip_px=Vec2Proto(x=float(x), y=float(y)),
            heading_deg=float(self.heading_deg),
            bend_offset_px=float(self.bend_offset_px),
        )

    @classmethod
    def from_proto(cls, msg: Any) -> Pose2:
        return cls((msg.tip_px.x, msg.tip_px.y), msg.heading_deg, msg.bend_offset_px)


class _Record:
    """Shared ``to_proto`` / ``from_proto`` of the records below (one topic each).

    The conversion follows the protobuf field: a Pose2 is a ``Pose2``, repeated NamedValue a
    ``dict``, repeated Vec2 an (N, 2) array, repeated BifurcationError a tuple of them, other
    repeated fields a tuple of floats.
    """

    TOPIC: ClassVar[str]
    PROTO_NAME: ClassVar[str]

    def to_proto(self) -> Any:
        msg = PROTO[self.PROTO_NAME]()
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            _set_field(msg, f.name, getattr(self, f.name))
        return msg

    @classmethod
    def from_proto(cls, msg: Any) -> Any:
        return cls(**{f.name: _get_field(msg, f.name) for f in dataclasses.fields(cls)})  # type: ignore[arg-type]


def _message_type(msg: Any, name: str) -> str:
    fd = msg.DESCRIPTOR.fields_by_name[name]
    return fd.message_type.name if fd.message_type is not None else ""


def _set_field(msg: Any, name: str, value: Any) -> None:
    kind = _message_type(msg, name)
    target = getattr(msg, name)
    if kind == "Pose2":
        target.CopyFrom(value.to_proto())
    elif kind == "NamedValue":
        for term, v in value.items():
            target.add(name=term, value=float(v))
    elif kind == "BifurcationError":
        for e in value:
            target.add().CopyFrom(e.to_proto())
    elif kind == "ExpertCandidate":
        for c in value:
            target.add(
                number=int(c.number),
                pose=c.pose.to_proto(),
                daughter=c.daughter,
                theta_deg=float(c.theta_deg),
                side=int(c.side),
            )
    elif kind == "Vec2":
        for x, y in np.asarray(value, dtype=np.float64).reshape(-1, 2):
            target.add(x=float(x), y=float(y))
    elif msg.DESCRIPTOR.fields_by_name[name].is_repeated:
        target.extend(_floats(value))
    else:
        setattr(msg, name, value)


def _get_field(msg: Any, name: str) -> Any:
    kind = _message_type(msg, name)
    raw = getattr(msg, name)
    if kind == "Pose2":
        return Pose2.from_proto(raw)
    if kind == "NamedValue":
        return {t.name: t.value for t in raw}
    if kind == "BifurcationError":
        return tuple(BifurcationError.from_proto(e) for e in raw)
    if kind == "ExpertCandidate":
        return tuple(
            ExpertCandidate(c.number, Pose2.from_proto(c.pose), c.daughter, c.theta_deg, c.side)
            for c in raw
        )
    if kind == "Vec2":
        return np.array([(p.x, p.y) for p in raw], dtype=np.float64).reshape(-1, 2)
    if msg.DESCRIPTOR.fields_by_name[name].is_repeated:
        return tuple(raw)
    return raw


@dataclass(frozen=True)
class Step(_Record):
    """One env step: observation ``s_t``, action ``a_t`` and what followed (reward, done).

    ``action`` is the action executed (the expert's or the fuzzy controller's while it
    corrects), ``policy_action`` the one the policy proposed. ``reward_terms`` maps each
    ``info["reward_<term>"]`` term name (without the prefix) to its value.
    """

    TOPIC: ClassVar[str] = TOPIC_STEP
    PROTO_NAME: ClassVar[str] = "Step"

    episode: int
    step: int
    sim_time_s: float  # time of s_t since the episode's reset, s
    observation: tuple[float, ...]
    action: tuple[float, ...]
    policy_action: tuple[float, ...] = ()
    reward: float = 0.0
    reward_terms: dict[str, float] = field(default_factory=dict)
    terminated: bool = False
    truncated: bool = False
    source: str = SOURCE_POLICY  # policy | expert | fuzzy
    is_intervention: bool = False
    is_success: bool = False
    failure: str = ""  # "" while none; else the env's failure name
    at_bifurcation: bool = False
    vessel: str = ""
    target_distance_mm: float = 0.0  # mm
    contact_force: float = 0.0  # the env's contact force, in its units

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise RecordingError(
                f"step source {self.source!r} is not one of {SOURCES}; use the constants "
                "SOURCE_POLICY, SOURCE_EXPERT or SOURCE_FUZZY from cathlog.constants"
            )


@dataclass(frozen=True)
class Perception(_Record):
    """What the vision pipeline made of one frame, beside the simulator's ground truth.

    ``centerline_px`` is the skeleton polyline, shape (N, 2), (x, y) px. ``skeleton_px`` counts
    skeleton pixels; the failure counters count frames since the episode's reset.
    """

    TOPIC: ClassVar[str] = TOPIC_PERCEPTION
    PROTO_NAME: ClassVar[str] = "Perception"

    episode: int
    step: int
    sim_time_s: float
    ok: bool
    failure: str = ""
    centerline_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    perceived: Pose2 = Pose2()
    truth: Pose2 = Pose2()
    skeleton_px: int = 0
    consecutive_failures: int = 0
    total_failures: int = 0
    # ``truth`` holds the simulator's ground truth (False for a real camera's frames; files
    # older than this field leave it False, with a non-zero truth: see ``truth_known``)
    has_truth: bool = False

    @property
    def truth_known(self) -> bool:
        """Whether ``truth`` is ground truth (set, or non-zero in a file older than the flag)."""
        return self.has_truth or self.truth != Pose2()

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Perception):
            return NotImplemented
        mine, theirs = dataclasses.astuple(self), dataclasses.astuple(other)
        return all(
            np.array_equal(a, b) if isinstance(a, np.ndarray) else a == b
            for a, b in zip(mine, theirs, strict=True)
        )

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True)
class ExpertCorrection(_Record):
    """One expert-in-the-loop correction at a bifurcation (paper Alg. 1).

    ``target`` is the expert pose (D_target, P_target); ``start`` and ``final`` the catheter's
    pose before and after the fuzzy loop. e_trans = ||P_target - P_current|| (mm),
    e_rot = the rotation error derived from D_target - D_current (deg). ``policy_action`` is
    the policy's action the correction replaced.
    """

    TOPIC: ClassVar[str] = TOPIC_CORRECTION
    PROTO_NAME: ClassVar[str] = "ExpertCorrection"

    episode: int
    step: int
    sim_time_s: float
    bifurcation: str
    target: Pose2
    start: Pose2
    final: Pose2
    e_trans_start_mm: float
    e_rot_start_deg: float
    e_trans_final_mm: float
    e_rot_final_deg: float
    iterations: int
    success: bool
    outcome: str = ""  # e.g. "converged", "max_iterations", "perception_failed"
    policy_action: tuple[float, ...] = ()
    daughter: str = ""  # the vessel the expert's pose enters
    push_mm: float = 0.0  # the push past the pose the expert asked for, mm
    expert: str = ""  # who designated the pose (oracle, human, replay)
    pushed_mm: float = 0.0  # the push executed after the loop (0: none), mm
    # the expert's side of the image plane for the bend: +1 towards the camera, -1 away, 0 either
    side: int = 0
    side_final: int = 0  # the loop's estimate of the bend's side at the end (0: unknown)
    encoder_start_deg: float = 0.0  # the base's rotary encoder before the loop, deg since reset
    encoder_final_deg: float = 0.0  # and after it, deg
    # --- who designated the pose (files from before these fields read back with the defaults)
    # "oracle", "replay", or for the human expert the input that answered: "person" at the
    # terminal, "scripted:nearest-oracle" for the scripted stand-in
    designated_by: str = ""
    designation: str = ""  # "candidate" (picked from the list), "typed" (a pose typed), "" other
    candidate: int = 0  # the candidate picked, 1-based; 0: none (a typed pose, an oracle)
    candidates: tuple[ExpertCandidate, ...] = ()  # what the expert was shown
    # the expert's decision time, wall-clock s (the one wall time in a recording: data about
    # the person, not about the run; 0 for scripted experts, so their runs stay deterministic)
    decision_wall_s: float = 0.0
    view: str = ""  # the file of the annotated view the person worked from ("" none)


@dataclass(frozen=True)
class ExpertCandidate:
    """One candidate pose offered to a human expert at a junction (shown numbered)."""

    number: int  # 1-based, as shown
    pose: Pose2  # the candidate's tip (px) and bend offset D (px); heading 0
    daughter: str  # the vessel it enters, by the simulator's rule ("" unknown)
    theta_deg: float  # the bend orientation it was rendered with, deg
    side: int = 0  # +1 leans towards the camera, -1 away, 0 either (mirror-proof)


@dataclass(frozen=True)
class FuzzyStep(_Record):
    """One iteration of the fuzzy pose controller.

    ``membership_trans`` / ``membership_rot``: degree of each set of ``FUZZY_SETS`` (5 each);
    ``rule_activation``: the 5x5 rule strengths, row-major (translation set, rotation set);
    ``translation``: the crisp translation output and the move commanded, mm; ``rotation``:
    the base rotation commanded, deg (the crisp output ``fuzzy_rotation_deg`` times the loop's
    sign hypothesis, plus any backlash compensation); ``pose``: the catheter pose perceived
    after the move; ``encoder_deg``: the robot's base encoder after it.
    """

    TOPIC: ClassVar[str] = TOPIC_FUZZY
    PROTO_NAME: ClassVar[str] = "FuzzyStep"

    episode: int
    step: int
    iteration: int
    sim_time_s: float
    e_trans_mm: float
    e_rot_deg: float
    membership_trans: tuple[float, ...]
    membership_rot: tuple[float, ...]
    rule_activation: tuple[float, ...]
    translation: float
    rotation: float
    pose: Pose2 = Pose2()
    fuzzy_rotation_deg: float = 0.0  # the controller's crisp rotation output, deg
    encoder_deg: float = 0.0  # the base's rotary encoder after the command, deg since reset
    side_estimate: int = 0  # the loop's side of the bend after it: +1, -1, 0 unknown


ERROR_CORRECTION = "correction"  # BifurcationError.kind: an expert correction's final error
ERROR_CROSSING = "crossing"  # ... measured at a junction crossing (cathlog.control.crossing)
ERROR_KINDS: tuple[str, ...] = (ERROR_CORRECTION, ERROR_CROSSING)


@dataclass(frozen=True)
class BifurcationError:
    """The deviation from the expert pose at one bifurcation (mm, deg, px).

    ``kind`` says where it comes from: ``"correction"``, the final error an expert correction
    left (perceived poses; recordings from before ``kind`` existed hold only these and read
    back with ``kind == ""``), or ``"crossing"``, measured by
    :class:`~cathlog.control.crossing.MeasureCrossings` when the tip crossed the branch point,
    for every algorithm alike. Errors are magnitudes for a correction, signed for a crossing
    (``e_trans``: + when the expert's tip lies ahead; ``e_rot_px = D_target - D``, the paper's
    e_rot). ``target`` is the expert's pose (heading 0 when unknown), ``actual`` the compared
    one; ``entered`` the vessel the tip took, ``daughter`` the one the expert meant;
    ``intended`` that they agree. ``step`` and ``sim_time_s`` (s) are those of the step in
    which it happened; ``source`` who acted in it; ``compare_at`` which pose was compared.
    """

    bifurcation: str
    e_trans_mm: float
    e_rot_deg: float
    kind: str = ""
    e_trans_px: float = 0.0
    e_rot_px: float = 0.0
    step: int = 0
    sim_time_s: float = 0.0
    entered: str = ""
    daughter: str = ""
    intended: bool = False
    source: str = ""
    compare_at: str = ""
    target: Pose2 = Pose2()
    actual: Pose2 = Pose2()

    def to_proto(self) -> Any:
        msg = PROTO["BifurcationError"]()
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, Pose2):
                getattr(msg, f.name).CopyFrom(value.to_proto())
            else:
                setattr(msg, f.name, value)
        return msg

    @classmethod
    def from_proto(cls, msg: Any) -> BifurcationError:
        values = {f.name: getattr(msg, f.name) for f in dataclasses.fields(cls)}
        values["target"] = Pose2.from_proto(msg.target)
        values["actual"] = Pose2.from_proto(msg.actual)
        return cls(**values)


@dataclass(frozen=True)
class EpisodeSummary(_Record):
    """One finished episode. ``length`` counts steps; ``episode_return`` sums their rewards."""

    TOPIC: ClassVar[str] = TOPIC_SUMMARY
    PROTO_NAME: ClassVar[str] = "EpisodeSummary"

    episode: int
    length: int
    episode_return: float
    success: bool
    sim_time_s: float  # the episode's duration, s
    failure: str = ""
    interventions: int = 0  # steps with is_intervention
    corrections: int = 0  # expert corrections
    bifurcation_errors: tuple[BifurcationError, ...] = ()
    seed: int = 0  # the reset seed, when has_seed
    has_seed: bool = False
    final_observation: tuple[float, ...] = ()
    target_distance_mm: float = 0.0  # at the end, mm
    # the anatomy the episode ran in (``info["phantom"]``): its name and the SHA-256 of its
    # file; a generated one's file is attached as ``phantoms/<name>.json``, and the family,
    # seed, attempt and generator version regenerate it ("" and -1 for a hand-made phantom)
    phantom: str = ""
    phantom_sha256: str = ""
    phantom_family: str = ""
    phantom_seed: int = -1
    phantom_attempt: int = -1
    phantom_generator: str = ""


RECORD_TYPES: dict[str, type[_Record]] = {
    cls.TOPIC: cls for cls in (Step, Perception, ExpertCorrection, FuzzyStep, EpisodeSummary)
}


# --- what `cathlog replay` writes -------------------------------------------------------------
REPLAY_VERDICTS: tuple[str, ...] = ("identical", "within_tolerance", "differs")


@dataclass(frozen=True)
class ReplayResult(_Record):
    """One replayed episode against its recording (any mode).

    ``verdict``: "identical" (every compared value equal), "within_tolerance" (numbers within
    the replay's tolerance, every flag and name equal) or "differs". ``first_step`` is the
    first step (``-1``: none) whose ``first_field`` differs, ``recorded`` / ``replayed`` its two
    values as text and ``difference`` their |difference| (NaN for flags and names).
    ``compared`` / ``differing`` count the values compared and those that differ; ``stats``
    holds the mode's per-episode figures (perception: error medians, failures, ...).
    """

    TOPIC: ClassVar[str] = TOPIC_REPLAY_RESULT
    PROTO_NAME: ClassVar[str] = "ReplayResult"

    episode: int
    mode: str
    verdict: str
    first_step: int = -1
    first_field: str = ""
    recorded: str = ""
    replayed: str = ""
    difference: float = math.nan
    compared: int = 0
    differing: int = 0
    stats: dict[str, float] = field(default_factory=dict)
    sim_time_s: float = 0.0  # the recorded episode's duration, s (the result's log time)

    def __post_init__(self) -> None:
        if self.verdict not in REPLAY_VERDICTS:
            raise RecordingError(f"replay verdict {self.verdict!r} is not one of {REPLAY_VERDICTS}")


@dataclass(frozen=True)
class PerceptionDiff(_Record):
    """One recorded frame perceived again: errors against the recorded estimate and the truth.

    ``ok``: the replay found a fresh pose in the frame; ``recorded_ok``: the recording did
    (neither reused a previous one). Errors are px, NaN where a side has no pose: ``tip_error``
    / ``bend_offset_error`` against the recorded estimate, ``*_truth`` against the ground truth
    (replay and recording alike), when the recording holds it (``has_truth``).
    """

    TOPIC: ClassVar[str] = TOPIC_REPLAY_PERCEPTION_DIFF
    PROTO_NAME: ClassVar[str] = "PerceptionDiff"

    episode: int
    step: int
    sim_time_s: float
    ok: bool
    recorded_ok: bool = False
    has_recorded: bool = False
    has_truth: bool = False
    identical: bool = False  # the replayed pose equals the recorded one exactly
    tip_error_px: float = math.nan
    bend_offset_error_px: float = math.nan
    tip_error_truth_px: float = math.nan
    bend_offset_error_truth_px: float = math.nan
    recorded_tip_error_truth_px: float = math.nan
    recorded_bend_offset_error_truth_px: float = math.nan


@dataclass(frozen=True)
class FuzzyDiff(_Record):
    """One recorded fuzzy iteration's errors fed to another controller: both commands.

    Commands are the controller's crisp outputs: translation mm, rotation deg (before the
    loop's sign hypothesis); ``*_diff`` = new - recorded; ``membership_diff`` the largest
    |difference| of the input memberships; ``differs``: a command differs beyond the tolerance.
    """

    TOPIC: ClassVar[str] = TOPIC_REPLAY_FUZZY_DIFF
    PROTO_NAME: ClassVar[str] = "FuzzyDiff"

    episode: int
    step: int
    iteration: int
    sim_time_s: float
    e_trans_mm: float
    e_rot_deg: float
    recorded_translation_mm: float
    recorded_rotation_deg: float
    translation_mm: float
    rotation_deg: float
    translation_diff_mm: float
    rotation_diff_deg: float
    membership_diff: float
    differs: bool


# replay topic -> the record class of its messages (the Step, Perception, ... of the source
# topics where the replay writes the same record again)
REPLAY_RECORD_TYPES: dict[str, type[_Record]] = {
    TOPIC_REPLAY_STEP: Step,
    TOPIC_REPLAY_SUMMARY: EpisodeSummary,
    TOPIC_REPLAY_PERCEPTION: Perception,
    TOPIC_REPLAY_PERCEPTION_DIFF: PerceptionDiff,
    TOPIC_REPLAY_FUZZY: FuzzyStep,
    TOPIC_REPLAY_FUZZY_DIFF: FuzzyDiff,
    TOPIC_REPLAY_RESULT: ReplayResult,
}
