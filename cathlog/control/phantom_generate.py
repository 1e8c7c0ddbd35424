"""``cathlog phantom generate``: write solvable phantoms of an anatomy family.

    cathlog phantom generate --family renal --seed 0 --count 50 --out phantoms/renal

Seeds ``S, S+1, ...`` each give the family's anatomy of that seed (:func:`cathlog.sim.
families.generate`: candidates redrawn until one passes the geometric checks), which is kept
when the expert demonstrator solves it (:mod:`cathlog.control.solvable`: k of k episodes);
an unsolvable one is rejected and the next seed drawn, until ``--count`` are written. So a
file ``renal-000123.json`` is exactly what ``--phantom family:renal`` runs in an episode reset
with seed 123. Beside the files: ``generate-config.json``, ``generate-report.json`` (per seed:
geometric rejections, the expert's verdict, generation and check time) and ``sheet.png``, a
contact sheet of the phantoms as ``cathlog phantom show`` draws them (the camera's view, the
file's branch points beside the junctions found in the image).
"""

from __future__ import annotations

import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from cathlog.control import solvable  # called through the module: a test stands in for it
from cathlog.errors import ConfigError
from cathlog.progress import progress as bar_of
from cathlog.sim.catalog import load_phantom
from cathlog.sim.families import FAMILIES, GENERATOR_VERSION, generate
from cathlog.sim.phantom_view import draw_phantom, inspect_phantom

CONFIG_FILE = "generate-config.json"
REPORT_FILE = "generate-report.json"
SHEET_FILE = "sheet.png"
CHECKS = ("expert", "geometry")
SHEET_TILES = 24  # phantoms on the contact sheet at most


@dataclass(frozen=True)
class GenerateConfig:
    family: str  # the anatomy family: renal | arch | bifurcation
    out: str  # the folder the phantom files are written to
    seed: int = 0  # the first family seed tried
    count: int = 1  # phantoms to write
    # expert: keep only phantoms the demonstrator solves; geometry: the geometric checks only
    check: Literal["expert", "geometry"] = "expert"
    check_episodes: int = 2  # k of k demonstrator episodes must succeed
    max_seeds: int = 0  # seeds tried before giving up; 0 = 2 x count + 10
    jobs: int = 1  # worker processes for the expert check
    overwrite: bool = False  # replace phantom files already in --out
    sheet: bool = True  # write sheet.png, a contact sheet of the phantoms

    def __post_init__(self) -> None:
        if self.family not in FAMILIES:
            raise ConfigError(f"--family must be one of {', '.join(FAMILIES)}, got {self.family!r}")
        if not self.out:
            raise ConfigError("--out is required: the folder to write the phantom files to")
        if self.seed < 0:
            raise ConfigError(f"--seed must be >= 0, got {self.seed}")
        if self.count < 1:
            raise ConfigError(f"--count must be >= 1, got {self.count}")
        if self.check not in CHECKS:
            raise ConfigError(f"--check must be one of {', '.join(CHECKS)}, got {self.check!r}")
        if self.check_episodes < 1:
            raise ConfigError(f"--check-episodes must be >= 1, got {self.check_episodes}")
        if self.max_seeds < 0 or (self.max_seeds and self.max_seeds < self.count):
            raise ConfigError(f"--max-seeds must be 0 or >= --count, got {self.max_seeds}")
        if self.jobs < 1:
            raise ConfigError(f"--jobs must be >= 1, got {self.jobs}")

    @property
    def seeds_limit(self) -> int:
        return self.max_seeds or 2 * self.count + 10


def _one(family: str, seed: int, check: str, episodes: int) -> dict:
    """Generate and check one seed (in a worker process): plain values back."""
    start = time.perf_counter()
    g = generate(family, seed)
    generate_s = time.perf_counter() - start
    row = {
        "seed": seed,
        "name": g.phantom.name,
        "attempt": g.attempt,
        "geometric_rejections": [list(r) for r in g.rejected],
        "generate_s": generate_s,
        "text": g.text,
        "solved": True,
        "expert": None,
        "check_s": 0.0,
    }
    if check == "expert":
        v = solvable.check_solvable(g.phantom, solvable.SolvableConfig(episodes=episodes))
        row.update(
            solved=v.solved,
            check_s=v.seconds,
            expert={"successes": v.successes, "episodes": v.episodes, "failures": v.failures},
        )
    return row


def _refuse_existing(config: GenerateConfig, out: Path) -> None:
    existing = sorted(out.glob(f"{config.family}-*.json")) if out.is_dir() else []
    if existing and not config.overwrite:
        raise ConfigError(
            f"--out {str(out)!r} already holds {config.family} phantoms ({existing[0].name}, "
            "...); pass --overwrite to replace the files written now, or choose another --out"
        )


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.partial-{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


def generate_phantoms(config: GenerateConfig, *, progress: bool = True) -> dict:
    """Write ``config.count`` phantoms to ``config.out``; returns the report (also written)."""
    out = Path(config.out)
    _refuse_existing(config, out)
    out.mkdir(parents=True, exist_ok=True)
    _write_atomic(out / CONFIG_FILE, json.dumps(asdict(config), indent=2) + "\n")
    rows: list[dict] = []
    accepted: list[dict] = []
    seeds = iter(range(config.seed, config.seed + config.seeds_limit))
    bar = bar_of(
        total=config.count, desc=f"generate {config.family}", unit="ph", disable=not progress
    )
    pool = ProcessPoolExecutor(config.jobs) if config.jobs > 1 else None
    try:
        with bar:
            while len(accepted) < config.count:
                batch = [s for _, s in zip(range(max(1, config.jobs)), seeds, strict=False)]
                if not batch:
                    break
                args = ([config.family] * len(batch), batch, [config.check] * len(batch))
                args += ([config.check_episodes] * len(batch),)
                results = list(pool.map(_one, *args) if pool else map(_one, *args))
                for row in results:  # in seed order, so the kept set does not depend on --jobs
                    if len(accepted) >= config.count:
                        break
                    text = row.pop("text")
                    if row["solved"]:
                        row["file"] = f"{config.family}-{row['seed']:06d}.json"
                        _write_atomic(out / row["file"], text)
                        accepted.append(row)
                        bar.update(1)
                    rows.append(row)
                bar.set_postfix(rejected=len(rows) - len(accepted))
    finally:
        if pool is not None:
            pool.shutdown()
    if len(accepted) < config.count:
        raise ConfigError(
            f"only {len(accepted)} of {config.count} {config.family} phantoms were solvable in "
            f"{config.seeds_limit} seeds from {config.seed}; raise --max-seeds"
        )
    report = _report(config, rows, GENERATOR_VERSION)
    _write_atomic(out / REPORT_FILE, json.dumps(report, indent=2, default=str) + "\n")
    if config.sheet:
        phantoms = [load_phantom(out / r["file"]) for r in accepted[:SHEET_TILES]]
        import cv2

        cv2.imwrite(str(out / SHEET_FILE), contact_sheet(phantoms))
    return report


def _report(config: GenerateConfig, rows: list[dict], version: str) -> dict:
    kept = [r for r in rows if r["solved"]]
    geometric = sum(r["attempt"] for r in rows)
    return {
        "config": asdict(config),
        "generator": version,
        "rule": (
            f"kept when the demonstrator succeeds in {config.check_episodes} of "
            f"{config.check_episodes} episodes (seeds 0..{config.check_episodes - 1})"
            if config.check == "expert"
            else "geometric checks only"
        ),
        "totals": {
            "seeds": len(rows),
            "accepted": len(kept),
            "expert_rejected": len(rows) - len(kept),
            "expert_rejected_fraction": (len(rows) - len(kept)) / max(1, len(rows)),
            "geometric_rejections": geometric,
            "geometric_rejected_fraction": geometric / max(1, geometric + len(rows)),
            "generate_ms_mean": 1000 * float(np.mean([r["generate_s"] for r in rows])),
            "check_s_mean": float(np.mean([r["check_s"] for r in rows])),
            "last_seed": rows[-1]["seed"] if rows else config.seed,
        },
        "seeds": rows,
    }


# --- the contact sheet ------------------------------------------------------------------------


def show_image(phantom) -> np.ndarray:
    """(H, W, 3) BGR: the camera panel of ``cathlog phantom show`` (vessel ids, the file's
    branch points beside the junctions found in the image, entry and target)."""
    view = inspect_phantom(phantom)
    spec = view.camera.spec
    return draw_phantom(view)[: spec.height_px, : spec.width_px]


def contact_sheet(phantoms, cols: int = 4, tile: tuple[int, int] = (480, 360)) -> np.ndarray:
    """The phantoms' :func:`show_image` s in a grid (BGR, ``tile`` px each)."""
    import cv2

    tiles = [cv2.resize(show_image(p), tile, interpolation=cv2.INTER_AREA) for p in phantoms]
    while len(tiles) % cols:
        tiles.append(np.full_like(tiles[0], 255))
    rows = [np.hstack(tiles[i : i + cols]) for i in range(0, len(tiles), cols)]
    return np.vstack(rows)
