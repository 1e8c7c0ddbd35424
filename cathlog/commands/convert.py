"""``cathlog convert``: MCAP recordings (files or run folders) -> one LeRobot dataset.

::

    cathlog convert recordings/expert --out datasets/expert --repo-id local/expert

shows progress and ends with one line (episodes, frames, size, time). The dataset appears at
``--out`` only once it is complete (see :mod:`cathlog.datasets.convert`); its config is saved
in it (``convert-config.json``, and with the provenance in ``meta/cathlog.json``).
"""

from __future__ import annotations

import argparse
import signal
import sys

from cathlog.commands._flags import ConfigFlags, Flag
from cathlog.datasets.convert import SELECTS, ConvertConfig, convert
from cathlog.datasets.features import IMAGE_MODES

FLAGS = ConfigFlags(
    ConvertConfig,
    [
        Flag("sources", "sources", metavar="REC"),
        "out",
        "repo_id",
        Flag(
            "select",
            choices=SELECTS,
            help="all episodes; expert: episodes where the expert acted, whole; success: "
            "successful episodes; interventions: only the correction steps",
        ),
        Flag(
            "images",
            choices=IMAGE_MODES,
            help="video (AV1, small, lossy) | image (lossless PNG, exact pixels) | none",
        ),
        "overwrite",
        "recover",
        Flag("fps", help="LeRobot frames per second (1: one step a second)"),
        "image_scale",
        Flag("progress", "--quiet", help="no progress bar"),
    ],
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    FLAGS.add_to(parser)


def _interrupt(signum: int, frame: object) -> None:
    # SIGTERM as Ctrl-C: the conversion removes its half-built dataset on the way out
    raise KeyboardInterrupt


def main(args: argparse.Namespace) -> int:
    config = FLAGS.build(args)
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        result = convert(config)
    finally:
        signal.signal(signal.SIGTERM, previous)
    print(result, file=sys.stdout)
    return 0
