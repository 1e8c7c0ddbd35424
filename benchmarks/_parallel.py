"""The benchmarks' shared loop: jobs in spawned worker processes, one row printed (and
appended as a JSON line) as each finishes, the load average before and after."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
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
    try:
        with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as pool:
            futures = [pool.submit(run_job, job) for job in jobs]
            for f in as_completed(futures):
                row = f.result()
                rows.append(row)
                print_row(row)
                if sink:
                    sink.write(json.dumps(row) + "\n")
                    sink.flush()
    finally:
        if sink:
            sink.close()
    print(f"\n{len(rows)} runs in {time.monotonic() - start:.0f} s wall, {workers} workers")
    print(os.popen("uptime").read().strip())
    return rows
