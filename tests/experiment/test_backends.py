"""The backends run any picklable task: in parallel, one torch thread each; a task that
raises is an error outcome; a worker that dies is a died outcome and the others go on."""

from __future__ import annotations

import os
import time

import pytest

from cathlog.experiment.backends import Job, LocalBackend, RayBackend
from tests.experiment import standins


def drain(backend, n: int, timeout_s: float = 120.0):
    outcomes = []
    deadline = time.monotonic() + timeout_s
    while len(outcomes) < n:
        assert time.monotonic() < deadline, f"only {len(outcomes)} of {n} outcomes"
        outcomes += backend.wait(timeout=1.0)
    return {o.key: o for o in outcomes}


def test_local_workers_run_in_parallel_processes_with_one_torch_thread():
    backend = LocalBackend(standins.whoami, workers=2)
    try:
        backend.submit(Job("a", 1, "x"))
        backend.submit(Job("b", 1, "y"))
        assert backend.free() == 0
        assert set(backend.running()) == {"a", "b"}
        got = drain(backend, 2)
    finally:
        backend.stop()
    pids = {got[k].result[0] for k in "ab"}
    assert len(pids) == 2 and os.getpid() not in pids  # two fresh processes, not this one
    assert all(got[k].status == "ok" and got[k].result[1] == 1 for k in "ab")
    assert (got["a"].result[2], got["b"].result[2]) == ("x", "y")


def test_a_worker_imports_the_learner_once_for_all_its_runs():
    # start-up (torch, SB3: seconds of CPU) is paid once per worker, not per run
    backend = LocalBackend(standins.learner_imports, workers=1)
    try:
        backend.submit(Job("first", 1, None))
        first = drain(backend, 1)["first"]
        backend.submit(Job("second", 1, None))
        second = drain(backend, 1)["second"]
    finally:
        backend.stop()
    assert first.status == second.status == "ok"
    assert first.result[0] == second.result[0]  # the same process ran both
    # the second run found SB3 imported (by the first, or at the worker's start)
    assert second.result[1] is True and second.result[2] < 0.01


def test_a_killed_worker_is_reported_and_the_others_finish(tmp_path):
    backend = LocalBackend(standins.die_once, workers=2)
    try:
        backend.submit(Job("dies", 1, str(tmp_path / "flag")))
        got = drain(backend, 1)
        assert got["dies"].status == "died"
        assert "killed by SIGKILL" in got["dies"].error
        # a replacement worker takes the next job; the same task now succeeds
        backend.submit(Job("dies", 2, str(tmp_path / "flag")))
        backend.submit(Job("other", 1, str(tmp_path / "flag")))
        again = drain(backend, 2)
    finally:
        backend.stop()
    assert again["dies"].status == "ok" and again["dies"].result == "second attempt"
    assert again["other"].status == "ok"


def test_a_task_that_raises_is_an_error_and_its_worker_lives_on():
    backend = LocalBackend(standins.refuse, workers=1)
    try:
        backend.submit(Job("bad", 1, "x"))
        got = drain(backend, 1)["bad"]
        assert got.status == "error" and got.cathlog_error
        assert got.error == "ConfigError: --thing 'x' is not a thing; pass a thing"
        assert "Traceback" in got.detail
        pid = got.worker
        backend.submit(Job("bad2", 1, "y"))
        assert drain(backend, 1)["bad2"].worker == pid  # the same process
    finally:
        backend.stop()


@pytest.mark.slow
def test_ray_tasks_report_errors_and_dead_workers(ray_instance, tmp_path):
    backend = RayBackend(standins.die_once)
    backend.start()
    try:
        assert backend.capacity == 2
        backend.submit(Job("dies", 1, str(tmp_path / "flag")))
        got = drain(backend, 1)["dies"]
        assert got.status == "died" and "Ray worker died" in got.error
        backend.submit(Job("dies", 2, str(tmp_path / "flag")))
        assert drain(backend, 1)["dies"].result == "second attempt"
    finally:
        backend.stop()
    refusing = RayBackend(standins.refuse)
    refusing.start()
    try:
        refusing.submit(Job("bad", 1, "x"))
        got = drain(refusing, 1)["bad"]
    finally:
        refusing.stop()
    assert got.status == "error" and got.cathlog_error and "--thing 'x'" in got.error
