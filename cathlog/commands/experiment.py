"""``cathlog experiment``: the whole study in one command, resumable, local or on Ray.

::

    cathlog experiment --profile quick                  # what `make demo` runs
    cathlog experiment --profile paper --workers 2 --out recordings/paper
    cathlog experiment --algos sac,sac-eil-gail --seeds 3 --episodes 100 --backend ray

Every flag left out keeps the profile's value. The study is written to ``--out`` (default
``recordings/experiment-PROFILE``): the plan first, then every run, the report and the rerun
views; it ends with the results table, the paths of report.html and the .rrd files with the
command that opens them, and the study's size on disk. Run the same command again to resume.
Exit status 0 when every run finished, 1 when some failed, 2 for a bad flag, 130 on Ctrl-C.
"""

from __future__ import annotations

import argparse

from cathlog.commands._flags import ConfigFlags, Flag
from cathlog.experiment.config import BACKENDS, PROFILES, ExperimentConfig, profile_config
from cathlog.experiment.runner import run_experiment
from cathlog.train.algorithms import ALGORITHMS


def _csv(text: str) -> tuple[str, ...]:
    return tuple(v.strip() for v in text.split(",") if v.strip())


def _profiles(field: str) -> str:
    return ", ".join(f"{name} {values[field]}" for name, values in PROFILES.items())


FLAGS = ConfigFlags(
    ExperimentConfig,
    [
        Flag(
            "profile",
            choices=tuple(PROFILES),
            help="the study's size; every flag left out keeps the profile's value",
            default_text="quick",
        ),
        Flag(
            "algos",
            convert=_csv,
            help="comma-separated algorithms",
            default_text="all: " + ",".join(ALGORITHMS),
        ),
        Flag("seeds", help="training seeds per algorithm", default_text=_profiles("seeds")),
        "first_seed",
        Flag("episodes", default_text=_profiles("episodes")),
        "phantom",
        Flag(
            "eval_phantoms",
            convert=_csv,
            help="comma-separated phantoms every final policy is evaluated on (the training "
            "phantom always comes first)",
        ),
        Flag(
            "eval_episodes",
            help="evaluation episodes per policy and phantom; 0: none",
            default_text=_profiles("eval_episodes"),
        ),
        "eval_seed",
        Flag(
            "expert_episodes",
            help="the demonstrator's episodes (GAIL's data, the warm start)",
            default_text=_profiles("expert_episodes"),
        ),
        "expert_seed",
        Flag(
            "expert_frame_every",
            help="camera frame every N states of the demonstrations; 0: none",
        ),
        Flag(
            "expert_frames",
            help="how the demonstrations' frames are stored: raw, jpeg, png, video, none",
        ),
        Flag(
            "eval_frames",
            help="how the evaluations record camera frames: none (fits the 10 GB budget), "
            "training, jpeg, raw, png, video",
        ),
        Flag(
            "view_episodes",
            help="the last N training episodes in each algorithm's rerun view; 0: all",
        ),
        Flag(
            "scale_schedule",
            help="keep cathlog train's fixed warm-up, correction start and k (50, 50, 0.04) "
            "instead of scaling them to --episodes",
        ),
        Flag(
            "train_set",
            "--set",
            repeat=True,
            metavar="NAME=VALUE",
            help="a cathlog train setting for every run (repeatable), e.g. --set batch_size=128",
        ),
        Flag(
            "env_set",
            repeat=True,
            metavar="NAME=VALUE",
            help="an env setting for every run (repeatable), e.g. --env-set obs_mode=privileged",
        ),
        Flag(
            "expert",
            help="who designates the poses in the EIL runs: oracle, human (needs --workers 1), "
            "human:scripted, replay:REC",
        ),
        Flag("workers", help="runs at once; 0: every core (Ray: the cluster's CPUs)"),
        Flag("backend", choices=BACKENDS, help="local worker processes or Ray tasks"),
        Flag("ray_address", help='--backend ray: the cluster\'s address; "" = a local instance'),
        Flag("retries", help="reruns of a run whose worker died"),
        Flag("out", help='the study folder; "" = recordings/experiment-PROFILE'),
        Flag("overwrite", help="replace a study of another plan"),
        Flag("report", help="skip the report"),
        Flag("views", help="skip the .rrd views"),
        Flag("progress", "--quiet", help="no progress"),
    ],
    unset=True,
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    FLAGS.add_to(parser)


def config_from_args(args: argparse.Namespace) -> ExperimentConfig:
    values = FLAGS.values(args)
    return profile_config(values.pop("profile", "quick"), **values)


def main(args: argparse.Namespace) -> int:
    result = run_experiment(config_from_args(args))
    return 0 if result.ok else 1
