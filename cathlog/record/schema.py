"""Every message cathlog records: its topic, its protobuf schema and its Python record.

This is the one module the recorder, the reader, the converter, the analysis and the rerun
exporter share. Each topic has

* a protobuf message: foxglove's well-known schemas where one fits (so a recording opens in
  Foxglove and in ``rerun file.mcap`` with images, poses and logs visible), else a cathlog
  message of package ``cathlog.v1`` built at import time from a ``FileDescriptorProto`` (no
  ``protoc``; the package name carries the schema's major version);
* for cathlog's own messages, a frozen dataclass with ``to_proto()`` and ``from_proto()``, so a
  record reads back as the record that was written.

Times. Every record carries ``sim_time_s``, the simulation time since the episode's reset
(s). The MCAP ``log_time`` (and ``publish_time``) is the *run clock*: simulation time in ns,
where each episode's clock continues where the previous episode's ended, so log times never
go back through a file. No wall clock is ever written: two runs with the same seed write the
same data.

Frames and steps. A camera frame, a tip pose and a skeleton belong to the step whose
``log_time`` they share: step ``t`` holds the observation ``s_t`` the action was chosen on,
the action ``a_t``, and the reward, termination and truncation that followed it (LeRobot's
``observation`` / ``action`` / ``next.*`` convention); its frame is the image of ``s_t``.

Image coordinates (px): x right, y down, origin at the top-left corner of the top-left pixel
(Foxglove's image convention). Headings (deg) are measured in the image with y *up*
(counter-clockwise positive), as in the env's observation.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.CompressedVideo_pb2 import CompressedVideo
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.Point2_pb2 import Point2
from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from cathlog.constants import (
    ACTION_NAMES,
    OBS_NAMES,
    REWARD_TERMS,
    SOURCE_EXPERT,
    SOURCE_FUZZY,
    SOURCE_POLICY,
)
from cathlog.errors import RecordingError

# --- versions ------------------------------------------------------------------------------
# Bump the number when a field changes meaning or is removed (and the proto package with it);
# appending a field with a new number is compatible and needs no bump.
SCHEMA_VERSION = "cathlog.record/1"
PROTO_PACKAGE = "cathlog.v1"

# --- topics --------------------------------------------------------------------------------
TOPIC_IMAGE = "/camera/image"  # foxglove.RawImage | CompressedImage | CompressedVideo (FRAME_TYPES)
TOPIC_TIP = "/catheter/tip"  # foxglove.PoseInFrame, frame "image", px
TOPIC_SKELETON = "/catheter/skeleton"  # foxglove.ImageAnnotations: a LINE_STRIP, px
TOPIC_STEP = "/step"  # cathlog.v1.Step
TOPIC_PERCEPTION = "/perception"  # cathlog.v1.Perception
TOPIC_CORRECTION = "/expert/correction"  # cathlog.v1.ExpertCorrection
TOPIC_FUZZY = "/fuzzy/step"  # cathlog.v1.FuzzyStep
TOPIC_SUMMARY = "/episode/summary"  # cathlog.v1.EpisodeSummary
TOPIC_LOG = "/log"  # foxglove.Log
# What `cathlog replay` writes beside copies of the inputs it used (the source's own topics):
TOPIC_REPLAY_STEP = "/replay/step"  # cathlog.v1.Step, the replayed step (mode actions)
TOPIC_REPLAY_TIP = "/replay/catheter/tip"  # foxglove.PoseInFrame (actions: true tip; perception)
TOPIC_REPLAY_SUMMARY = "/replay/episode/summary"  # cathlog.v1.EpisodeSummary (actions)
TOPIC_REPLAY_PERCEPTION = "/replay/perception"  # cathlog.v1.Perception (perception)
TOPIC_REPLAY_SKELETON = "/replay/catheter/skeleton"  # foxglove.ImageAnnotations (perception)
TOPIC_REPLAY_PERCEPTION_DIFF = "/replay/perception/diff"  # cathlog.v1.PerceptionDiff
TOPIC_REPLAY_FUZZY = "/replay/fuzzy/step"  # cathlog.v1.FuzzyStep, the new controller's (correction)
TOPIC_REPLAY_FUZZY_DIFF = "/replay/fuzzy/diff"  # cathlog.v1.FuzzyDiff (correction)
TOPIC_REPLAY_RESULT = "/replay/result"  # cathlog.v1.ReplayResult, one per episode (every mode)

# --- metadata records (name -> keys); every value is a string ------------------------------
META_RECORDING = "cathlog"
KEY_SCHEMA_VERSION = "schema_version"
KEY_SEED = "seed"  # "" when none was given
KEY_PHANTOM_NAME = "phantom_name"
KEY_PHANTOM_FORMAT = "phantom_format"
KEY_PHANTOM_FILE = "phantom_file"  # the attachment's name
KEY_GIT_COMMIT = "git_commit"  # "" outside a git checkout
KEY_FILE_INDEX = "file_index"  # 0, 1, ... when a run is split into several files
KEY_EPISODES_PER_FILE = "episodes_per_file"  # "" when not split
META_VERSIONS = "versions"  # distribution name -> version ("" when not installed)
META_CONFIG = "config"
KEY_CONFIG_JSON = "json"  # the full config as JSON, keys sorted
META_NAMES = "names"  # JSON lists naming the elements of repeated fields
KEY_OBS_NAMES = "observation"
KEY_ACTION_NAMES = "action"
KEY_REWARD_TERMS = "reward_terms"
KEY_FUZZY_SETS = "fuzzy_sets"
# How the camera frames were recorded: every field of cathlog.record.frames.FrameConfig
# (format, every, key_frames, quality, key_quality, png_level, video_crf, video_preset), as
# strings. Informative: the reader decodes by each message's schema and format.
META_FRAMES = "frames"
KEY_FRAMES_FORMAT = "format"
META_RECOVERY = "cathlog.recovery"  # written by `cathlog recover` into the file it writes
# What a run is, so that the analysis groups recordings without reading their config: one
# record "run" with these keys (every value a string, "" when it does not apply).
META_RUN = "run"
KEY_RUN_KIND = "kind"  # record | train | eval | demo | replay
KEY_RUN_ALGORITHM = "algorithm"  # td3, sac, ... for train/eval; the policy for `cathlog record`
KEY_RUN_POLICY = "policy"  # heuristic | random | expert | a checkpoint's path
KEY_RUN_PHANTOM = "phantom"  # the phantom the episodes ran in (name, path or family spec)
KEY_RUN_SEED = "seed"  # the run's seed (training seed for train/eval)
KEY_RUN_TRAIN_PHANTOM = "train_phantom"  # eval: the phantom the policy was trained on
KEY_RUN_ID = "run_id"  # a stable name of the run within a study ("" outside one)
RUN_KINDS: tuple[str, ...] = ("record", "train", "eval", "demo", "replay")
# What a replay was made from: one record "replay" in the file `cathlog replay` writes.
META_REPLAY = "replay"
KEY_REPLAY_MODE = "mode"  # actions | perception | correction
KEY_REPLAY_SOURCE = "source"  # the source recording's path, as given
KEY_REPLAY_SOURCE_SHA256 = "source_sha256"  # hex SHA-256 of the source file's bytes
KEY_REPLAY_EPISODES = "episodes"  # JSON list of the episodes replayed

# distributions whose versions every recording names
VERSIONED_DISTRIBUTIONS: tuple[str, ...] = (
    "cathlog",
    "torch",
    "stable-baselines3",
    "gymnasium",
    "mcap",
    "mcap-protobuf-support",
    "foxglove-schemas-protobuf",
    "protobuf",
    "numpy",
)

# --- attachments ---------------------------------------------------------------------------
MEDIA_JSON = "application/json"
MEDIA_PNG = "image/png"
MEDIA_JPEG = "image/jpeg"
# expert pose images: "expert/<name>.png", or "expert/<name>.jpg" when frames are lossy (the
# frame config's still image codec, see cathlog.record.frames.FrameConfig.still_format)
ATTACH_EXPERT_PREFIX = "expert/"
ATTACH_PHANTOM_PREFIX = "phantoms/"  # generated anatomies: "phantoms/<name>.json", once a file

# --- names of repeated elements ------------------------------------------------------------
FUZZY_SETS: tuple[str, ...] = ("NL", "NS", "Z", "PS", "PL")
SOURCES: tuple[str, ...] = (SOURCE_POLICY, SOURCE_EXPERT, SOURCE_FUZZY)
FRAME_CAMERA = "camera"  # frame_id of /camera/image
FRAME_IMAGE = "image"  # frame_id of /catheter/tip: image px, x right, y down, z into image
DEFAULT_NAMES: dict[str, tuple[str, ...]] = {
    KEY_OBS_NAMES: OBS_NAMES,
    KEY_ACTION_NAMES: ACTION_NAMES,
    KEY_REWARD_TERMS: REWARD_TERMS,
    KEY_FUZZY_SETS: FUZZY_SETS,
}


# --- the cathlog.v1 protobuf package, built at import time ------------------------------------
_F = descriptor_pb2.FieldDescriptorProto
_SCALARS = {
    "double": _F.TYPE_DOUBLE,
    "float": _F.TYPE_FLOAT,
    "uint32": _F.TYPE_UINT32,
    "int64": _F.TYPE_INT64,
    "bool": _F.TYPE_BOOL,
    "string": _F.TYPE_STRING,
}

# message -> fields (number, name, type, repeated). Numbers never change once released;
# append new fields with new numbers.
_PROTO_SPEC: dict[str, tuple[tuple[int, str, str, bool], ...]] = {
    "Vec2": ((1, "x", "double", False), (2, "y", "double", False)),
    "NamedValue": ((1, "name", "string", False), (2, "value", "double", False)),
    "Pose2": (
        (1, "tip_px", "Vec2", False),
        (2, "heading_deg", "double", False),
        (3, "bend_offset_px", "double", False),
    ),
    "Step": (
        (1, "episode", "uint32", False),
        (2, "step", "uint32", False),
        (3, "sim_time_s", "double", False),
        (4, "observation", "float", True),
        (5, "action", "float", True),
        (6, "policy_action", "float", True),
        (7, "reward", "double", False),
        (8, "reward_terms", "NamedValue", True),
        (9, "terminated", "bool", False),
        (10, "truncated", "bool", False),
        (11, "source", "string", False),
        (12, "is_intervention", "bool", False),
        (13, "is_success", "bool", False),
        (14, "failure", "string", False),
        (15, "at_bifurcation", "bool", False),
        (16, "vessel", "string", False),
        (17, "target_distance_mm", "double", False),
        (18, "contact_force", "double", False),
    ),
    "Perception": (
        (1, "episode", "uint32", False),
        (2, "step", "uint32", False),
        (3, "sim_time_s", "double", False),
        (4, "ok", "bool", False),
        (5, "failure", "string", False),
        (6, "centerline_px", "Vec2", True),
        (7, "perceived", "Pose2", False),
        (8, "truth", "Pose2", False),
        (9, "skeleton_px", "uint32", False),
        (10, "consecutive_failures", "uint32", False),
        (11, "total_failures", "uint32", False),
        (12, "has_truth", "bool", False),
    ),
    "ExpertCorrection": (
        (1, "episode", "uint32", False),
        (2, "step", "uint32", False),
        (3, "sim_time_s", "double", False),
        (4, "bifurcation", "string", False),
        (5, "target", "Pose2", False),
        (6, "start", "Pose2", False),
        (7, "final", "Pose2", False),
        (8, "e_trans_start_mm", "double", False),
        (9, "e_rot_start_deg", "double", False),
        (10, "e_trans_final_mm", "double", False),
        (11, "e_rot_final_deg", "double", False),
        (12, "iterations", "uint32", False),
        (13, "success", "bool", False),
        (14, "outcome", "string", False),
        (15, "policy_action", "float", True),
        (16, "daughter", "string", False),
        (17, "push_mm", "double", False),
        (18, "expert", "string", False),
        (19, "pushed_mm", "double", False),
        (20, "side", "int64", False),
        (21, "side_final", "int64", False),
        (22, "encoder_start_deg", "double", False),
        (23, "encoder_final_deg", "double", False),
        # who designated the pose and how (appended for issue 24; absent in older files)
        (24, "designated_by", "string", False),
        (25, "designation", "string", False),
        (26, "candidate", "int64", False),
        (27, "candidates", "ExpertCandidate", True),
        (28, "decision_wall_s", "double", False),
        (29, "view", "string", False),
    ),
    "ExpertCandidate": (
        (1, "number", "uint32", False),
        (2, "pose", "Pose2", False),
        (3, "daughter", "string", False),
        (4, "theta_deg", "double", False),
        (5, "side", "int64", False),
    ),
    "FuzzyStep": (
        (1, "episode", "uint32", False),
        (2, "step", "uint32", False),
        (3, "iteration", "uint32", False),
        (4, "sim_time_s", "double", False),
        (5, "e_trans_mm", "double", False),
        (6, "e_rot_deg", "double", False),
        (7, "membership_trans", "double", True),
        (8, "membership_rot", "double", True),
        (9, "rule_activation", "double", True),
        (10, "translation", "double", False),
        (11, "rotation", "double", False),
        (12, "pose", "Pose2", False),
        (13, "fuzzy_rotation_deg", "double", False),
        (14, "encoder_deg", "double", False),
        (15, "side_estimate", "int64", False),
    ),
    "BifurcationError": (
        (1, "bifurcation", "string", False),
        (2, "e_trans_mm", "double", False),
        (3, "e_rot_deg", "double", False),
        (4, "kind", "string", False),
        (5, "e_trans_px", "double", False),
        (6, "e_rot_px", "double", False),
        (7, "step", "uint32", False),
        (8, "sim_time_s", "double", False),
        (9, "entered", "string", False),
        (10, "daughter", "string", False),
        (11, "intended", "bool", False),
        (12, "source", "string", False),
        (13, "compare_at", "string", False),
        (14, "target", "Pose2", False),
        (15, "actual", "Pose2", False),
    ),
    "EpisodeSummary": (
        (1, "episode", "uint32", False),
        (2, "length", "uint32", False),
        (3, "episode_return", "double", False),
        (4, "success", "bool", False),
        (5, "sim_time_s", "double", False),
        (6, "failure", "string", False),
        (7, "interventions", "uint32", False),
        (8, "corrections", "uint32", False),
        (9, "bifurcation_errors", "BifurcationError", True),
        (10, "seed", "int64", False),
        (11, "has_seed", "bool", False),
        (12, "final_observation", "float", True),
        (13, "target_distance_mm", "double", False),
        (14, "phantom", "string", False),
        (15, "phantom_sha256", "string", False),
        (16, "phantom_family", "string", False),
        (17, "phantom_seed", "int64", False),
        (18, "phantom_attempt", "int64", False),
        (19, "phantom_generator", "string", False),
    ),
    "ReplayResult": (
        (1, "episode", "uint32", False),
        (2, "mode", "string", False),
        (3, "verdict", "string", False),
        (4, "first_step", "int64", False),
        (5, "first_field", "string", False),
        (6, "recorded", "string", False),
        (7, "replayed", "string", False),
        (8, "difference", "double", False),
        (9, "compared", "uint32", False),
        (10, "differing", "uint32", False),
        (11, "stats", "NamedValue", True),
        (12, "sim_time_s", "double", False),
    ),
    "PerceptionDiff": (
        (1, "episode", "uint32", False),
        (2, "step", "uint32", False),
        (3, "sim_time_s", "double", False),
        (4, "ok", "bool", False),
        (5, "recorded_ok", "bool", False),
        (6, "has_recorded", "bool", False),
        (7, "has_truth", "bool", False),
        (8, "identical", "bool", False),
        (9, "tip_error_px", "double", False),
        (10, "bend_offset_error_px", "double", False),
        (11, "tip_error_truth_px", "double", False),
        (12, "bend_offset_error_truth_px", "double", False),
        (13, "recorded_tip_error_truth_px", "double", False),
        (14, "recorded_bend_offset_error_truth_px", "double", False),
    ),
    "FuzzyDiff": (
        (1, "episode", "uint32", False),
        (2, "step", "uint32", False),
        (3, "iteration", "uint32", False),
        (4, "sim_time_s", "double", False),
        (5, "e_trans_mm", "double", False),
        (6, "e_rot_deg", "double", False),
        (7, "recorded_translation_mm", "double", False),
        (8, "recorded_rotation_deg", "double", False),
        (9, "translation_mm", "double", False),
        (10, "rotation_deg", "double", False),
        (11, "translation_diff_mm", "double", False),
        (12, "rotation_diff_deg", "double", False),
        (13, "membership_diff", "double", False),
        (14, "differs", "bool", False),
    ),
}


def _build_proto_classes() -> dict[str, type]:
    fdp = descriptor_pb2.FileDescriptorProto(
        name="cathlog/v1/record.proto", package=PROTO_PACKAGE, syntax="proto3"
    )
    for message_name, fields in _PROTO_SPEC.items():
        message = fdp.message_type.add(name=message_name)
        for number, name, type_name, repeated in fields:
            f = message.field.add(name=name, number=number)
            f.label = _F.LABEL_REPEATED if repeated else _F.LABEL_OPTIONAL
            if type_name in _SCALARS:
                f.type = _SCALARS[type_name]
            else:
                f.type = _F.TYPE_MESSAGE
                f.type_name = f".{PROTO_PACKAGE}.{type_name}"
    pool = descriptor_pool.DescriptorPool()
    pool.Add(fdp)
    return {
        name: message_factory.GetMessageClass(pool.FindMessageTypeByName(f"{PROTO_PACKAGE}.{name}"))
        for name in _PROTO_SPEC
    }


PROTO: dict[str, type] = _build_proto_classes()
Vec2Proto = PROTO["Vec2"]
Pose2Proto = PROTO["Pose2"]
StepProto = PROTO["Step"]
PerceptionProto = PROTO["Perception"]
ExpertCorrectionProto = PROTO["ExpertCorrection"]
FuzzyStepProto = PROTO["FuzzyStep"]
EpisodeSummaryProto = PROTO["EpisodeSummary"]
ReplayResultProto = PROTO["ReplayResult"]
PerceptionDiffProto = PROTO["PerceptionDiff"]
FuzzyDiffProto = PROTO["FuzzyDiff"]

# frame format -> protobuf class of /camera/image ("none" registers the channel, writes nothing)
FRAME_FORMATS: tuple[str, ...] = ("raw", "jpeg", "png", "video", "none")
FRAME_TYPES: dict[str, type] = {
    "raw": RawImage,
    "jpeg": CompressedImage,
    "png": CompressedImage,
    "video": CompressedVideo,
    "none": RawImage,
}
VIDEO_FORMAT = "h264"  # CompressedVideo.format: Annex B access units, an IDR with SPS and PPS

# topic -> protobuf class of its messages (frames raw: FRAME_TYPES for the others): what the
# writer registers and the reader expects
TOPIC_TYPES: dict[str, type] = {
    TOPIC_IMAGE: RawImage,
    TOPIC_TIP: PoseInFrame,
    TOPIC_SKELETON: ImageAnnotations,
    TOPIC_STEP: StepProto,
    TOPIC_PERCEPTION: PerceptionProto,
    TOPIC_CORRECTION: ExpertCorrectionProto,
    TOPIC_FUZZY: FuzzyStepProto,
    TOPIC_SUMMARY: EpisodeSummaryProto,
    TOPIC_LOG: Log,
}
TOPICS: tuple[str, ...] = tuple(TOPIC_TYPES)
# replay topic -> protobuf class: registered only in the files `cathlog replay` writes
REPLAY_TOPIC_TYPES: dict[str, type] = {
    TOPIC_REPLAY_STEP: StepProto,
    TOPIC_REPLAY_TIP: PoseInFrame,
    TOPIC_REPLAY_SUMMARY: EpisodeSummaryProto,
    TOPIC_REPLAY_PERCEPTION: PerceptionProto,
    TOPIC_REPLAY_SKELETON: ImageAnnotations,
    TOPIC_REPLAY_PERCEPTION_DIFF: PerceptionDiffProto,
    TOPIC_REPLAY_FUZZY: FuzzyStepProto,
    TOPIC_REPLAY_FUZZY_DIFF: FuzzyDiffProto,
    TOPIC_REPLAY_RESULT: ReplayResultProto,
}


def topic_types(frame_format: str = "raw") -> dict[str, type]:
    """``TOPIC_TYPES`` with the /camera/image class of ``frame_format`` (``FRAME_FORMATS``)."""
    return {**TOPIC_TYPES, TOPIC_IMAGE: FRAME_TYPES[frame_format]}


# --- Python records -------------------------------------------------------------------------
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


# --- foxglove messages ----------------------------------------------------------------------
def _timestamp(msg: Any, log_time_ns: int) -> None:
    msg.timestamp.FromNanoseconds(log_time_ns)


def check_image(image: np.ndarray) -> np.ndarray:
    """A camera frame as recorded: C-contiguous uint8, (H, W) (mono8) or (H, W, 3) (rgb8)."""
    image = np.asarray(image)
    if (
        image.dtype != np.uint8
        or image.ndim not in (2, 3)
        or (image.ndim == 3 and image.shape[2] != 3)
    ):
        raise RecordingError(
            f"camera frame of dtype {image.dtype} and shape {image.shape} cannot be recorded; "
            "expected uint8 of shape (H, W) (mono8) or (H, W, 3) (rgb8)"
        )
    return np.ascontiguousarray(image)


def _image_header(image: np.ndarray, log_time_ns: int) -> RawImage:
    """The RawImage of a checked frame without its pixels and frame id."""
    height, width = image.shape[:2]
    channels = 1 if image.ndim == 2 else 3
    msg = RawImage(
        width=width,
        height=height,
        encoding="mono8" if channels == 1 else "rgb8",
        step=width * channels,
    )
    _timestamp(msg, log_time_ns)
    return msg


def image_message(image: np.ndarray, log_time_ns: int) -> RawImage:
    """A foxglove.RawImage of a uint8 frame: (H, W) as mono8, (H, W, 3) as rgb8."""
    image = check_image(image)
    msg = _image_header(image, log_time_ns)
    msg.frame_id, msg.data = FRAME_CAMERA, image.tobytes()
    return msg


_DATA_TAG = bytes([RawImage.DESCRIPTOR.fields_by_name["data"].number << 3 | 2])  # length-delimited
_FRAME_ID = RawImage(frame_id=FRAME_CAMERA).SerializeToString()


def _varint(n: int) -> bytes:
    out = bytearray()
    while n > 0x7F:
        out.append(n & 0x7F | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def image_bytes(image: np.ndarray, log_time_ns: int) -> bytes:
    """``image_message(image, log_time_ns).SerializeToString()``, the pixels copied once.

    Building the message and serialising it copies the pixels (691 KB a frame) more than
    once. Protobuf writes fields in number order and only ``frame_id`` (7) comes after
    ``data`` (6), so the same bytes are: the other fields, ``data`` (tag, length, pixels), then
    ``frame_id``.
    """
    image = check_image(image)
    if not image.size:  # proto3 writes no empty field
        return image_message(image, log_time_ns).SerializeToString()
    head = _image_header(image, log_time_ns).SerializeToString()
    pixels = memoryview(image).cast("B")
    return b"".join((head, _DATA_TAG, _varint(pixels.nbytes), pixels, _FRAME_ID))


def image_from_message(msg: RawImage) -> np.ndarray:
    """The frame of a mono8 / rgb8 foxglove.RawImage: uint8, (H, W) or (H, W, 3)."""
    channels = {"mono8": 1, "8UC1": 1, "rgb8": 3}.get(msg.encoding)
    if channels is None:
        raise RecordingError(
            f"camera frame encoding {msg.encoding!r} is not supported; expected mono8 or rgb8"
        )
    rows = np.frombuffer(msg.data, dtype=np.uint8).reshape(msg.height, msg.step)
    image = rows[:, : msg.width * channels]
    return image if channels == 1 else image.reshape(msg.height, msg.width, 3)


def compressed_image_bytes(data: bytes, image_format: str, log_time_ns: int) -> bytes:
    """A serialised foxglove.CompressedImage of encoded ``data`` ("jpeg" or "png")."""
    msg = CompressedImage(frame_id=FRAME_CAMERA, data=data, format=image_format)
    _timestamp(msg, log_time_ns)
    return msg.SerializeToString()


def compressed_video_bytes(data: bytes, log_time_ns: int) -> bytes:
    """A serialised foxglove.CompressedVideo of one H.264 access unit (Annex B)."""
    msg = CompressedVideo(frame_id=FRAME_CAMERA, data=data, format=VIDEO_FORMAT)
    _timestamp(msg, log_time_ns)
    return msg.SerializeToString()


def tip_message(tip_px: Sequence[float], heading_deg: float, log_time_ns: int) -> PoseInFrame:
    """A foxglove.PoseInFrame of the tip in frame ``image`` (px; x right, y down, z in).

    A heading θ measured with y up is a rotation of -θ about the frame's z (into the image).
    """
    msg = PoseInFrame(frame_id=FRAME_IMAGE)
    _timestamp(msg, log_time_ns)
    msg.pose.position.x, msg.pose.position.y = float(tip_px[0]), float(tip_px[1])
    half = -math.radians(heading_deg) / 2.0
    msg.pose.orientation.z, msg.pose.orientation.w = math.sin(half), math.cos(half)
    return msg


def skeleton_message(points_px: np.ndarray, log_time_ns: int) -> ImageAnnotations:
    """A foxglove.ImageAnnotations holding the skeleton as one LINE_STRIP ((N, 2) px)."""
    points = np.asarray(points_px, dtype=np.float64).reshape(-1, 2)
    line = PointsAnnotation(
        type=PointsAnnotation.LINE_STRIP,
        points=[Point2(x=float(x), y=float(y)) for x, y in points],
        outline_color=Color(r=1.0, g=0.6, b=0.0, a=1.0),
        thickness=2.0,
    )
    _timestamp(line, log_time_ns)
    msg = ImageAnnotations(points=[line])
    _timestamp(msg, log_time_ns)
    return msg


LOG_LEVELS: dict[str, int] = {
    "debug": Log.DEBUG,
    "info": Log.INFO,
    "warning": Log.WARNING,
    "error": Log.ERROR,
    "fatal": Log.FATAL,
}


def log_message(text: str, level: str, log_time_ns: int, name: str = "cathlog") -> Log:
    """A foxglove.Log; ``level`` is one of ``LOG_LEVELS``."""
    if level not in LOG_LEVELS:
        raise RecordingError(f"log level {level!r} is not one of {tuple(LOG_LEVELS)}")
    msg = Log(level=LOG_LEVELS[level], message=text, name=name)
    _timestamp(msg, log_time_ns)
    return msg
