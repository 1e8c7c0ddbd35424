"""The ``cathlog.v1`` protobuf package, built at import time from a ``FileDescriptorProto`` (no
``protoc``), and the protobuf class of every topic."""

from __future__ import annotations

from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.CompressedVideo_pb2 import CompressedVideo
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from cathlog.record.schema.constants import (
    PROTO_PACKAGE,
    TOPIC_CORRECTION,
    TOPIC_FUZZY,
    TOPIC_IMAGE,
    TOPIC_LOG,
    TOPIC_PERCEPTION,
    TOPIC_REPLAY_FUZZY,
    TOPIC_REPLAY_FUZZY_DIFF,
    TOPIC_REPLAY_PERCEPTION,
    TOPIC_REPLAY_PERCEPTION_DIFF,
    TOPIC_REPLAY_RESULT,
    TOPIC_REPLAY_SKELETON,
    TOPIC_REPLAY_STEP,
    TOPIC_REPLAY_SUMMARY,
    TOPIC_REPLAY_TIP,
    TOPIC_SKELETON,
    TOPIC_STEP,
    TOPIC_SUMMARY,
    TOPIC_TIP,
)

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

# frame format (FRAME_FORMATS) -> protobuf class of /camera/image ("none" registers the
# channel, writes nothing)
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
