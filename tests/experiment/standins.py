"""Stand-in task functions for the backends (importable by spawned and Ray workers)."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

from cathlog import testpoint
from cathlog.errors import ConfigError
from cathlog.experiment.tasks import TaskCall, execute_task


def whoami(payload):
    """(pid, torch threads, payload), after a short wait so that two jobs overlap."""
    import torch

    time.sleep(0.5)
    return os.getpid(), torch.get_num_threads(), payload


def learner_imports(payload):
    """(pid, whether SB3 was imported before this task, CPU s this task spent importing it)."""
    import sys

    before = "stable_baselines3" in sys.modules
    start = time.process_time()
    import stable_baselines3  # noqa: F401

    return os.getpid(), before, time.process_time() - start


def refuse(payload):
    raise ConfigError(f"--thing {payload!r} is not a thing; pass a thing")


def die_once(payload):
    """SIGKILL this process the first time (``payload``: a path that remembers it)."""
    flag = Path(payload)
    if not flag.exists():
        flag.write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
        time.sleep(10)
    return "second attempt"


def die_always(payload):
    os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(10)


def held_evals(call: TaskCall):
    """Evaluations stop at test point ``experiment.eval-started`` (the test holds them there,
    see tests/testpoints.py), so an interrupt finds one in flight."""
    if call.task["kind"] == "eval":
        testpoint.reached("experiment.eval-started")
    return execute_task(call)


def held_first_training(call: TaskCall):
    """The first attempt of a training run stops at test point ``train.episode-ended`` (the
    test kills it there); the retry runs through."""
    if call.task["kind"] != "train" or call.attempt != 1:
        os.environ.pop(testpoint.ENV, None)
    return execute_task(call)


def die_on_sac_eil(call: TaskCall):
    """The sac-eil run's worker is killed once it has started writing."""
    if "sac-eil" in call.task["id"]:
        root = Path(call.root)
        folder = root / call.task["id"]
        folder.mkdir(parents=True)
        (folder / "train.mcap").write_bytes(b"half a recording")
        os.kill(os.getpid(), signal.SIGKILL)
        time.sleep(10)
    return execute_task(call)
