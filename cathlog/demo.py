"""``cathlog demo``: the default job on the default phantom.

Runs episodes of the scripted heuristic in the default phantom, prints each outcome and the
success rate, and writes what the camera saw in the first episode as PNG frames (one per step,
with the target marked) plus a contact sheet, under ``recordings/demo/`` unless ``--out``
says otherwise. As the pipeline grows, the demo runs more of it.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from cathlog import constants as K
from cathlog.errors import ConfigError


@dataclass(frozen=True)
class DemoConfig:
    out: Path = Path("recordings/demo")  # where frames and the summary go
    episodes: int = 10  # heuristic episodes to run
    phantom: str = K.DEFAULT_PHANTOM
    seed: int = 0

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ConfigError(f"--episodes must be >= 1, got {self.episodes}")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = DemoConfig()
    parser.add_argument(
        "--out", type=Path, default=d.out, help="output folder (default: %(default)s)"
    )
    parser.add_argument(
        "--episodes", type=int, default=d.episodes, help="episodes (default: %(default)s)"
    )
    parser.add_argument("--phantom", default=d.phantom, help="phantom (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=d.seed, help="base seed (default: %(default)s)")


def main(args: argparse.Namespace) -> int:
    from cathlog.control.rollout import make_policy, run_episode, summarize
    from cathlog.sim.env import BifurcationNavEnv

    config = DemoConfig(args.out, args.episodes, args.phantom, args.seed)
    frames_dir = config.out / "frames"
    try:
        frames_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"--out {config.out}: cannot create the folder ({err})") from err
    env = BifurcationNavEnv(phantom=config.phantom)
    policy = make_policy("heuristic", env)
    print(f"cathlog demo: {config.episodes} heuristic episodes in phantom {env.phantom.name!r}")
    shots: list[np.ndarray] = []

    def keep_frame(_info: dict) -> None:
        shots.append(annotate(env))

    results = []
    for i in range(config.episodes):
        first = i == 0
        if first:
            env.reset(seed=config.seed)
            shots.append(annotate(env))
        r = run_episode(env, policy, i, config.seed + i, keep_frame if first else None)
        results.append(r)
        outcome = "success" if r.success else f"failed ({r.failure})"
        print(f"  episode {i:3d}: {outcome:20s} {r.steps:2d} steps, {r.sim_time_s:5.1f} s sim time")
    for k, shot in enumerate(shots):
        cv2.imwrite(str(frames_dir / f"episode000-step{k:02d}.png"), shot)
    sheet = contact_sheet(shots)
    cv2.imwrite(str(config.out / "episode000-sheet.png"), sheet)
    s = summarize(results)
    print(
        f"success rate {s['success_rate']:.0%} ({s['successes']}/{s['episodes']}), "
        f"mean steps {s['mean_steps']:.2f}; {len(shots)} frames of episode 0 in {frames_dir}, "
        f"contact sheet {config.out / 'episode000-sheet.png'}"
    )
    return 0


def annotate(env) -> np.ndarray:
    """The current camera frame in colour with the target circle and the step number."""
    frame = env.frame()
    img = cv2.cvtColor(frame.image, cv2.COLOR_GRAY2BGR)
    target = env.camera.to_px(env.phantom.target_point)
    radius = env.phantom.target.tolerance_mm / env.camera.spec.mm_per_px
    cv2.circle(
        img, (round(target[0]), round(target[1])), round(radius), (0, 160, 0), 2, cv2.LINE_AA
    )
    tip = frame.tip_px
    cv2.circle(img, (round(tip[0]), round(tip[1])), 6, (0, 0, 220), 2, cv2.LINE_AA)
    label = f"step {env._steps}  t={env.sim_time_s:.1f}s  {frame.vessel}"
    cv2.putText(img, label, (12, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (20, 20, 20), 2, cv2.LINE_AA)
    return img


def contact_sheet(images: list[np.ndarray], columns: int = 4, width: int = 320) -> np.ndarray:
    """Thumbnails in a grid, for a one-glance look at an episode."""
    h = round(images[0].shape[0] * width / images[0].shape[1])
    thumbs = [cv2.resize(im, (width, h), interpolation=cv2.INTER_AREA) for im in images]
    while len(thumbs) % columns:
        thumbs.append(np.full_like(thumbs[0], 255))
    rows = [np.hstack(thumbs[i : i + columns]) for i in range(0, len(thumbs), columns)]
    return np.vstack(rows)
