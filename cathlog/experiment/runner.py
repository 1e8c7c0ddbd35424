"""Run a study: the plan first, then every task on a backend, then the report and the views.

``run_experiment(config) -> ExperimentResult``. The study folder::

    plan.json                 the plan (written first) and its hash
    experiment-config.json    the full config of the latest invocation (runtime fields too)
    status.json               every task's state, attempt and worker, rewritten as they change
    expert/ dataset/ train/ eval/    the runs (plan.py), each with experiment-task.json last
    logs/<task>.attempt<N>.log       each attempt's output
    failed/<task>/attempt<N>/        what a run that failed for good had written (kept)
    report/                   report.html, study.rrd, ... (cathlog.analysis.write_report)
    views/*.rrd               rerun views: the expert's episodes, the first seed of each algorithm

Resuming. A task whose folder holds its marker for this plan is skipped; any other folder of
a task is deleted before the task runs (an interrupted run is redone from scratch). A folder
whose ``plan.json`` has another hash is refused unless ``overwrite`` (which deletes that
study's files, and only those); a non-empty folder without ``plan.json`` is always refused.

Failures. A task that raises is failed at once (the same input fails the same way); a task
whose worker process died is run again, from scratch, up to ``retries`` times, then failed.
A failed run's folder moves to ``failed/`` so the plan's tree holds only finished runs (and
the runs in flight); the tasks that need it are not run; the others go on. Ctrl-C (or
SIGTERM) stops the workers, deletes the folders of the runs they were running, keeps every
finished one and says how to resume.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

from cathlog.errors import ExperimentError
from cathlog.experiment.backends import WORKER_NAME, Job, Outcome, make_backend
from cathlog.experiment.config import ExperimentConfig
from cathlog.experiment.folder import (
    CONFIG_FILE,
    FAILED,
    STATUS_FILE,
    ExperimentResult,
    prepare_study,
    study_lock,
)
from cathlog.experiment.plan import Plan, Task, build_plan
from cathlog.experiment.summary import finish
from cathlog.experiment.tasks import (
    TaskCall,
    clear,
    execute_task,
    is_done,
    log_path,
    read_marker,
)
from cathlog.fileio import write_json_atomic
from cathlog.progress import progress

# kinds in the order ready tasks are started: the ones others wait for first
_PRIORITY = {"expert": 0, "dataset": 1, "train": 2, "eval": 3}


# --- the run -------------------------------------------------------------------------------------


class _Study:
    """The scheduler's state: which tasks are done, running, failed, blocked or waiting."""

    def __init__(self, root: Path, plan: Plan, config: ExperimentConfig, say: Callable):
        self.root, self.plan, self.config, self.say = root, plan, config, say
        self.state: dict[str, str] = {}
        self.attempts: dict[str, int] = {}
        self.where: dict[str, str] = {}
        self.result = ExperimentResult(root=root, plan=plan)
        for t in plan.tasks:
            done = is_done(root, t, plan.hash)
            self.state[t.id] = "done" if done else "waiting"
            if done:
                self.result.kept.append(t.id)

    def count(self, state: str) -> int:
        return sum(1 for s in self.state.values() if s == state)

    def ready(self) -> list[Task]:
        tasks = [
            t
            for t in self.plan.tasks
            if self.state[t.id] == "waiting" and all(self.state[d] == "done" for d in t.deps)
        ]
        return sorted(tasks, key=lambda t: _PRIORITY[t.kind])

    def block_dependents(self, task_id: str) -> None:
        for t in self.plan.tasks:
            if task_id in t.deps and self.state[t.id] == "waiting":
                self.state[t.id] = "blocked"
                self.result.blocked.append(t.id)
                self.block_dependents(t.id)

    def write_status(self) -> None:
        tasks = {
            t.id: {
                "state": self.state[t.id],
                "attempt": self.attempts.get(t.id, 0),
                **({"worker": self.where[t.id]} if t.id in self.where else {}),
                **({"error": self.result.failed[t.id]} if t.id in self.result.failed else {}),
            }
            for t in self.plan.tasks
        }
        counts = {s: self.count(s) for s in ("done", "running", "waiting", "failed", "blocked")}
        write_json_atomic(
            self.root / STATUS_FILE,
            {"plan": self.plan.hash, "driver_pid": os.getpid(), "counts": counts, "tasks": tasks},
        )

    def remaining_weight(self) -> int:
        return sum(t.weight for t in self.plan.tasks if self.state[t.id] not in ("done",))

    def postfix(self) -> dict[str, Any]:
        total = len(self.plan.tasks)
        out = {
            "runs": f"{self.count('done')}/{total} done",
            "running": self.count("running"),
            "left": self.count("waiting"),
        }
        if self.count("failed") or self.count("blocked"):
            out["failed"] = self.count("failed") + self.count("blocked")
        return out


def _finished_line(task: Task, marker: dict[str, Any]) -> str:
    r = marker.get("result") or {}
    wall = f"{marker.get('wall_s', 0):.0f} s"
    if task.kind == "train":
        return (
            f"done {task.id}: training success {r.get('success_rate', 0):.0%}, last "
            f"{min(50, r.get('episodes', 50))} "
            f"{r.get('last50_success_rate', 0):.0%}, {r.get('interventions', 0)} interventions "
            f"({wall})"
        )
    if task.kind == "eval":
        return f"done {task.id}: success {r.get('successes')}/{r.get('episodes')} ({wall})"
    if task.kind == "expert":
        return (
            f"done {task.id}: {r.get('successes')}/{r.get('episodes')} demonstrations succeeded "
            f"({wall})"
        )
    return f"done {task.id}: {r.get('episodes')} episodes, {r.get('frames')} frames ({wall})"


def _log_tail(path: Path, lines: int = 12) -> str:
    try:
        text = path.read_text(errors="replace").rstrip().splitlines()
    except OSError:
        return ""
    return "\n".join(f"    {line}" for line in text[-lines:])


def _move_to_failed(root: Path, task: Task, attempt: int) -> None:
    folder = root / task.id
    if not folder.exists():
        return
    dest = root / FAILED / task.slug / f"attempt{attempt}"
    if dest.exists():
        shutil.rmtree(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    os.replace(folder, dest)


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM (a CI timeout, `kill`) stops the study as Ctrl-C does."""

    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def run_experiment(
    config: ExperimentConfig,
    *,
    task_fn: Callable[[TaskCall], Any] = execute_task,
    stream: IO[str] | None = None,
    out: IO[str] | None = None,
) -> ExperimentResult:
    """Run (or resume) the study ``config`` describes (module docstring). Progress goes to
    ``stream`` (stderr), the final summary to ``out`` (stdout). ``task_fn`` runs each task
    in the workers (:func:`~cathlog.experiment.tasks.execute_task`; tests pass wrappers)."""
    import multiprocessing

    if multiprocessing.current_process().name == WORKER_NAME:
        raise ExperimentError(
            "run_experiment was called while a worker process imported the main script: a "
            'script that runs a study must call it under `if __name__ == "__main__":` '
            "(the spawn start method imports the script in every worker process)"
        )
    stream = stream or sys.stderr
    out = out or sys.stdout
    start = time.monotonic()
    plan = build_plan(config)
    root = config.out_dir
    with study_lock(root):
        resuming = prepare_study(root, plan, config.overwrite)
        write_json_atomic(root / CONFIG_FILE, config.to_dict())
        study = _Study(root, plan, config, say=None)
        remaining = study.remaining_weight()
        bar = progress(
            total=max(1, remaining),
            desc="experiment",
            unit="ep",
            stream=stream,
            disable=not config.progress or remaining == 0,  # nothing to run: no bar
        )

        def say(text: str) -> None:
            if not config.progress:
                return
            if hasattr(bar, "fp") and not bar.disable:  # tqdm: print above the bar
                from tqdm import tqdm

                tqdm.write(text, file=stream)
            else:
                print(text, file=stream, flush=True)

        study.say = say
        kept = len(study.result.kept)
        say(
            f"cathlog experiment: {len(plan.tasks)} runs in {root} ("
            + (f"resuming: {kept} finished before, kept" if resuming else "new plan")
            + f"; backend {config.backend}, "
            + (f"{config.worker_count} workers)" if config.backend == "local" else "Ray)")
        )
        try:
            with bar, _sigterm_as_interrupt():
                _schedule(study, config, task_fn, bar)
        except KeyboardInterrupt:
            study.write_status()
            print(
                f"cathlog experiment: interrupted; {len(study.result.done)} of "
                f"{len(plan.tasks)} runs finished and kept in {root}; the runs in flight are "
                "redone from scratch when you run the same command again",
                file=stream,
                flush=True,
            )
            raise
        study.write_status()
        result = study.result
        finish(result, config, out=out, say=say)
        result.wall_s = time.monotonic() - start
        return result


def _schedule(study: _Study, config: ExperimentConfig, task_fn, bar) -> None:
    root, plan = study.root, study.plan
    if not study.ready() and not study.count("waiting"):
        return
    backend = make_backend(config.backend, task_fn, config.workers, config.ray_address)
    running: dict[str, Job] = {}
    try:
        backend.start()
        while True:
            for task in study.ready():
                if backend.free() <= 0:
                    break
                attempt = study.attempts.get(task.id, 0) + 1
                study.attempts[task.id] = attempt
                call = TaskCall(str(root.resolve()), task.to_dict(), plan.hash, attempt)
                job = Job(task.id, attempt, call)
                backend.submit(job)
                running[task.id] = job
                study.state[task.id] = "running"
            study.where = dict(backend.running())
            study.write_status()
            bar.set_postfix(study.postfix())
            # a heartbeat: the elapsed time moves on a terminal, and a CI log gets a line
            # every few seconds (throttled) while long runs have nothing to report
            if hasattr(bar, "refresh"):
                bar.refresh()
            else:
                bar.update(0)
            if not running:
                break
            for outcome in backend.wait(timeout=1.0):
                running.pop(outcome.key, None)
                _handle(study, outcome, bar)
    except KeyboardInterrupt:
        backend.stop()
        for key in running:
            study.state[key] = "waiting"
            clear(root / key, root)  # unfinished: redone from scratch on the next run
        raise
    finally:
        backend.stop()


def _handle(study: _Study, outcome: Outcome, bar) -> None:
    root, plan, config = study.root, study.plan, study.config
    task = plan.task(outcome.key)
    study.where.pop(task.id, None)
    attempt = outcome.attempt
    log = log_path(root, task, attempt)
    if outcome.status == "ok" and is_done(root, task, plan.hash):
        study.state[task.id] = "done"
        study.result.ran.append(task.id)
        if attempt > 1:
            study.result.retried[task.id] = attempt
        bar.update(task.weight)
        study.say(_finished_line(task, read_marker(root, task)))
        return
    if outcome.status == "died" and attempt <= config.retries:
        study.state[task.id] = "waiting"  # the next attempt clears its folder first
        study.say(
            f"retrying {task.id}: {outcome.error} during attempt {attempt}; redone from scratch "
            f"(attempt {attempt + 1} of {config.retries + 1})"
        )
        return
    why = outcome.error or "finished without its outputs"
    if outcome.status == "died":
        why += f" (attempt {attempt} of {config.retries + 1})"
    study.state[task.id] = "failed"
    study.result.failed[task.id] = why
    _move_to_failed(root, task, attempt)
    study.block_dependents(task.id)
    bar.update(task.weight)
    tail = _log_tail(log)
    where = f"\n  log: {log}" if log.exists() else ""
    study.say(
        f"FAILED {task.id}: {why}{where}"
        + (f"\n{tail}" if tail and not outcome.cathlog_error else "")
    )


def load_done_runs(root: Path, plan: Plan, kinds=("train", "eval")) -> list[Path]:
    """The folders of the finished runs of ``kinds`` (what the report reads)."""
    return [root / t.id for t in plan.tasks if t.kind in kinds and is_done(root, t, plan.hash)]
