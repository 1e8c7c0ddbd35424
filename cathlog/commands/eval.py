"""``cathlog eval``: the final policy alone (deterministic, no expert), recorded.

::

    cathlog eval --checkpoint recordings/train/renal/sac-eil-gail/seed0 --phantom arch \\
        --episodes 50

``--checkpoint`` is a checkpoint ``.zip`` or a run folder (its ``checkpoints/final.zip``);
``--phantom`` defaults to the phantom the policy was trained on, and any other works. Ends with
one line: the success rate, mean steps and time, and the recording's path.
"""

from __future__ import annotations

import argparse

from cathlog.commands._flags import ConfigFlags, Flag
from cathlog.train.config import FRAME_CHOICES, EvalConfig
from cathlog.train.evaluation import evaluate

FLAGS = ConfigFlags(
    EvalConfig,
    [
        Flag("checkpoint", help="a checkpoint .zip or a `cathlog train` run folder"),
        Flag("phantom", help='built-in name, JSON path or family:NAME[?pool=N]; "" = training\'s'),
        Flag("episodes", help="evaluation episodes (numbered from 0)"),
        Flag("seed", help="episode i (from 0) is reset with seed+i (never a training episode)"),
        Flag("out", help='output folder; "" = RUN/eval/PHANTOM-seedS'),
        Flag("overwrite", help="replace an existing evaluation"),
        Flag(
            "frames",
            choices=FRAME_CHOICES,
            help="how camera frames are recorded (training: JPEG q40, key frames q75)",
        ),
        "frame_every",
        Flag("progress", "--quiet", help="no progress display"),
    ],
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    FLAGS.add_to(parser)


def main(args: argparse.Namespace) -> int:
    config = FLAGS.build(args)
    print(evaluate(config).line())
    return 0
