"""One task, run in a worker process (local or a Ray task): ``execute_task(call) -> dict``.

Each kind calls cathlog's own API, never the CLI: ``cathlog.record.session.run`` (the
demonstrator), ``cathlog.datasets.convert``, ``cathlog.train.train``,
``cathlog.train.evaluation``. A task

1. checks that the study folder it was given holds this plan (on a cluster: that this node
   reaches the shared folder), else :class:`ExperimentError`;
2. deletes whatever its folder holds (an interrupted or killed attempt: redone from scratch);
3. runs with its output (stdout, stderr, the recorder's process) going to
   ``logs/<task>.attempt<N>.log`` in the study folder;
4. writes ``experiment-task.json`` into its folder last, atomically: the completion marker.

A folder without a valid marker is not a finished run, whatever else it holds; the study's
report reads only marked folders.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import sys
import time
import traceback
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cathlog import constants as K
from cathlog import untrusted
from cathlog.datasets import ConvertConfig, convert
from cathlog.errors import ExperimentError
from cathlog.experiment.plan import PLAN_FILE, Task
from cathlog.fileio import write_json_atomic
from cathlog.record.session import RecordConfig, run
from cathlog.train.config import EvalConfig, train_config_from_dict
from cathlog.train.expert_data import load_expert_data
from cathlog.train.run import train
from cathlog.untrusted import trusted_marker

MARKER = "experiment-task.json"
LOGS = "logs"
# files a finished task of each kind has beside its marker (the callee's own markers last)
OUTPUTS = {
    "expert": ("run.mcap", "record-config.json"),
    "dataset": ("meta/info.json", "meta/cathlog.json"),
    "train": ("train.mcap", "checkpoints/final.zip", "summary.json"),
    "eval": ("eval.mcap", "eval-summary.json"),
}


@dataclass(frozen=True)
class TaskCall:
    """What a worker receives: the study folder, the task, the plan's hash, the attempt."""

    root: str
    task: dict[str, Any]  # Task.to_dict()
    plan_hash: str
    attempt: int = 1
    # the limits on untrusted files in force where the study was started (--limit): workers
    # are fresh processes (spawn, Ray) that would otherwise run with the defaults
    limits: untrusted.Limits = field(default_factory=untrusted.limits)

    @property
    def task_id(self) -> str:
        return str(self.task["id"])


def log_path(root: Path, task: Task, attempt: int) -> Path:
    return root / LOGS / f"{task.slug}.attempt{attempt}.log"


def is_done(root: Path, task: Task, plan_hash: str) -> bool:
    """The task's folder holds its marker for this plan and every output of its kind; the
    marker and the JSON outputs (``summary.json``, ...) must read as JSON objects. A marker or
    summary that is corrupt, too large or not a regular file proves nothing: the task is redone
    (:func:`cathlog.untrusted.trusted_marker`)."""
    folder = root / task.id
    marker = trusted_marker(folder / MARKER)
    if marker is None or marker.get("task") != task.id or marker.get("plan") != plan_hash:
        return False
    for name in OUTPUTS[task.kind]:
        path = folder / name
        if not path.exists():
            return False
        if path.suffix == ".json" and trusted_marker(path) is None:
            return False
    return True


def read_marker(root: Path, task: Task) -> dict[str, Any]:
    return trusted_marker(root / task.id / MARKER) or {}


def clear(folder: Path, root: Path) -> None:
    """Delete a task's folder (never anything outside the study folder)."""
    folder, root = folder.resolve(), root.resolve()
    assert folder != root and root in folder.parents, f"{folder} is not inside {root}"
    if folder.is_dir() and not folder.is_symlink():
        shutil.rmtree(folder)
    elif folder.exists() or folder.is_symlink():
        folder.unlink()


def check_reachable(root: Path, plan_hash: str) -> None:
    """This process sees the study folder and its plan (a cluster node without the shared
    folder, or with another study at that path, is refused before it writes anything)."""
    found = (trusted_marker(root / PLAN_FILE) or {}).get("hash")
    if found != plan_hash:
        what = "no plan" if found is None else "another study's plan"
        raise ExperimentError(
            f"{root / PLAN_FILE}: {what} on host {socket.gethostname()}; every Ray node must "
            "see the study folder at the same path (a shared filesystem; README, 'Ray "
            "cluster'), or use --backend local"
        )


@contextlib.contextmanager
def redirected(path: Path) -> Iterator[None]:
    """stdout and stderr of this process (file descriptors 1 and 2, so child processes and C
    libraries too) go to ``path`` for the duration."""
    path.parent.mkdir(parents=True, exist_ok=True)
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with open(path, "ab", buffering=0) as log:
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        try:
            yield
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])


def execute_task(call: TaskCall) -> dict[str, Any]:
    """Run one task (module docstring); returns what its marker holds."""
    os.environ.setdefault("HF_HUB_OFFLINE", "1")  # nothing in a study reaches the Hub
    import torch

    torch.set_num_threads(1)
    untrusted.set_limits(call.limits)
    root = Path(call.root)
    task = Task.from_dict(call.task)
    check_reachable(root, call.plan_hash)
    folder = root / task.id
    clear(folder, root)
    start = time.monotonic()
    with redirected(log_path(root, task, call.attempt)):
        print(f"{task.kind} {task.id}, attempt {call.attempt}, host {socket.gethostname()}")
        try:
            result = RUNNERS[task.kind](root, task)
        except BaseException:
            traceback.print_exc()
            raise
    marker = {
        "task": task.id,
        "kind": task.kind,
        "plan": call.plan_hash,
        "attempt": call.attempt,
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "wall_s": round(time.monotonic() - start, 3),  # display only; no recording reads it
        "result": result,
    }
    write_json_atomic(folder / MARKER, marker)
    return marker


# --- the four kinds ------------------------------------------------------------------------------


def _expert(root: Path, task: Task) -> dict[str, Any]:
    config = RecordConfig(**{**task.config, "out": str(root / task.config["out"])})
    r = run(config, progress=False)
    return {**r, "path": str(Path(str(r["path"])).relative_to(root))}


def _dataset(root: Path, task: Task) -> dict[str, Any]:
    c = task.config
    config = ConvertConfig(
        **{
            **c,
            "sources": tuple(str(root / s) for s in c["sources"]),
            "out": str(root / c["out"]),
            "progress": False,
        }
    )
    r = convert(config)
    return {"episodes": r.episodes, "frames": r.frames, "bytes": r.bytes}


# expert transitions once per worker process and dataset (several GAIL runs read the same)
_EXPERT_CACHE: dict[tuple[str, int], Any] = {}


def _expert_data(path: Path, observation: str):
    """The dataset's transitions, checked against the run's observation fields."""
    mtime = (path / "meta" / "cathlog.json").stat().st_mtime_ns
    key = (str(path.resolve()), mtime, observation)
    if key not in _EXPERT_CACHE:
        _EXPERT_CACHE.clear()
        _EXPERT_CACHE[key] = load_expert_data(path, K.obs_names(observation))
    return _EXPERT_CACHE[key]


def _train(root: Path, task: Task) -> dict[str, Any]:
    import dataclasses

    config = train_config_from_dict(task.config)
    expert = None
    if config.expert_data:
        expert_path = root / config.expert_data
        expert = _expert_data(expert_path, config.env.observation)
        config = dataclasses.replace(config, expert_data=str(expert_path))
    config = dataclasses.replace(config, out=str(root / config.out), progress=False)
    r = train(config, expert=expert)
    return _relative(r.to_dict(), root)


def _eval(root: Path, task: Task) -> dict[str, Any]:
    # torch and SB3 load when an evaluation task runs (start-up cost of the workers' imports)
    from cathlog.train.evaluation import evaluate

    c = task.config
    config = EvalConfig(
        **{
            **c,
            "checkpoint": str(root / c["checkpoint"]),
            "out": str(root / c["out"]),
            "progress": False,
        }
    )
    r = evaluate(config)
    return _relative(r.to_dict(), root)


def _relative(result: dict[str, Any], root: Path) -> dict[str, Any]:
    """Paths inside the study folder as relative paths (the folder may move)."""
    out = {}
    for key, value in result.items():
        if isinstance(value, str) and value.startswith(str(root)):
            value = os.path.relpath(value, root)
        out[key] = value
    return out


RUNNERS = {"expert": _expert, "dataset": _dataset, "train": _train, "eval": _eval}
