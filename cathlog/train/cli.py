"""``cathlog train``: one training run of a registered algorithm, recorded and checkpointed.

::

    cathlog train --algo sac-eil-gail --episodes 300 --seed 0 --phantom renal \\
        --expert-data recordings/expert-ds --out recordings/train/renal/sac-eil-gail/seed0

shows progress (episode, success so far, interventions, reward) and ends with one line: the
training success (plain and flanked), the last 50 episodes, the episode of convergence, the
interventions, the wall time and the folder. ``--set NAME=VALUE`` sets any other field of
:class:`~cathlog.train.config.TrainConfig` (``--set gail_reward_scale=2``).
"""

from __future__ import annotations

import argparse
import dataclasses

from cathlog import constants as K
from cathlog.sim.env import EnvConfig
from cathlog.train.algorithms import ALGORITHMS
from cathlog.train.config import CROSSING_CHOICES, FRAME_CHOICES, TrainConfig, apply_overrides


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = TrainConfig()
    parser.add_argument(
        "--algo", default=d.algo, help=f"{' | '.join(ALGORITHMS)} (default: %(default)s)"
    )
    parser.add_argument("--episodes", type=int, default=d.episodes, help="training episodes")
    parser.add_argument("--seed", type=int, default=d.seed, help="the run's seed")
    parser.add_argument(
        "--phantom",
        default=K.DEFAULT_PHANTOM,
        help="built-in name, JSON path or family:NAME[?pool=N] (a new anatomy per episode)",
    )
    parser.add_argument(
        "--obs-mode",
        default=EnvConfig().obs_mode,
        choices=("image", "privileged"),
        help="observations from the camera image (default) or ground truth (ablation)",
    )
    parser.add_argument(
        "--expert-data",
        default=d.expert_data,
        help="LeRobot dataset of expert demonstrations (the GAIL and -pre variants need it)",
    )
    parser.add_argument(
        "--out", default=d.out, help="run folder (default: recordings/train/PHANTOM/ALGO/seedS)"
    )
    parser.add_argument("--overwrite", action="store_true", help="replace an existing run")
    parser.add_argument(
        "--checkpoint-every",
        type=int,
        default=d.checkpoint_every,
        help="episodes between checkpoints; 0: only the final one (default: %(default)s)",
    )
    parser.add_argument(
        "--frames",
        default=d.frames,
        choices=FRAME_CHOICES,
        help="how camera frames are recorded: training = JPEG q40, key frames q75, ~30 kB a "
        "step (default: %(default)s); raw is 729 kB a frame",
    )
    parser.add_argument(
        "--frame-every",
        type=int,
        default=d.frame_every,
        help="record the camera frame every N states; 0: none (default: %(default)s)",
    )
    parser.add_argument(
        "--bifurcation-error",
        default=d.bifurcation_error,
        choices=CROSSING_CHOICES,
        help="measure the deviation from the expert pose at each junction crossing "
        "(default: %(default)s; off: not measured)",
    )
    parser.add_argument(
        "--expert",
        default=d.expert,
        help="EIL variants: who designates the pose at a junction: oracle (default), human (you, "
        "at this terminal), human:web (a local web page), human:scripted, replay:REC (a recorded "
        "person, else the oracle)",
    )
    parser.add_argument(
        "--resume",
        default="",
        metavar="RUN_DIR",
        help="continue an interrupted run (Ctrl-C) at its next episode; its config is reused",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set another TrainConfig field (repeatable), e.g. --set gail_reward_scale=2",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress display")


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    base = TrainConfig(
        algo=args.algo,
        episodes=args.episodes,
        seed=args.seed,
        env=EnvConfig(phantom=args.phantom, obs_mode=args.obs_mode),
        expert_data=args.expert_data,
        out=args.out,
        overwrite=args.overwrite,
        checkpoint_every=args.checkpoint_every,
        frames=args.frames,
        frame_every=args.frame_every,
        bifurcation_error=args.bifurcation_error,
        expert=args.expert,
        progress=not args.quiet and args.expert not in ("human", "human:web"),
    )
    return apply_overrides(base, args.set)


def main(args: argparse.Namespace) -> int:
    from cathlog.train.run import CONFIG_FILE, Interrupted, train

    if args.resume:
        from pathlib import Path

        from cathlog.train.config import load_train_config

        config = load_train_config(Path(args.resume) / CONFIG_FILE)
        progress = not args.quiet and config.expert not in (
            "human",
            "human:web",
        )  # prompts need the terminal
        config = dataclasses.replace(config, out=args.resume, progress=progress)
    else:
        config = config_from_args(args)
    try:
        r = train(config, resume=bool(args.resume))
    except Interrupted as stop:
        print(f"\n{stop}")
        return 130  # the shell's code for a SIGINT

    converged = (
        f"converged at episode {r.converged_episode}"
        if r.converged_episode is not None
        else "not converged"
    )
    print(
        f"trained {r.algorithm} seed {r.seed} on {r.phantom}: {r.episodes} episodes, success "
        f"{r.success_rate:.1%} (flanked {r.flanked_success_rate:.1%}), last 50 "
        f"{r.last50_success_rate:.1%}, {converged}, {r.interventions} interventions, "
        f"{r.wall_s:.0f} s -> {r.out}"
    )
    return 0
