"""The benchmarks' shared loop: jobs in spawned worker processes, one row printed (and
appended as a JSON line) as each finishes, the load average before and after."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed


def run_parallel(
    run_job: Callable[[dict], dict],
    jobs: list[dict],
    workers: int,
    print_row: Callable[[dict], None],
    json_path: str = "",
) -> list[dict]:
    """Run ``run_job(job)`` for every job on ``workers`` spawned processes; returns the rows
    in the order they finished."""
    print(os.popen("uptime").read().strip(), flush=True)
    start = time.monotonic()
    rows = []
    sink = open(json_path, "a") if json_path else None
    # `kill PID` (SIGTERM) ends the benchmark like Ctrl-C: its workers with it, not orphaned
    previous = signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))
    pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"))
    try:
        futures = [pool.submit(run_job, job) for job in jobs]
        for f in as_completed(futures):
            row = f.result()
            rows.append(row)
            print_row(row)
            if sink:
                sink.write(json.dumps(row) + "\n")
                sink.flush()
        pool.shutdown()
    except BaseException:
        # the executor would wait for the running jobs: stop them (it has no public way)
        for process in list(getattr(pool, "_processes", {}).values()):
            process.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    finally:
        signal.signal(signal.SIGTERM, previous)
        if sink:
            sink.close()
    print(f"\n{len(rows)} runs in {time.monotonic() - start:.0f} s wall, {workers} workers")
    print(os.popen("uptime").read().strip())
    return rows
