"""``cathlog replay``: re-run a recording's episodes, or its perception or corrections, offline.

::

    cathlog replay REC.mcap --mode actions [--episode N ...] [--tolerance X]
    cathlog replay REC.mcap --mode perception [--segmenter threshold|CKPT.pt]
                                              [--perception-config FILE.json]
    cathlog replay REC.mcap --mode correction [--fuzzy-config FILE.json]

See :mod:`cathlog.replay.flow` for what is written. Exit status: 1 when ``actions`` or
``correction`` finds an episode that differs (beyond ``--tolerance``), so either can gate a
change in CI; ``perception`` measures and exits 0.
"""

from __future__ import annotations

import argparse
import math

from cathlog.commands._flags import ConfigFlags, Flag
from cathlog.replay.flow import ReplayConfig, run

FLAGS = ConfigFlags(
    ReplayConfig,
    [
        Flag("recording", "recording"),
        "mode",
        Flag("episodes", "--episode", metavar="N"),
        "out",
        "overwrite",
        Flag(
            "tolerance",
            help="absolute tolerance for numbers; none = the mode's: 0 (bit for bit) for "
            "actions and perception, 1e-9 for correction",
        ),
        Flag("phantom", help="this phantom instead of the recording's attachment (NAME or PATH)"),
        Flag("segmenter", help='perception: threshold | CKPT.pt; "" = the recording\'s'),
        Flag("perception_config", metavar="FILE.json"),
        Flag("fuzzy_config", metavar="FILE.json"),
    ],
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    FLAGS.add_to(parser)


def main(args: argparse.Namespace) -> int:
    config = FLAGS.build(args)
    status, n = run(config)
    rate = n["steps"] / n["replay_wall_s"] if n["replay_wall_s"] > 0 else math.inf
    speed = f"{n['steps']} recorded steps at {rate:.0f} steps/s"
    if config.mode == "actions":
        head = (
            f"{n['identical']} of {n['episodes']} episodes identical"
            + (f", {n['within_tolerance']} within tolerance" if n["within_tolerance"] else "")
            + (f", {n['differ']} differ" if n["differ"] else "")
        )
    elif config.mode == "perception":
        head = (
            f"{n['frames']} frames of {n['episodes']} episodes: {n['identical']} poses "
            f"identical to the recorded ones, {n['failures']} failures"
        )
    else:
        tol = config.effective_tolerance
        head = (
            f"{n['iterations']} fuzzy iterations of {n['episodes']} episodes: {n['differing']} "
            f"commands differ beyond {tol:g} ({n['episodes_differing']} episodes)"
        )
    print(f"replay {config.mode}: {head}; {speed} -> {n['path']}")
    return status
