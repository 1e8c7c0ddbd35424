"""``cathlog recover FILE [-o OUT]``: rewrite the complete episodes of a cut-off recording.

The work is :func:`cathlog.record.recover.recover`; the source is never modified.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from cathlog.commands._flags import ConfigFlags, Flag
from cathlog.record.recover import recover


@dataclass(frozen=True)
class RecoverConfig:
    file: str  # the cut-off .mcap recording (never modified)
    out: str | None = None  # the output; none = FILE.recovered.mcap
    overwrite: bool = False  # replace an existing output


FLAGS = ConfigFlags(RecoverConfig, [Flag("file", "file"), Flag("out", short="-o"), "overwrite"])


def add_arguments(parser: argparse.ArgumentParser) -> None:
    FLAGS.add_to(parser)


def main(args: argparse.Namespace) -> int:
    config = FLAGS.build(args)
    report = recover(config.file, config.out, overwrite=config.overwrite)
    print(f"cathlog recover: {report}")
    return 0
