"""The ``cathlog`` command: dispatches each verb to its module in :mod:`cathlog.commands`.

A verb's module is imported only when that verb is named (``importlib``, below), so
``cathlog --help`` stays fast: LeRobot and torch cost seconds to import. A verb module
provides ``add_arguments(parser)`` and ``main(args) -> int`` (:mod:`cathlog.commands`).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from cathlog.errors import CathlogError
from cathlog.untrusted import Limits, add_limit_argument, printable, using

# verb -> one-line help; the verb's module is cathlog.commands.<verb>. The help lives here so
# that `cathlog --help` imports no verb module (LeRobot and torch cost seconds to import).
VERBS: dict[str, str] = {
    "sim": "run episodes of a policy in a phantom and print each outcome",
    "demo": "a small demo: demonstrator episodes, read back, frames as PNG",
    "bench": "measure speeds and print side-by-side ratios",
    "vision": "train the U-Net on simulator frames; measure perception",
    "record": "record episodes of a policy to MCAP",
    "recover": "rewrite the complete episodes of a cut-off MCAP",
    "convert": "convert MCAP recordings to a LeRobot dataset",
    "report": "Table I, significance tests, figures and a rerun overview from recordings",
    "view": "one recording's episodes as a rerun .rrd (--spawn)",
    "replay": "re-run a recording's episodes, perception or corrections and compare",
    "phantom": "list the built-in phantoms, draw one, generate anatomy families",
    "train": "train one of the registered configurations; record every episode",
    "eval": "evaluate a trained policy alone, on any phantom",
    "experiment": "the whole study: demonstrations, dataset, training, evaluation, report "
    "(resumable)",
}


def module_of(verb: str) -> str:
    return f"cathlog.commands.{verb}"


def build_parser(argv: list[str]) -> argparse.ArgumentParser:
    """A parser that imports only the verb module named in ``argv`` (none for bare --help)."""
    parser = argparse.ArgumentParser(
        prog="cathlog",
        description="Learn autonomous catheter steering at bifurcations; keep every run as data.",
    )
    sub = parser.add_subparsers(dest="verb", metavar="VERB")
    chosen = next((a for a in argv if not a.startswith("-")), None)
    for verb, help_text in VERBS.items():
        verb_parser = sub.add_parser(verb, help=help_text, description=help_text)
        verb_parser.set_defaults(_module=module_of(verb))
        if verb == chosen:
            importlib.import_module(module_of(verb)).add_arguments(verb_parser)
            add_limit_argument(verb_parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if args.verb is None:
        parser.print_help()
        return 2
    try:
        with using(Limits().with_flags(args.limit)):  # --limit: for this verb only
            return int(importlib.import_module(args._module).main(args) or 0)
    except CathlogError as err:
        # messages quote names from untrusted files: control characters are escaped
        print(f"cathlog {args.verb}: error: {printable(err, 4000, newlines=True)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"cathlog {args.verb}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
