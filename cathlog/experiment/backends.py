"""Where the runs run: worker processes on this machine, or Ray tasks on a cluster.

A backend runs ``fn(payload)`` for each submitted :class:`Job` (any picklable function and
payload) and reports each outcome: ``ok`` with the return value, ``error`` when ``fn`` raised
(its type, message and traceback), ``died`` when the process running it went away (killed,
out of memory, a lost node). The runner decides what to retry; backends never retry.

**Local** (:class:`LocalBackend`): N long-lived worker processes started with the ``spawn``
context (a fresh interpreter: torch's threads and the recorder's writer process do not
survive ``fork``), each with one torch thread (``OMP_NUM_THREADS=1`` before torch is
imported, and ``torch.set_num_threads(1)`` in every task), each fed one job at a time over
its own pipe, so the driver always knows which job a process holds and a dead process (its
sentinel) means exactly that job died; a replacement is started for the next job and the
other workers go on. Workers ignore SIGINT (a Ctrl-C in the terminal reaches the whole
process group; the driver decides) and exit when the driver disappears.

**Ray** (:class:`RayBackend`): each job is one Ray task (``num_cpus=1``, ``max_retries=0``:
the runner retries, the same way for both backends) on a local Ray instance started on
loopback, or on the cluster at ``address``. Runs write to the study folder themselves, so it
must be on a filesystem every node mounts at the same path (README, "Ray cluster"); only
the small result dicts travel back to the driver.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any

from cathlog.errors import CathlogError, ExperimentError

WORKER_NAME = "cathlog-worker"


@dataclass(frozen=True)
class Job:
    key: str  # the task id
    attempt: int
    payload: Any


@dataclass(frozen=True)
class Outcome:
    key: str
    attempt: int
    status: str  # ok | error | died
    result: Any = None
    error: str = ""  # one line: "ConfigError: --set ..." or "worker pid 123 killed by SIGKILL"
    detail: str = ""  # the traceback, when there is one
    cathlog_error: bool = False  # the task refused its input (a CathlogError): not retried
    worker: str = ""  # "pid 123" or "node ip:pid"


def _describe_exit(code: int | None) -> str:
    if code is None:
        return "exited"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with status {code}"


# --- local ---------------------------------------------------------------------------------------


def _watch_parent(parent: int) -> None:
    """Exit when the driver is gone (killed with SIGKILL, it cannot stop its workers)."""
    while True:
        time.sleep(1.0)
        if os.getppid() != parent:
            os._exit(1)


def _worker_main(conn: Connection, fn: Callable[[Any], Any], parent: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # one thread for torch (and OpenMP, BLAS) in this process: the variables count when
    # torch is imported, by the first task that needs it; if it already is, set it now
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[name] = "1"
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        key, attempt, payload = message
        try:
            reply = ("ok", key, attempt, fn(payload), "", "", False)
        except BaseException as err:  # the task's failure is reported, the worker lives on
            reply = (
                "error",
                key,
                attempt,
                None,
                f"{type(err).__name__}: {err}",
                traceback.format_exc(),
                isinstance(err, CathlogError),
            )
        try:
            conn.send(reply)
        except Exception as err:  # an unpicklable result
            conn.send(("error", key, attempt, None, f"result not sendable: {err}", "", False))


class _Worker:
    def __init__(self, ctx, fn: Callable[[Any], Any]):
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(
            target=_worker_main, args=(child, fn, os.getpid()), daemon=True, name=WORKER_NAME
        )
        self.process.start()
        child.close()
        self.job: Job | None = None

    @property
    def pid(self) -> int:
        return int(self.process.pid or 0)


class LocalBackend:
    """``workers`` processes on this machine (module docstring)."""

    name = "local"

    def __init__(self, fn: Callable[[Any], Any], workers: int):
        self.fn = fn
        self.capacity = max(1, int(workers))
        self._ctx = mp.get_context("spawn")
        self._workers: list[_Worker] = []

    def start(self) -> None:
        pass  # workers start on demand: a study with nothing left to run starts none

    def submit(self, job: Job) -> None:
        worker = next((w for w in self._workers if w.job is None), None)
        if worker is None:
            assert len(self._workers) < self.capacity, "submit beyond capacity"
            worker = _Worker(self._ctx, self.fn)
            self._workers.append(worker)
        worker.job = job
        worker.conn.send((job.key, job.attempt, job.payload))

    def running(self) -> dict[str, str]:
        """Running job -> where (``pid N``)."""
        return {w.job.key: f"pid {w.pid}" for w in self._workers if w.job is not None}

    def free(self) -> int:
        return self.capacity - len(self.running())

    def wait(self, timeout: float) -> list[Outcome]:
        busy = [w for w in self._workers if w.job is not None]
        if not busy:
            time.sleep(min(timeout, 0.05))
            return []
        handles: list[Any] = [w.conn for w in busy] + [w.process.sentinel for w in busy]
        ready = set(wait(handles, timeout))
        outcomes = []
        for w in busy:
            job = w.job
            assert job is not None
            if w.conn in ready:
                try:
                    status, key, attempt, result, error, detail, refused = w.conn.recv()
                except (EOFError, OSError):
                    pass  # the process died; its sentinel says how
                else:
                    w.job = None
                    outcomes.append(
                        Outcome(
                            key, attempt, status, result, error, detail, refused, f"pid {w.pid}"
                        )
                    )
                    continue
            if w.process.sentinel in ready or w.conn in ready:
                w.process.join(5.0)
                outcomes.append(
                    Outcome(
                        job.key,
                        job.attempt,
                        "died",
                        error=f"worker pid {w.pid} {_describe_exit(w.process.exitcode)}",
                        worker=f"pid {w.pid}",
                    )
                )
                w.conn.close()
                self._workers.remove(w)
        return outcomes

    def stop(self) -> None:
        """Idle workers exit; busy ones are terminated (their runs are unfinished)."""
        for w in self._workers:
            try:
                if w.job is None:
                    w.conn.send(None)
                else:
                    w.process.terminate()
            except (OSError, ValueError):
                w.process.terminate()
        deadline = time.monotonic() + 10.0
        for w in self._workers:
            w.process.join(max(0.0, deadline - time.monotonic()))
            if w.process.is_alive():
                w.process.kill()
                w.process.join(5.0)
            w.conn.close()
        self._workers = []


# --- Ray -----------------------------------------------------------------------------------------


@dataclass
class RayBackend:
    """One Ray task per job (module docstring)."""

    fn: Callable[[Any], Any]
    workers: int = 0  # jobs in flight at once; 0: the cluster's CPUs
    address: str = ""  # "" starts a local instance on loopback
    name: str = "ray"
    capacity: int = 1
    _refs: dict[Any, Job] = field(default_factory=dict)
    _started: bool = False
    _remote: Any = None

    def start(self) -> None:
        try:
            import ray
        except ImportError:
            raise ExperimentError(
                "--backend ray needs Ray: pip install 'cathlog[ray]' (plain ray, in the same "
                "pip call as cathlog), or use --backend local"
            ) from None
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            if self.address:
                kwargs["address"] = self.address
            else:
                # a private instance on loopback: nothing outside this machine can reach it
                kwargs.update(
                    address="local",
                    num_cpus=self.workers or os.cpu_count() or 1,
                    _node_ip_address="127.0.0.1",
                )
            try:
                ray.init(**kwargs)
            except (ConnectionError, RuntimeError, ValueError) as err:
                raise ExperimentError(
                    f"--ray-address {self.address or 'local'}: cannot connect to Ray ({err}); "
                    "start the head with `ray start --head` and pass its address"
                ) from None
            self._started = True
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.capacity = max(1, self.workers or cpus)
        self._remote = ray.remote(num_cpus=1, max_retries=0)(self.fn)

    def submit(self, job: Job) -> None:
        self._refs[self._remote.remote(job.payload)] = job

    def running(self) -> dict[str, str]:
        return {job.key: "ray" for job in self._refs.values()}

    def free(self) -> int:
        return self.capacity - len(self._refs)

    def wait(self, timeout: float) -> list[Outcome]:
        import ray
        from ray.exceptions import RayError, RayTaskError

        if not self._refs:
            time.sleep(min(timeout, 0.05))
            return []
        ready, _ = ray.wait(list(self._refs), num_returns=len(self._refs), timeout=timeout)
        outcomes = []
        for ref in ready:
            job = self._refs.pop(ref)
            try:
                result = ray.get(ref)
            except RayTaskError as err:
                cause = getattr(err, "cause", None)
                line = f"{type(cause).__name__}: {cause}" if cause is not None else str(err)
                outcomes.append(
                    Outcome(
                        job.key,
                        job.attempt,
                        "error",
                        error=line,
                        detail=str(err),
                        cathlog_error=isinstance(cause, CathlogError),
                        worker="ray",
                    )
                )
            except RayError as err:  # the worker or its node died
                first = str(err).strip().splitlines()[0] if str(err).strip() else ""
                outcomes.append(
                    Outcome(
                        job.key,
                        job.attempt,
                        "died",
                        error=f"Ray worker died ({type(err).__name__}: {first})",
                        worker="ray",
                    )
                )
            else:
                outcomes.append(Outcome(job.key, job.attempt, "ok", result, worker="ray"))
        return outcomes

    def stop(self) -> None:
        try:
            import ray
        except ImportError:
            return
        for ref in list(self._refs):
            try:
                ray.cancel(ref, force=True)
            except Exception:  # already finished or its worker gone
                pass
        self._refs.clear()
        if self._started and ray.is_initialized():
            ray.shutdown()
            self._started = False


def make_backend(name: str, fn: Callable[[Any], Any], workers: int, address: str = ""):
    if name == "ray":
        return RayBackend(fn, workers=workers, address=address)
    return LocalBackend(fn, workers or os.cpu_count() or 1)
