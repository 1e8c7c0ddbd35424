"""``cathlog record``: run a policy in a phantom and record every episode to MCAP.

::

    cathlog record --policy heuristic --episodes 20 --phantom renal --seed 0 --out recordings/r

writes ``OUT/run.mcap`` (or ``OUT/run-NNNNN.mcap`` with ``--episodes-per-file``) and
``OUT/record-config.json``, shows progress (``--quiet``: none), and ends with one line:
episodes, success rate, file size, path. Episodes count from 0; episode ``i`` is reset with
seed ``seed + i``, as in ``cathlog sim``. The session itself is :mod:`cathlog.record.session`.
"""

from __future__ import annotations

import argparse

from cathlog.commands._flags import ConfigFlags
from cathlog.record.session import RecordConfig, run

FLAGS = ConfigFlags(RecordConfig)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    FLAGS.add_to(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def main(args: argparse.Namespace) -> int:
    # cathlog.train loads ~2.8 s of modules more: only when a verb runs, not for its --help
    from cathlog.train.policy import make_policy

    r = run(FLAGS.build(args), progress=not args.quiet, load_policy=make_policy)
    rate = r["successes"] / r["episodes"]  # type: ignore[operator]
    print(
        f"recorded {r['episodes']} episodes, success rate {rate:.1%} "
        f"({r['successes']}/{r['episodes']}), {r['bytes'] / 1e6:.1f} MB -> {r['path']}"
    )
    return 0
