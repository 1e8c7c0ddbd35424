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

from cathlog.train.config import FRAME_CHOICES, EvalConfig

_D = EvalConfig(checkpoint="-")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--checkpoint", required=True, help="a checkpoint .zip or a `cathlog train` run folder"
    )
    parser.add_argument(
        "--phantom",
        default=_D.phantom,
        help="built-in name, JSON path or family:NAME[?pool=N] (default: training's)",
    )
    parser.add_argument("--episodes", type=int, default=_D.episodes, help="(default: %(default)s)")
    parser.add_argument(
        "--seed",
        type=int,
        default=_D.seed,
        help="episode i is reset with seed+i (default: %(default)s, never a training episode)",
    )
    parser.add_argument(
        "--out", default=_D.out, help="output folder (default: RUN/eval/PHANTOM-seedS)"
    )
    parser.add_argument("--overwrite", action="store_true", help="replace an existing evaluation")
    parser.add_argument(
        "--frames",
        default=_D.frames,
        choices=FRAME_CHOICES,
        help="how camera frames are recorded (default: %(default)s: JPEG q40, key frames q75)",
    )
    parser.add_argument(
        "--frame-every",
        type=int,
        default=_D.frame_every,
        help="frame every N states; 0: none (default: %(default)s)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress display")


def main(args: argparse.Namespace) -> int:
    from cathlog.train.evaluate import evaluate

    config = EvalConfig(
        checkpoint=args.checkpoint,
        phantom=args.phantom,
        episodes=args.episodes,
        seed=args.seed,
        out=args.out,
        overwrite=args.overwrite,
        frames=args.frames,
        frame_every=args.frame_every,
        progress=not args.quiet,
    )
    print(evaluate(config).line())
    return 0
