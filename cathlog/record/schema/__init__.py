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

from cathlog.record.schema.constants import (  # noqa: F401
    ATTACH_EXPERT_PREFIX,
    ATTACH_PHANTOM_PREFIX,
    DEFAULT_NAMES,
    FRAME_CAMERA,
    FRAME_FORMATS,
    FRAME_IMAGE,
    FUZZY_SETS,
    KEY_ACTION_NAMES,
    KEY_CONFIG_JSON,
    KEY_EPISODES_PER_FILE,
    KEY_FILE_INDEX,
    KEY_FRAMES_FORMAT,
    KEY_FUZZY_SETS,
    KEY_GIT_COMMIT,
    KEY_OBS_NAMES,
    KEY_PHANTOM_FILE,
    KEY_PHANTOM_FORMAT,
    KEY_PHANTOM_NAME,
    KEY_REPLAY_EPISODES,
    KEY_REPLAY_MODE,
    KEY_REPLAY_SOURCE,
    KEY_REPLAY_SOURCE_SHA256,
    KEY_REWARD_TERMS,
    KEY_RUN_ALGORITHM,
    KEY_RUN_ID,
    KEY_RUN_KIND,
    KEY_RUN_PHANTOM,
    KEY_RUN_POLICY,
    KEY_RUN_SEED,
    KEY_RUN_TRAIN_PHANTOM,
    KEY_SCHEMA_VERSION,
    KEY_SEED,
    MEDIA_JPEG,
    MEDIA_JSON,
    MEDIA_PNG,
    META_CONFIG,
    META_FRAMES,
    META_NAMES,
    META_RECORDING,
    META_RECOVERY,
    META_REPLAY,
    META_RUN,
    META_VERSIONS,
    PROTO_PACKAGE,
    RUN_KINDS,
    SCHEMA_VERSION,
    SOURCES,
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
    VERSIONED_DISTRIBUTIONS,
)

# the foxglove helpers, and foxglove's well-known messages by the names the schema gave them
from cathlog.record.schema.foxglove import (  # noqa: F401
    LOG_LEVELS,
    Color,
    CompressedImage,
    CompressedVideo,
    ImageAnnotations,
    Log,
    Point2,
    PointsAnnotation,
    PoseInFrame,
    RawImage,
    check_image,
    compressed_image_bytes,
    compressed_video_bytes,
    image_bytes,
    image_from_message,
    image_message,
    log_message,
    skeleton_message,
    tip_message,
)
from cathlog.record.schema.proto import (  # noqa: F401
    FRAME_TYPES,
    PROTO,
    REPLAY_TOPIC_TYPES,
    TOPIC_TYPES,
    TOPICS,
    VIDEO_FORMAT,
    EpisodeSummaryProto,
    ExpertCorrectionProto,
    FuzzyDiffProto,
    FuzzyStepProto,
    PerceptionDiffProto,
    PerceptionProto,
    Pose2Proto,
    ReplayResultProto,
    StepProto,
    Vec2Proto,
    topic_types,
)
from cathlog.record.schema.records import (  # noqa: F401
    ERROR_CORRECTION,
    ERROR_CROSSING,
    ERROR_KINDS,
    RECORD_TYPES,
    REPLAY_RECORD_TYPES,
    REPLAY_VERDICTS,
    BifurcationError,
    EpisodeSummary,
    ExpertCandidate,
    ExpertCorrection,
    FuzzyDiff,
    FuzzyStep,
    Perception,
    PerceptionDiff,
    Pose2,
    ReplayResult,
    Step,
)
