"""The study folder: the names a study writes at its top level, its lock, its preparation
(a new plan, or the check of the one there to resume), and what a run of it returns.

The layout is :mod:`cathlog.experiment.runner`'s docstring; the runner schedules the tasks,
:mod:`cathlog.experiment.summary` writes the report and views into the folder at the end.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from cathlog.errors import ExperimentError
from cathlog.experiment.plan import PLAN_FILE, Plan, plan_difference, read_plan, write_plan
from cathlog.experiment.tasks import LOGS

CONFIG_FILE = "experiment-config.json"
STATUS_FILE = "status.json"
LOCK_FILE = ".experiment.lock"
FAILED = "failed"
REPORT = "report"
VIEWS = "views"
# every name a study writes at its top level: --overwrite deletes these and nothing else
STUDY_ENTRIES = (
    PLAN_FILE,
    CONFIG_FILE,
    STATUS_FILE,
    "expert",
    "dataset",
    "train",
    "eval",
    LOGS,
    FAILED,
    REPORT,
    VIEWS,
)


@dataclass
class ExperimentResult:
    root: Path
    plan: Plan
    ran: list[str] = field(default_factory=list)  # finished in this invocation
    kept: list[str] = field(default_factory=list)  # finished before, skipped
    failed: dict[str, str] = field(default_factory=dict)  # task -> why
    blocked: list[str] = field(default_factory=list)  # not run: a task it needs failed
    retried: dict[str, int] = field(default_factory=dict)  # task -> attempts it took
    report: Path | None = None  # report.html
    rrd: list[Path] = field(default_factory=list)  # study.rrd and the views
    results: str = ""  # the results table as printed
    bytes: int = 0  # the study folder's size at the end
    sizes: dict[str, int] = field(default_factory=dict)  # per top-level entry
    wall_s: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.failed and not self.blocked

    @property
    def done(self) -> list[str]:
        return [*self.kept, *self.ran]


@contextlib.contextmanager
def study_lock(root: Path) -> Iterator[None]:
    """One invocation at a time per study folder."""
    root.mkdir(parents=True, exist_ok=True)
    with open(root / LOCK_FILE, "a+") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "?"
            raise ExperimentError(
                f"--out {root}: another `cathlog experiment` is running in this folder (pid "
                f"{holder}); wait for it to finish or stop it, or choose another --out"
            ) from None
        handle.seek(0)
        handle.truncate()
        handle.write(str(os.getpid()))
        handle.flush()
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def prepare_study(root: Path, plan: Plan, overwrite: bool) -> bool:
    """Write the plan into ``root`` or check the one there; True when resuming."""
    if (root / PLAN_FILE).exists():
        old, recorded = read_plan(root)
        if recorded == plan.hash == old.hash:
            return True
        if recorded != old.hash and not overwrite:
            raise ExperimentError(
                f"{root / PLAN_FILE} was edited or is damaged (its content does not match the "
                "hash recorded with it), so its runs cannot be trusted to be of this plan; "
                "pass --overwrite to start the study again, or choose another --out"
            )
        if not overwrite:
            raise ExperimentError(
                f"--out {root} holds a study of another plan ({plan_difference(old, plan)}); "
                "pass --overwrite to replace it (its runs are deleted), or choose another --out"
            )
        remove_study(root)
    else:
        others = sorted(p.name for p in root.iterdir() if p.name != LOCK_FILE)
        if others:
            raise ExperimentError(
                f"--out {root} is not empty ({', '.join(others[:4])}"
                f"{', ...' if len(others) > 4 else ''}) and holds no {PLAN_FILE}, so it is not "
                "a study folder; choose another --out (nothing in it was touched)"
            )
    write_plan(root, plan)
    return False


def remove_study(root: Path) -> None:
    """Delete what a study wrote in ``root`` (:data:`STUDY_ENTRIES` and the converter's
    hidden staging folders), nothing else."""
    for name in STUDY_ENTRIES:
        path = root / name
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        elif path.exists() or path.is_symlink():
            path.unlink()
    for staging in root.glob(".dataset.partial-*"):
        shutil.rmtree(staging, ignore_errors=True)


def folder_bytes(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file() and not p.is_symlink())
