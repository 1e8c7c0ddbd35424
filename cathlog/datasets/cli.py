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

from cathlog.datasets.convert import SELECTS, ConvertConfig
from cathlog.datasets.features import IMAGE_MODES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = ConvertConfig(sources=("-",), out="-")
    parser.add_argument("sources", nargs="+", metavar="REC", help=".mcap files or run folders")
    parser.add_argument("--out", required=True, help="the dataset folder to create")
    parser.add_argument("--repo-id", default=d.repo_id, help="LeRobot repo id, OWNER/NAME")
    parser.add_argument(
        "--select",
        default=d.select,
        choices=SELECTS,
        help="all episodes; expert: episodes where the expert acted, whole; success: successful "
        "episodes; interventions: only the correction steps",
    )
    parser.add_argument(
        "--images",
        default=d.images,
        choices=IMAGE_MODES,
        help="video (AV1, small, lossy) | image (lossless PNG, exact pixels) | none",
    )
    parser.add_argument("--overwrite", action="store_true", help="replace an existing dataset")
    parser.add_argument(
        "--recover", action="store_true", help="convert the complete episodes of cut-off files"
    )
    parser.add_argument(
        "--fps", type=int, default=d.fps, help="LeRobot frames per second (1: one step a second)"
    )
    parser.add_argument(
        "--image-scale", type=float, default=d.image_scale, help="stored/recorded size, (0, 1]"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _interrupt(signum: int, frame: object) -> None:
    # SIGTERM as Ctrl-C: the conversion removes its half-built dataset on the way out
    raise KeyboardInterrupt


def main(args: argparse.Namespace) -> int:
    config = ConvertConfig(
        sources=tuple(args.sources),
        out=args.out,
        repo_id=args.repo_id,
        select=args.select,
        images=args.images,
        overwrite=args.overwrite,
        recover=args.recover,
        progress=not args.quiet,
        fps=args.fps,
        image_scale=args.image_scale,
    )
    from cathlog.datasets.convert import convert

    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        result = convert(config)
    finally:
        signal.signal(signal.SIGTERM, previous)
    print(result, file=sys.stdout)
    return 0
