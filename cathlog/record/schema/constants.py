"""The schema's names: versions, topics, metadata records and their keys, attachments, the
names of repeated elements. Plain strings and tuples: importing this needs no protobuf."""

from __future__ import annotations

from cathlog.constants import (
    ACTION_NAMES,
    OBS_NAMES,
    REWARD_TERMS,
    SOURCE_EXPERT,
    SOURCE_FUZZY,
    SOURCE_POLICY,
)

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

# how /camera/image messages are stored (cathlog.record.frames.FrameConfig.format)
FRAME_FORMATS: tuple[str, ...] = ("raw", "jpeg", "png", "video", "none")
