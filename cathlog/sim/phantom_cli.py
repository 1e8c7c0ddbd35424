"""``cathlog phantom``: look at phantoms before training on them.

A group of subcommands, each a typed config and a function (``SUBCOMMANDS``; a generator of
phantom families adds itself there):

    cathlog phantom list                        # the built-ins, one line each
    cathlog phantom show NAME|PATH --out FILE.png
    cathlog phantom generate --family renal --seed 0 --count 50 --out DIR

``show`` draws the phantom as the camera sees it and as its contrast roadmap, with the vessel
ids, the file's branch points beside the junctions the perception finds in the image, the entry
and the target (:func:`cathlog.sim.phantom_view.draw_phantom`), prints the same as text with
warnings, and saves its config and the junction table next to the image (``FILE.png.json``).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

from cathlog.errors import ConfigError
from cathlog.untrusted import printable


@dataclass(frozen=True)
class PhantomListConfig:
    json: bool = False  # one JSON object per phantom instead of a table


@dataclass(frozen=True)
class PhantomShowConfig:
    phantom: str  # built-in name or path to a cathlog.phantom/1 file
    out: str  # the PNG to write (its folder is created)

    def __post_init__(self) -> None:
        if not self.out.lower().endswith(".png"):
            raise ConfigError(f"--out must name a .png file, got {self.out!r}")


def _add_list(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="one JSON object per phantom")


def _add_show(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "phantom",
        help="built-in name, path to a cathlog.phantom/1 JSON file, or one generated anatomy "
        "(family:renal?pool=1&seed=S)",
    )
    parser.add_argument("--out", required=True, help="the PNG to write, e.g. phantom.png")


def run_list(args: argparse.Namespace) -> int:
    from cathlog.sim.catheter import CatheterConfig, find_ostia
    from cathlog.sim.phantom import builtin_names, load_phantom

    config = PhantomListConfig(args.json)
    takeoff = CatheterConfig().ostium_takeoff_deg
    for name in builtin_names():
        p = load_phantom(name)
        points = sum(len({round(b, 6) for b, _ in br}) for br in p.branches.values())
        steep = sorted(find_ostia(p, takeoff))
        first = p.description.split(". ")[0].rstrip(".")
        row = {
            "name": name,
            "vessels": len(p.vessels),
            "branch_points": points,
            "route_mm": round(p.route_length(), 1),
            "target": p.target.vessel,
            "steep": steep,
            "description": first,
        }
        if config.json:
            print(json.dumps(row))
        else:
            steep_text = f", steep: {', '.join(steep)}" if steep else ""
            print(
                f"{name:12} {len(p.vessels)} vessels, {points} branch points, route "
                f"{p.route_length():5.1f} mm to {p.target.vessel}{steep_text}. {first}."
            )
    return 0


def run_show(args: argparse.Namespace) -> int:
    import cv2

    from cathlog.sim.phantom import load_phantom
    from cathlog.sim.phantom_view import describe_phantom, draw_phantom, inspect_phantom

    config = PhantomShowConfig(args.phantom, args.out)
    phantom = load_phantom(config.phantom)
    view = inspect_phantom(phantom)
    for line in describe_phantom(view):
        print(printable(line, 1000))  # vessel ids and names come from the file
    out = Path(config.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), draw_phantom(view)):
        raise ConfigError(f"--out {config.out!r}: cannot write the PNG there")
    record = {
        "config": asdict(config),
        "phantom": {"name": phantom.name, "path": phantom.path},
        "junctions": [
            {**asdict(ch), "distance_mm": ch.distance_mm if ch.found_px else None}
            for ch in view.checks
        ],
        "unmatched_px": view.unmatched_px.tolist(),
    }
    Path(f"{out}.json").write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")
    print(f"wrote {out} and {out}.json")
    return 0


def _add_generate(parser: argparse.ArgumentParser) -> None:
    # the generator's verb runs the expert demonstrator: it lives in cathlog.control
    from cathlog.control.phantom_generate import add_arguments

    add_arguments(parser)


def run_generate(args: argparse.Namespace) -> int:
    from cathlog.control.phantom_generate import main

    return main(args)


# subcommand -> (help, add its flags, run it)
SUBCOMMANDS: dict[str, tuple[str, Callable, Callable]] = {
    "list": ("list the built-in phantoms, one line each", _add_list, run_list),
    "show": (
        "draw a phantom as the camera sees it, with its junctions found in the image",
        _add_show,
        run_show,
    ),
    "generate": (
        "write solvable phantoms of an anatomy family (renal, arch, bifurcation)",
        _add_generate,
        run_generate,
    ),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="phantom_command", metavar="COMMAND", required=True)
    for name, (help_text, add, _run) in SUBCOMMANDS.items():
        add(sub.add_parser(name, help=help_text, description=help_text))


def main(args: argparse.Namespace) -> int:
    return SUBCOMMANDS[args.phantom_command][2](args)
