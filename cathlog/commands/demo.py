"""``cathlog demo``: the default job on the default phantom, end to end as far as it goes.

1. Records episodes of the expert demonstrator (push forward between junctions; at each
   junction the oracle expert's pose image, Algorithm 1's fuzzy correction loop; observations
   and poses from the camera frames) in the default phantom to ``OUT/run.mcap``, frames every
   step, as ``cathlog record --policy expert`` does.
2. Reads the recording back and prints the outcome of each episode, the success rate and the
   corrections' final errors at the bifurcations.
3. Writes the first episode's frames from the recording as PNG (tip and target marked) and a
   contact sheet.

Everything lands under ``recordings/demo/`` unless ``--out`` says otherwise; a rerun replaces
the demo's own files.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

from cathlog import constants as K
from cathlog.commands._flags import ConfigFlags
from cathlog.control.demonstrator import make_demonstrator
from cathlog.control.rollout import run_episode
from cathlog.errors import ConfigError
from cathlog.progress import progress
from cathlog.record import reader
from cathlog.record.session import phantom_file
from cathlog.record.wrapper import RecordEpisodes
from cathlog.record.writer import Recorder
from cathlog.sim.env import BifurcationNavEnv


@dataclass(frozen=True)
class DemoConfig:
    out: Path = Path("recordings/demo")  # where the recording, frames and summary go
    episodes: int = 10  # demonstrator episodes to record (numbered from 0)
    phantom: str = K.DEFAULT_PHANTOM  # built-in name, JSON path or family:NAME[?pool=N]
    seed: int = 0  # base seed; episode i is reset with seed + i

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ConfigError(f"--episodes must be >= 1, got {self.episodes}")


FLAGS = ConfigFlags(DemoConfig)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    FLAGS.add_to(parser)


def main(args: argparse.Namespace) -> int:
    config = FLAGS.build(args)
    try:
        (config.out / "frames").mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"--out {config.out}: cannot create the folder ({err})") from err
    print(f"cathlog demo: {config.episodes} expert-demonstrator episodes in {config.phantom!r}")
    path = record(config)
    report(config, path)
    return 0


def record(config: DemoConfig) -> Path:
    """Step 1: the demonstrator's episodes to ``OUT/run.mcap``."""
    env = BifurcationNavEnv(phantom=config.phantom)
    expert_env, policy = make_demonstrator(env)
    path = config.out / "run.mcap"
    full = {"demo": {k: str(v) for k, v in asdict(config).items()}, "env": asdict(env.config)}
    with Recorder(
        path,
        config=full,
        seed=config.seed,
        phantom=phantom_file(env.phantom.path),
        run={
            "kind": "demo",
            "algorithm": "expert",
            "policy": "expert",
            "phantom": env.phantom.path,
        },
        overwrite=True,
        compression="none",
    ) as recorder:
        recorded = RecordEpisodes(expert_env, recorder, frame_every=1)
        for i in progress(range(config.episodes), desc="record", unit="ep"):
            run_episode(recorded, policy, i, config.seed + i)
    (config.out / "demo-config.json").write_text(json.dumps(full, indent=2, default=str) + "\n")
    return path


def report(config: DemoConfig, path: Path) -> None:
    """Steps 2 and 3, from the recording alone."""
    episodes = reader.read_episodes(path)
    corrections = reader.read_corrections(path)
    for row in episodes.itertuples():
        outcome = "success" if row.success else f"failed ({row.failure})"
        print(
            f"  episode {row.episode:3d}: {outcome:20s} {row.length:2d} steps, "
            f"{row.sim_time_s:5.1f} s sim time, {row.corrections} corrections"
        )
    rate = episodes["success"].mean()
    print(
        f"success rate {rate:.0%} ({int(episodes['success'].sum())}/{len(episodes)}), "
        f"mean steps {episodes['length'].mean():.2f}, mean sim time "
        f"{episodes['sim_time_s'].mean():.1f} s"
    )
    if len(corrections):
        print(
            f"{len(corrections)} corrections, {corrections['success'].mean():.0%} converged in "
            f"{corrections['iterations'].median():.0f} iterations (median); final error at the "
            f"bifurcations |e_trans| {corrections['e_trans_final_mm'].abs().median():.2f} mm, "
            f"|e_rot| {corrections['e_rot_final_deg'].abs().median():.2f} deg (medians)"
        )
    shots = frames_of_episode(path, 0)
    for k, shot in enumerate(shots):
        cv2.imwrite(str(config.out / "frames" / f"episode000-step{k:02d}.png"), shot)
    cv2.imwrite(str(config.out / "episode000-sheet.png"), contact_sheet(shots))
    print(
        f"recording {path} ({path.stat().st_size / 1e6:.1f} MB); {len(shots)} frames of episode "
        f"0 in {config.out / 'frames'}, contact sheet {config.out / 'episode000-sheet.png'}"
    )


def frames_of_episode(path: Path, episode: int) -> list[np.ndarray]:
    """The recorded frames of one episode in colour, the perceived tip and the step marked."""
    steps = reader.read_perception(path)
    steps = steps[steps["episode"] == episode].set_index("step")
    shots = []
    for frame in reader.iter_frames(path, episode=episode):
        img = cv2.cvtColor(frame.image, cv2.COLOR_GRAY2BGR)
        if frame.step in steps.index:
            row = steps.loc[frame.step]
            tip = (round(row["perceived.tip_x_px"]), round(row["perceived.tip_y_px"]))
            cv2.circle(img, tip, 7, (0, 0, 220), 2, cv2.LINE_AA)
        label = f"episode {episode} step {frame.step}  t={frame.sim_time_s:.1f}s"
        cv2.putText(img, label, (12, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (20, 20, 20), 2)
        shots.append(img)
    return shots


def contact_sheet(images: list[np.ndarray], columns: int = 4, width: int = 320) -> np.ndarray:
    """Thumbnails in a grid, for a one-glance look at an episode."""
    h = round(images[0].shape[0] * width / images[0].shape[1])
    thumbs = [cv2.resize(im, (width, h), interpolation=cv2.INTER_AREA) for im in images]
    while len(thumbs) % columns:
        thumbs.append(np.full_like(thumbs[0], 255))
    rows = [np.hstack(thumbs[i : i + columns]) for i in range(0, len(thumbs), columns)]
    return np.vstack(rows)
