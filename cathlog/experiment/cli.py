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

from cathlog import constants as K
from cathlog.experiment.config import BACKENDS, PROFILES, ExperimentConfig, profile_config


def _csv(text: str) -> tuple[str, ...]:
    return tuple(v.strip() for v in text.split(",") if v.strip())


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = ExperimentConfig()
    add = parser.add_argument
    add("--profile", default="quick", choices=tuple(PROFILES), help="quick (default) | paper")
    add("--algos", type=_csv, help="comma-separated algorithms (default: all six)")
    add("--seeds", type=int, help="training seeds per algorithm (quick 2, paper 10)")
    add("--first-seed", type=int, help=f"the first seed (default {d.first_seed})")
    add("--episodes", type=int, help="training episodes per run (quick 80, paper 300)")
    add(
        "--phantom",
        help=f"training phantom: built-in name, JSON path (default {K.DEFAULT_PHANTOM})",
    )
    add(
        "--eval-phantoms",
        type=_csv,
        help="comma-separated phantoms every final policy is evaluated on (default "
        f"{','.join(d.eval_phantoms)}; the training phantom always comes first)",
    )
    add("--eval-episodes", type=int, help="per policy and phantom (quick 20, paper 50; 0: none)")
    add("--eval-seed", type=int, help=f"evaluation episode i uses seed+i (default {d.eval_seed})")
    add("--expert-episodes", type=int, help="demonstrations (quick 20, paper 50)")
    add("--expert-seed", type=int, help=f"demonstration i uses seed+i (default {d.expert_seed})")
    add(
        "--expert-frame-every",
        type=int,
        help="camera frame every N states of the demonstrations; 0: none (default 1)",
    )
    add(
        "--expert-frames",
        help=f"how the demonstrations' frames are stored: raw, jpeg, png, video, none "
        f"(default {d.expert_frames})",
    )
    add(
        "--eval-frames",
        help="how the evaluations record camera frames: none (default: fits the 10 GB budget), "
        "training, jpeg, raw, png, video",
    )
    add(
        "--view-episodes",
        type=int,
        help="the last N training episodes in each algorithm's rerun view; 0: all (default 30)",
    )
    add(
        "--no-scale-schedule",
        dest="scale_schedule",
        action="store_const",
        const=False,
        help="keep cathlog train's fixed warm-up, correction start and k (50, 50, 0.04) "
        "instead of scaling them to --episodes",
    )
    add(
        "--set",
        dest="train_set",
        action="append",
        metavar="NAME=VALUE",
        help="a cathlog train setting for every run (repeatable), e.g. --set batch_size=128",
    )
    add(
        "--env-set",
        action="append",
        metavar="NAME=VALUE",
        help="an env setting for every run (repeatable), e.g. --env-set obs_mode=privileged",
    )
    add(
        "--expert",
        help="who designates the poses in the EIL runs: oracle (default), human (--workers 1), "
        "human:scripted, replay:REC",
    )
    add("--workers", type=int, help="runs at once (default: every core; Ray: the cluster's CPUs)")
    add("--backend", choices=BACKENDS, help="local worker processes (default) or Ray tasks")
    add("--ray-address", help="--backend ray: the cluster's address (default: a local instance)")
    add("--retries", type=int, help=f"reruns of a run whose worker died (default {d.retries})")
    add("--out", help="the study folder (default recordings/experiment-PROFILE)")
    add("--overwrite", action="store_true", default=None, help="replace a study of another plan")
    add("--no-report", dest="report", action="store_const", const=False, help="skip the report")
    add("--no-views", dest="views", action="store_const", const=False, help="skip the .rrd views")
    add("--quiet", dest="progress", action="store_const", const=False, help="no progress")


def config_from_args(args: argparse.Namespace) -> ExperimentConfig:
    names = (
        "algos",
        "seeds",
        "first_seed",
        "episodes",
        "phantom",
        "eval_phantoms",
        "eval_episodes",
        "eval_seed",
        "expert_episodes",
        "expert_seed",
        "expert_frame_every",
        "expert_frames",
        "eval_frames",
        "view_episodes",
        "scale_schedule",
        "train_set",
        "env_set",
        "expert",
        "workers",
        "backend",
        "ray_address",
        "retries",
        "out",
        "overwrite",
        "report",
        "views",
        "progress",
    )
    values = {name: getattr(args, name, None) for name in names}
    for name in ("train_set", "env_set"):
        if values[name] is not None:
            values[name] = tuple(values[name])
    return profile_config(args.profile, **values)


def main(args: argparse.Namespace) -> int:
    from cathlog.experiment.runner import run_experiment

    result = run_experiment(config_from_args(args))
    return 0 if result.ok else 1
