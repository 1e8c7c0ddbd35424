"""``cathlog record``: run a scripted policy in a phantom and record every episode to MCAP.

::

    cathlog record --policy heuristic --episodes 20 --phantom renal --seed 0 --out recordings/r

writes ``OUT/run.mcap`` (or ``OUT/run-NNNNN.mcap`` with ``--episodes-per-file``) and
``OUT/record-config.json``, shows progress, and ends with one line: episodes, success rate,
file size, path. Episode ``i`` is reset with seed ``seed + i``, as in ``cathlog sim``.
``--frames raw|jpeg|png|video|none`` (and ``--frame-every``, the qualities) choose how
frames are stored (:mod:`cathlog.record.frames`); ``--fast`` lets an episode's end wait only
for the previous episode to be in the file.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass
from pathlib import Path

from cathlog import constants as K
from cathlog.control.rollout import POLICIES
from cathlog.errors import ConfigError
from cathlog.record.frames import VIDEO_PRESETS, FrameConfig
from cathlog.record.schema import FRAME_FORMATS

EXPERTS = ("oracle", "human")
RUN_FILE = "run.mcap"
CONFIG_FILE = "record-config.json"


@dataclass(frozen=True)
class RecordConfig:
    policy: str = "heuristic"  # heuristic | random | expert | PATH.zip
    expert: str = "oracle"  # with --policy expert: who designates the poses (oracle | human)
    episodes: int = 10  # how many episodes to record
    phantom: str = K.DEFAULT_PHANTOM  # built-in name, cathlog.phantom/1 path or family:NAME
    seed: int = 0  # episode i is reset with seed + i
    out: str = ""  # run folder; "" = recordings/record-<policy>-<phantom>-seed<seed>
    overwrite: bool = False  # replace an existing recording in the folder
    frame_every: int = 1  # record the camera frame every N-th state; 0 = no frames
    episodes_per_file: int = 0  # 0 = one file; N = a new run-NNNNN.mcap every N episodes
    compression: str = "auto"  # auto (none with raw frames, else zstd) | none | zstd | lz4
    frames: str = "raw"  # raw | jpeg | png | video | none: how frames are stored
    jpeg_quality: int = FrameConfig.quality  # JPEG quality of the frames, 1-100
    key_quality: int = FrameConfig.key_quality  # JPEG quality of key frames, expert images
    png_level: int = FrameConfig.png_level  # PNG compression level, 0-9
    video_crf: int = FrameConfig.video_crf  # H.264 constant rate factor, 0-51
    video_preset: str = FrameConfig.video_preset  # x264 preset
    key_frames: bool = True  # keep the frames at corrections and episode ends whole
    fast: bool = False  # an episode's end waits for the previous episode only
    # the deviation from the expert pose at each junction crossing (cathlog.control.crossing):
    # compared at the expert's "designated" point, at the "last_state" before it, or "off"
    bifurcation_error: str = "designated"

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
        _ = self.frame_config  # refuses a bad --frames, --jpeg-quality, ... naming the flag

    @property
    def frame_config(self) -> FrameConfig:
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
        from cathlog.sim.families import phantom_label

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


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = RecordConfig()
    parser.add_argument(
        "--policy",
        default=d.policy,
        help=f"{' | '.join(POLICIES)} | expert (the demonstrator with expert corrections at "
        "junctions) | PATH.zip (a stable-baselines3 checkpoint)",
    )
    parser.add_argument(
        "--expert",
        default=d.expert,
        choices=EXPERTS,
        help="with --policy expert: the scripted oracle, or a person at the terminal (human)",
    )
    parser.add_argument("--episodes", type=int, default=d.episodes, help="episodes to record")
    parser.add_argument(
        "--phantom", default=d.phantom, help="built-in name, JSON path or family:NAME[?pool=N]"
    )
    parser.add_argument("--seed", type=int, default=d.seed, help="episode i uses seed+i")
    parser.add_argument("--out", default=d.out, help="run folder (default: under recordings/)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing recording")
    parser.add_argument(
        "--frame-every", type=int, default=d.frame_every, help="frame every N states; 0: none"
    )
    parser.add_argument(
        "--episodes-per-file", type=int, default=d.episodes_per_file, help="0: one file"
    )
    parser.add_argument(
        "--compression", default=d.compression, help="auto | none | zstd | lz4 (MCAP chunks)"
    )
    parser.add_argument(
        "--frames",
        default=d.frames,
        choices=FRAME_FORMATS,
        help="how frames are stored: raw (RawImage), jpeg / png (CompressedImage), video "
        "(H.264 CompressedVideo), none (default: %(default)s)",
    )
    parser.add_argument(
        "--jpeg-quality", type=int, default=d.jpeg_quality, help="JPEG quality 1-100 (%(default)s)"
    )
    parser.add_argument(
        "--key-quality",
        type=int,
        default=d.key_quality,
        help="JPEG quality of the frames at corrections and episode ends (%(default)s)",
    )
    parser.add_argument(
        "--png-level", type=int, default=d.png_level, help="PNG level 0-9 (%(default)s)"
    )
    parser.add_argument(
        "--video-crf", type=int, default=d.video_crf, help="H.264 CRF 0-51 (%(default)s)"
    )
    parser.add_argument(
        "--video-preset", default=d.video_preset, choices=VIDEO_PRESETS, help="x264 preset"
    )
    parser.add_argument(
        "--no-key-frames",
        action="store_true",
        help="do not add the frames at corrections and episode ends beyond --frame-every",
    )
    parser.add_argument(
        "--fast",
        action="store_true",
        help="an episode's end waits only for the previous episode to be in the file (a "
        "crash of the writer process may then lose two episodes, not one)",
    )
    parser.add_argument(
        "--bifurcation-error",
        default=d.bifurcation_error,
        choices=("designated", "last_state", "off"),
        help="measure the deviation from the expert pose at each junction crossing, at the "
        "expert's designated point (default) or at the last state before it; off: do not",
    )


def run_phantom_file(phantom: str) -> Path | None:
    """The file to attach to a run's recording for a ``--phantom`` argument; None for an
    anatomy family (each episode's anatomy is attached with the episode instead)."""
    from cathlog.sim.families import is_family
    from cathlog.sim.phantom import load_phantom

    return None if is_family(phantom) else phantom_file(load_phantom(phantom).path)


def phantom_file(phantom_path: str) -> Path | None:
    """The file a loaded phantom came from (built-ins live beside cathlog.sim)."""
    if phantom_path.startswith("builtin:"):
        import cathlog.sim

        return Path(cathlog.sim.__file__).parent / "phantoms" / f"{phantom_path[8:]}.json"
    path = Path(phantom_path)
    return path if path.is_file() else None


def run(config: RecordConfig, progress: bool = True) -> dict[str, object]:
    """Record ``config.episodes`` episodes; returns the one-line summary's numbers."""
    from cathlog.control.rollout import run_episode
    from cathlog.progress import progress as progress_bar
    from cathlog.record import schema as s
    from cathlog.record.wrapper import RecordEpisodes
    from cathlog.record.writer import Recorder
    from cathlog.sim.env import BifurcationNavEnv

    env = BifurcationNavEnv(phantom=config.phantom)
    out = config.out_dir
    split = config.episodes_per_file or None
    path = out if split else out / RUN_FILE
    acting, policy = _acting(config, env, out)
    full_config = {"record": asdict(config), "env": asdict(env.config), **_loop_config(acting)}
    algorithm = config.policy
    if config.policy.endswith(".zip"):
        from cathlog.train.checkpoint import read_checkpoint_info

        # the algorithm `cathlog train` wrote into the checkpoint (the learner for plain SB3)
        algorithm = read_checkpoint_info(config.policy, flag="--policy").algorithm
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
            from cathlog.control.crossing import CrossingConfig, MeasureCrossings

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


def _acting(config: RecordConfig, env, out: Path):
    """(env the policy acts in, policy): the expert demonstrator wraps the env in the
    expert-in-the-loop corrections; the other policies act on the env itself."""
    from cathlog.control.rollout import make_policy

    if config.policy != "expert":
        return env, make_policy(config.policy, env, config.seed)
    from cathlog.control.demonstrator import make_demonstrator

    expert = None
    if config.expert == "human":
        import sys

        from cathlog.control.human import HumanExpert

        expert = HumanExpert(input=sys.stdin, output=sys.stdout, image_dir=out / "human")
    return make_demonstrator(env, expert=expert)


def _loop_config(acting) -> dict[str, object]:
    """The expert-in-the-loop wrapper's sections, when there is one."""
    from cathlog.control.eil import ExpertInTheLoop, loop_config_sections

    if not isinstance(acting, ExpertInTheLoop):
        return {}
    return loop_config_sections(acting.config, acting.loop)


def main(args: argparse.Namespace) -> int:
    config = RecordConfig(
        policy=args.policy,
        expert=args.expert,
        episodes=args.episodes,
        phantom=args.phantom,
        seed=args.seed,
        out=args.out,
        overwrite=args.overwrite,
        frame_every=args.frame_every,
        episodes_per_file=args.episodes_per_file,
        compression=args.compression,
        frames=args.frames,
        jpeg_quality=args.jpeg_quality,
        key_quality=args.key_quality,
        png_level=args.png_level,
        video_crf=args.video_crf,
        video_preset=args.video_preset,
        key_frames=not args.no_key_frames,
        fast=args.fast,
        bifurcation_error=args.bifurcation_error,
    )
    r = run(config)
    rate = r["successes"] / r["episodes"]  # type: ignore[operator]
    print(
        f"recorded {r['episodes']} episodes, success rate {rate:.1%} "
        f"({r['successes']}/{r['episodes']}), {r['bytes'] / 1e6:.1f} MB -> {r['path']}"
    )
    return 0
