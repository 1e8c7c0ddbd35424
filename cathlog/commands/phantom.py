"""``cathlog phantom``: look at phantoms before training on them.

A group of subcommands, each a typed config, its flags and a function (``SUBCOMMANDS``):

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

import cv2

from cathlog.commands._flags import ConfigFlags, Flag
from cathlog.control.phantom_generate import GenerateConfig, generate_phantoms
from cathlog.errors import ConfigError
from cathlog.sim.catalog import load_phantom
from cathlog.sim.catheter import CatheterConfig, find_ostia
from cathlog.sim.families import FAMILIES
from cathlog.sim.phantom import builtin_names
from cathlog.sim.phantom_view import describe_phantom, draw_phantom, inspect_phantom
from cathlog.untrusted import printable


@dataclass(frozen=True)
class PhantomListConfig:
    json: bool = False  # print one JSON object per phantom instead of a table


@dataclass(frozen=True)
class PhantomShowConfig:
    # built-in name, path to a cathlog.phantom/1 JSON file, or one generated anatomy
    # (family:renal?pool=1&seed=S)
    phantom: str
    out: str  # the PNG to write, e.g. phantom.png (its folder is created)

    def __post_init__(self) -> None:
        if not self.out.lower().endswith(".png"):
            raise ConfigError(f"--out must name a .png file, got {self.out!r}")


LIST_FLAGS = ConfigFlags(PhantomListConfig)
SHOW_FLAGS = ConfigFlags(PhantomShowConfig, [Flag("phantom", "phantom"), "out"])
GENERATE_FLAGS = ConfigFlags(
    GenerateConfig,
    [
        Flag("family", choices=tuple(FAMILIES)),
        "seed",
        "count",
        "out",
        "check",
        "check_episodes",
        "max_seeds",
        "jobs",
        "overwrite",
        "sheet",
    ],
)


def run_list(args: argparse.Namespace) -> int:
    config = LIST_FLAGS.build(args)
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
    config = SHOW_FLAGS.build(args)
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


def run_generate(args: argparse.Namespace) -> int:
    config = GENERATE_FLAGS.build(args)
    report = generate_phantoms(config)
    t = report["totals"]
    print(
        f"wrote {t['accepted']} {config.family} phantoms to {config.out} from seeds "
        f"{config.seed}..{t['last_seed']}: {t['expert_rejected']} rejected by the expert "
        f"({t['expert_rejected_fraction']:.1%}), {t['geometric_rejections']} candidates redrawn "
        f"by the geometric checks; {t['generate_ms_mean']:.0f} ms to generate a phantom, "
        f"{t['check_s_mean']:.2f} s to check it"
    )
    return 0


# subcommand -> (help, add its flags, run it)
SUBCOMMANDS: dict[str, tuple[str, ConfigFlags, Callable]] = {
    "list": ("list the built-in phantoms, one line each", LIST_FLAGS, run_list),
    "show": (
        "draw a phantom as the camera sees it, with its junctions found in the image",
        SHOW_FLAGS,
        run_show,
    ),
    "generate": (
        "write solvable phantoms of an anatomy family (renal, arch, bifurcation)",
        GENERATE_FLAGS,
        run_generate,
    ),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="phantom_command", metavar="COMMAND", required=True)
    for name, (help_text, flags, _run) in SUBCOMMANDS.items():
        flags.add_to(sub.add_parser(name, help=help_text, description=help_text))


def main(args: argparse.Namespace) -> int:
    return SUBCOMMANDS[args.phantom_command][2](args)
