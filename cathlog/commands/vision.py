"""``cathlog vision train|eval``: train the U-Net on simulator frames; measure perception.

The work is :mod:`cathlog.train.segmenter` (see there for what each writes and measures).
"""

from __future__ import annotations

import argparse

from cathlog.commands._flags import ConfigFlags
from cathlog.train.segmenter import (
    VisionEvalConfig,
    VisionTrainConfig,
    evaluate,
    format_eval,
    train,
)

TRAIN_FLAGS = ConfigFlags(VisionTrainConfig)
EVAL_FLAGS = ConfigFlags(VisionEvalConfig)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    help_text = "train the U-Net segmenter on simulator frames"
    TRAIN_FLAGS.add_to(sub.add_parser("train", help=help_text, description=help_text))
    help_text = "measure a segmenter against the renderer's ground truth"
    EVAL_FLAGS.add_to(sub.add_parser("eval", help=help_text, description=help_text))


def main(args: argparse.Namespace) -> int:
    if args.action == "train":
        train(TRAIN_FLAGS.build(args))
    else:
        config = EVAL_FLAGS.build(args)
        for line in format_eval(config, evaluate(config)):
            print(line)
    return 0
