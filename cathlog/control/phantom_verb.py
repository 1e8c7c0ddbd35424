"""``cathlog phantom ACTION``: work with phantoms. ``generate`` writes anatomy-family phantoms
(:mod:`cathlog.control.phantom_generate`); the anatomy issue adds ``list`` and ``show``."""

from __future__ import annotations

import argparse
import importlib

# action -> (module with add_arguments / main, one-line help)
ACTIONS: dict[str, tuple[str, str]] = {
    "generate": (
        "cathlog.control.phantom_generate",
        "write solvable phantoms of an anatomy family (renal, arch, bifurcation)",
    ),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    for action, (module_name, help_text) in ACTIONS.items():
        p = sub.add_parser(action, help=help_text, description=help_text)
        p.set_defaults(_action_module=module_name)
        importlib.import_module(module_name).add_arguments(p)


def main(args: argparse.Namespace) -> int:
    return int(importlib.import_module(args._action_module).main(args) or 0)
