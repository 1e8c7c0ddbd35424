"""Speed-up of a study from 1 to 2 workers, local processes and Ray, measured side by side.

    python benchmarks/bench_experiment.py [--algos sac,sac-eil] [--seeds 2] [--episodes 20]
                                          [--backends local,ray] [--rounds 1]

Runs the same scaled-down study (``--algos`` x ``--seeds`` training runs of ``--episodes``
episodes on the default env, no demonstrations, no evaluation, no report: the work that
parallelises) once per backend and worker count, each into a fresh folder, in alternating
order over ``--rounds`` (so neither side always runs first on a machine whose load drifts),
and prints each wall time, the CPU time of the local runs' worker processes, and the
speed-up (wall with 1 worker / wall with 2) per backend, with the load average before and
after. One local Ray instance (loopback, 2 CPUs) serves both Ray rows; its start-up (~5-15 s)
is printed apart, not counted in either.

The ideal speed-up is the number of runs that can overlap: with 4 equal runs on 2 workers,
2.0; less when another process takes a core (read the load average beside it).
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _one(backend: str, workers: int, args, folder: Path) -> tuple[float, float]:
    import io

    from cathlog.experiment import profile_config, run_experiment

    config = profile_config(
        "quick",
        algos=tuple(args.algos.split(",")),
        seeds=args.seeds,
        episodes=args.episodes,
        eval_episodes=0,
        workers=workers,
        backend=backend,
        out=str(folder),
        report=False,
        views=False,
        progress=False,
    )
    cpu = _children_cpu()
    start = time.perf_counter()
    result = run_experiment(config, out=io.StringIO())
    wall = time.perf_counter() - start
    assert result.ok, result.failed
    return wall, _children_cpu() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algos", default="sac,sac-eil")
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--backends", default="local,ray")
    parser.add_argument("--rounds", type=int, default=1)
    args = parser.parse_args()
    backends = args.backends.split(",")
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if "ray" in backends:
        import ray

        start = time.perf_counter()
        ray.init(
            address="local",
            include_dashboard=False,
            num_cpus=2,
            _node_ip_address="127.0.0.1",
            log_to_driver=False,
        )
        print(f"ray: local instance started in {time.perf_counter() - start:.1f} s (not counted)")
    walls: dict[tuple[str, int], list[float]] = {}
    with tempfile.TemporaryDirectory(dir=".") as tmp:
        for r in range(args.rounds):
            order = [(b, w) for b in backends for w in (1, 2)]
            if r % 2:
                order.reverse()
            for backend, workers in order:
                folder = Path(tmp) / f"{backend}-{workers}-round{r}"
                wall, cpu = _one(backend, workers, args, folder)
                walls.setdefault((backend, workers), []).append(wall)
                extra = f", worker CPU {cpu:.0f} s" if backend == "local" else ""
                print(f"round {r}: {backend} {workers} worker(s): {wall:.1f} s wall{extra}")
    runs = len(args.algos.split(",")) * args.seeds
    print(f"study: {runs} training runs x {args.episodes} episodes (default env)")
    for backend in backends:
        one = min(walls[(backend, 1)])
        two = min(walls[(backend, 2)])
        print(
            f"{backend}: 1 worker {one:.1f} s, 2 workers {two:.1f} s: speed-up {one / two:.2f}x "
            f"(best of {args.rounds})"
        )
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if "ray" in backends:
        import ray

        ray.shutdown()


if __name__ == "__main__":
    main()
