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
from pathlib import Path

from cathlog import constants as K
from cathlog.commands._flags import ConfigFlags, Flag
from cathlog.train.algorithms import ALGORITHMS
from cathlog.train.config import (
    CROSSING_CHOICES,
    FRAME_CHOICES,
    TrainConfig,
    apply_overrides,
    load_train_config,
)
from cathlog.train.run import CONFIG_FILE, Interrupted, train

FLAGS = ConfigFlags(
    TrainConfig,
    [
        Flag("algo", help=f"{' | '.join(ALGORITHMS)}"),
        Flag("episodes", help="training episodes, numbered from 0 (the paper's 300)"),
        Flag("seed", help="the run's seed"),
        Flag(
            "env.phantom",
            help="built-in name, JSON path or family:NAME[?pool=N] (a new anatomy per episode)",
        ),
        Flag(
            "env.obs_mode",
            choices=("image", "privileged"),
            help="observations from the camera image or ground truth (ablation)",
        ),
        Flag(
            "observation",
            choices=tuple(K.OBS_VERSIONS),
            help="the observation's fields: paper12 (the paper's 12) or route (+ the route to "
            "the target, docs/observation.md)",
            default_text="the configuration's own: paper12, sac-hil route",
        ),
        Flag(
            "expert_data",
            help="LeRobot dataset of expert demonstrations (the GAIL and -pre variants need it)",
        ),
        "out",
        "overwrite",
        "checkpoint_every",
        Flag(
            "frames",
            choices=FRAME_CHOICES,
            help="how camera frames are recorded: training = JPEG q40, key frames q75, ~30 kB "
            "a step; raw is 729 kB a frame",
        ),
        "frame_every",
        Flag(
            "bifurcation_error",
            choices=CROSSING_CHOICES,
            help="measure the deviation from the expert pose at each junction crossing at the "
            "expert's designated point or the last state before it; off: not measured",
        ),
        Flag(
            "device",
            help="the learner's torch device: cpu, or cuda where torch sees a GPU",
        ),
        Flag(
            "expert",
            help="EIL variants: who designates the pose at a junction: oracle, human (you, at "
            "this terminal), human:web (a local web page), human:scripted, replay:REC (a "
            "recorded person, else the oracle)",
        ),
        Flag("progress", "--quiet", help="no progress display"),
    ],
)
PEOPLE = ("human", "human:web")  # experts whose prompts need the terminal (no progress line)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    FLAGS.add_to(parser)
    # not a field: continue an interrupted run from its folder
    parser.add_argument(
        "--resume",
        default="",
        metavar="RUN_DIR",
        help="continue an interrupted run (Ctrl-C) at its next episode; its config is reused "
        "(default: none)",
    )
    # not a field: any other field of TrainConfig, by name
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set another TrainConfig field (repeatable), e.g. --set gail_reward_scale=2 "
        "(default: none)",
    )


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    config = apply_overrides(FLAGS.build(args), args.set)
    if config.expert in PEOPLE:  # the person's prompts need the terminal
        config = dataclasses.replace(config, progress=False)
    return config


def main(args: argparse.Namespace) -> int:
    if args.resume:
        config = load_train_config(Path(args.resume) / CONFIG_FILE)
        progress = not args.quiet and config.expert not in PEOPLE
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
        f"{r.success_rate:.1%} (flanked {r.flanked_success_rate:.1%}), last {min(50, r.episodes)} "
        f"{r.last50_success_rate:.1%}, {converged}, {r.interventions} interventions, "
        f"{r.wall_s:.0f} s -> {r.out}"
    )
    return 0
