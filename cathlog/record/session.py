"""A recording session: run a policy in a phantom and record every episode to MCAP.

The library behind ``cathlog record`` (:mod:`cathlog.commands.record`), and the recording API
that training, evaluation, the study and the demo use (:func:`run_phantom_file`,
:func:`phantom_file`). :func:`run` writes ``OUT/run.mcap`` (or ``OUT/run-NNNNN.mcap`` with
``--episodes-per-file``) and ``OUT/record-config.json``, shows progress, and returns the
numbers of the one-line summary: episodes, successes, bytes, path. Episodes count from 0;
episode ``i`` is reset with seed ``seed + i``, as in ``cathlog sim``.
``--frames training|raw|jpeg|png|video|none`` (and ``--frame-every``, the qualities) choose
how frames are stored (:mod:`cathlog.record.frames`); ``training``, the default, is what
``cathlog train`` records. ``--fast`` lets an episode's end wait only for the previous episode
to be in the file.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Literal

import cathlog.sim
from cathlog import constants as K
from cathlog.control.crossing import CrossingConfig, MeasureCrossings
from cathlog.control.demonstrator import make_demonstrator
from cathlog.control.eil import ExpertInTheLoop, loop_config_sections
from cathlog.control.human import HumanExpert
from cathlog.control.policies import Policy
from cathlog.control.rollout import POLICIES, make_policy, run_episode
from cathlog.errors import ConfigError
from cathlog.progress import progress as progress_bar
from cathlog.record import schema as s
from cathlog.record.frames import VIDEO_PRESETS, FrameConfig
from cathlog.record.wrapper import RecordEpisodes
from cathlog.record.writer import Recorder
from cathlog.sim.catalog import load_phantom
from cathlog.sim.env import BifurcationNavEnv
from cathlog.sim.families import is_family, phantom_label

# (policy name or PATH.zip, env, seed) -> the policy; cathlog.train.policy.make_policy also
# loads checkpoints (record does not depend on training: the caller passes it)
PolicyLoader = Callable[[str, object, int], Policy]

EXPERTS = ("oracle", "human")
# --frames: "training" is FrameConfig.TRAINING (as `cathlog train` records), then the formats
FRAME_CHOICES = ("training", *s.FRAME_FORMATS)
RUN_FILE = "run.mcap"
CONFIG_FILE = "record-config.json"


@dataclass(frozen=True)
class RecordConfig:
    # heuristic | random (scripted) | expert (the demonstrator with expert corrections at
    # junctions) | PATH.zip (a stable-baselines3 checkpoint)
    policy: str = "heuristic"
    # with --policy expert: the scripted oracle designates the poses, or a person at the
    # terminal (human)
    expert: Literal["oracle", "human"] = "oracle"
    episodes: int = 10  # how many episodes to record (numbered from 0)
    phantom: str = K.DEFAULT_PHANTOM  # built-in name, JSON path or family:NAME[?pool=N]
    # the observation's fields: paper12 (the paper's 12) or route (+ the route to the target,
    # docs/observation.md); --policy route-heuristic needs route
    observation: str = field(default=K.OBS_PAPER12, metadata={"choices": tuple(K.OBS_VERSIONS)})
    seed: int = 0  # episode i (from 0) is reset with seed + i
    out: str = ""  # run folder; "" = recordings/record-<policy>-<phantom>-seed<seed>
    overwrite: bool = False  # replace an existing recording in the folder
    frame_every: int = 1  # record the camera frame every N-th state; 0 = no frames
    episodes_per_file: int = 0  # 0 = one file; N = a new run-NNNNN.mcap every N episodes
    # MCAP chunk compression: auto (none with raw frames, else zstd) | none | zstd | lz4
    compression: Literal["auto", "none", "zstd", "lz4"] = "auto"
    # how frames are stored: training (what `cathlog train` records: JPEG q40, the frames at
    # corrections and episode ends q75, ~30 kB a step), raw (RawImage, lossless, 691 kB a
    # frame; what a bit-exact `cathlog replay --mode perception` needs), jpeg / png
    # (CompressedImage), video (H.264 CompressedVideo), none
    frames: str = field(default="training", metadata={"choices": FRAME_CHOICES})
    jpeg_quality: int = FrameConfig.quality  # with --frames jpeg: JPEG quality, 1-100
    # with --frames jpeg: JPEG quality of the frames at corrections and episode ends and of the
    # expert images
    key_quality: int = FrameConfig.key_quality
    png_level: int = FrameConfig.png_level  # PNG compression level, 0-9
    video_crf: int = FrameConfig.video_crf  # H.264 constant rate factor, 0-51
    video_preset: str = field(  # x264 preset
        default=FrameConfig.video_preset, metadata={"choices": VIDEO_PRESETS}
    )
    key_frames: bool = True  # keep the frames at corrections and episode ends beyond --frame-every
    # an episode's end waits only for the previous episode to be in the file (a crash of the
    # writer process may then lose two episodes, not one)
    fast: bool = False
    # the deviation from the expert pose at each junction crossing (cathlog.control.crossing):
    # compared at the expert's "designated" point, at the "last_state" before it, or "off"
    bifurcation_error: Literal["designated", "last_state", "off"] = "designated"

    def __post_init__(self) -> None:
        if self.policy not in (*POLICIES, "expert") and not self.policy.endswith(".zip"):
            raise ConfigError(
                f"--policy must be one of {', '.join(POLICIES)}, expert or the path of a "
                f"stable-baselines3 .zip checkpoint, got {self.policy!r}"
            )
        if self.expert not in EXPERTS:
            raise ConfigError(f"--expert must be one of {', '.join(EXPERTS)}, got {self.expert!r}")
        if self.episodes < 1:
            raise ConfigError(f"--episodes must be >= 1, got {self.episodes}")
        if self.frame_every < 0:
            raise ConfigError(f"--frame-every must be >= 0 (0: no frames), got {self.frame_every}")
        if self.episodes_per_file < 0:
            raise ConfigError(f"--episodes-per-file must be >= 0, got {self.episodes_per_file}")
        if self.bifurcation_error not in ("designated", "last_state", "off"):
            raise ConfigError(
                "--bifurcation-error must be designated, last_state or off, got "
                f"{self.bifurcation_error!r}"
            )
        if self.compression not in ("auto", "none", "zstd", "lz4"):
            raise ConfigError(
                f"--compression must be auto, none, zstd or lz4, got {self.compression!r}"
            )
        if self.frames == "training" and (
            self.jpeg_quality != FrameConfig.quality or self.key_quality != FrameConfig.key_quality
        ):
            raise ConfigError(
                "--jpeg-quality and --key-quality set the qualities of --frames jpeg; --frames "
                f"training is JPEG q{FrameConfig.TRAINING.quality} with key frames "
                f"q{FrameConfig.TRAINING.key_quality}: pass --frames jpeg to choose them"
            )
        _ = self.frame_config  # refuses a bad --frames, --jpeg-quality, ... naming the flag

    @property
    def frame_config(self) -> FrameConfig:
        if self.frames == "training":
            return replace(FrameConfig.TRAINING, every=self.frame_every, key_frames=self.key_frames)
        return FrameConfig(
            format=self.frames,
            every=self.frame_every,
            key_frames=self.key_frames,
            quality=self.jpeg_quality,
            key_quality=self.key_quality,
            png_level=self.png_level,
            video_crf=self.video_crf,
            video_preset=self.video_preset,
        )

    @property
    def out_dir(self) -> Path:
        name = phantom_label(self.phantom)
        policy = Path(self.policy).stem
        return Path(self.out or f"recordings/record-{policy}-{name}-seed{self.seed}")

    @property
    def chunk_compression(self) -> str:
        # Sensor noise leaves raw 960x720 frames ~67% of their size under zstd at ~3 ms each,
        # more than an env step: store raw frames uncompressed, compress everything else
        # (JPEG, PNG and H.264 data is small and compressed already).
        if self.compression == "auto":
            frames = self.frame_config
            return "none" if frames.format == "raw" and frames.recorded else "zstd"
        return self.compression


def run_phantom_file(phantom: str) -> Path | None:
    """The file to attach to a run's recording for a ``--phantom`` argument; None for an
    anatomy family (each episode's anatomy is attached with the episode instead)."""
    return None if is_family(phantom) else phantom_file(load_phantom(phantom).path)


def phantom_file(phantom_path: str) -> Path | None:
    """The file a loaded phantom came from (built-ins live beside cathlog.sim)."""
    if phantom_path.startswith("builtin:"):
        return Path(cathlog.sim.__file__).parent / "phantoms" / f"{phantom_path[8:]}.json"
    path = Path(phantom_path)
    return path if path.is_file() else None


def run(
    config: RecordConfig, progress: bool = True, load_policy: PolicyLoader = make_policy
) -> dict[str, object]:
    """Record ``config.episodes`` episodes; returns the one-line summary's numbers.
    ``load_policy`` makes the policy from ``config.policy``: the scripted ones by default;
    pass :func:`cathlog.train.policy.make_policy` to record a checkpoint's (``PATH.zip``)."""
    env = BifurcationNavEnv(phantom=config.phantom, observation=config.observation)
    out = config.out_dir
    split = config.episodes_per_file or None
    path = out if split else out / RUN_FILE
    acting, policy = _acting(config, env, out, load_policy)
    full_config = {"record": asdict(config), "env": asdict(env.config), **_loop_config(acting)}
    # a checkpoint's policy names the algorithm `cathlog train` wrote into it (the learner for
    # plain SB3)
    algorithm = getattr(policy, "algorithm", config.policy)
    recorder = Recorder(
        path,
        config=full_config,
        seed=config.seed,
        run={
            s.KEY_RUN_KIND: "record",
            s.KEY_RUN_ALGORITHM: algorithm,
            s.KEY_RUN_POLICY: config.policy,
            s.KEY_RUN_PHANTOM: config.phantom,
        },
        phantom=phantom_file(env.phantom.path),
        overwrite=config.overwrite,
        episodes_per_file=split,
        compression=config.chunk_compression,
        frames=config.frame_config,
        fast=config.fast,
    )
    successes = 0
    with recorder:
        if config.bifurcation_error != "off":
            acting = MeasureCrossings(acting, CrossingConfig(compare_at=config.bifurcation_error))
        # recorded outside any expert wrapper: the step records the policy's proposal and
        # what was executed instead
        wrapped = RecordEpisodes(acting, recorder)  # frames as config.frame_config says
        quiet = not progress or (config.expert == "human" and config.policy == "expert")
        bar = progress_bar(range(config.episodes), desc="record", unit="ep", disable=quiet)
        for i in bar:
            result = run_episode(wrapped, policy, i, config.seed + i)
            successes += result.success
            bar.set_postfix(success=f"{successes}/{i + 1}")
    (out / CONFIG_FILE).write_text(json.dumps(full_config, indent=2, default=str) + "\n")
    size = sum(p.stat().st_size for p in recorder.paths)
    return {
        "episodes": config.episodes,
        "successes": successes,
        "bytes": size,
        "path": str(path),
    }


def _acting(config: RecordConfig, env, out: Path, load_policy: PolicyLoader):
    """(env the policy acts in, policy): the expert demonstrator wraps the env in the
    expert-in-the-loop corrections; the other policies act on the env itself."""
    if config.policy != "expert":
        return env, load_policy(config.policy, env, config.seed)
    expert = None
    if config.expert == "human":
        expert = HumanExpert(input=sys.stdin, output=sys.stdout, image_dir=out / "human")
    return make_demonstrator(env, expert=expert)


def _loop_config(acting) -> dict[str, object]:
    """The expert-in-the-loop wrapper's sections, when there is one."""
    if not isinstance(acting, ExpertInTheLoop):
        return {}
    return loop_config_sections(acting.config, acting.loop)
