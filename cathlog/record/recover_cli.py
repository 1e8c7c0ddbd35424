"""``cathlog recover FILE [-o OUT]``: rewrite the complete episodes of a cut-off recording."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="the cut-off .mcap recording (never modified)")
    parser.add_argument("-o", "--out", default=None, help="output (default: FILE.recovered.mcap)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing output")


def main(args: argparse.Namespace) -> int:
    from cathlog.record.recover import recover

    report = recover(args.file, args.out, overwrite=args.overwrite)
    print(f"cathlog recover: {report}")
    return 0
