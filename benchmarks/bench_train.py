"""Train N seeds x configurations in parallel processes; print one row per seed, then the study.

::

    python benchmarks/bench_train.py --expert-data recordings/expert-ds \\
        --algos td3,sac,sac-gail,sac-eil,sac-eil-gail,sac-eil-gail-pre --seeds 0-9 --workers 2

Each job is one ``cathlog.train.train`` run (300 episodes on ``renal`` by default, recorded,
checkpointed) followed by the autonomous evaluation of its final policy on each of
``--eval-phantoms`` (50 episodes each). One row per seed as it finishes: training success
(plain and the paper's flanked rule), the last 50 episodes, episodes to convergence (rolling
20-episode success >= 0.9; ``>N`` when censored), interventions, evaluation success per
phantom, wall and CPU seconds. Then per configuration: mean and standard deviation, the median
episodes to convergence (censored runs counted as never, so the median may be ``>N``), the
paper's ordering by training success, and the goal (``sac-eil-gail`` >= 90 % alone on renal,
converging in <= 0.75x the episodes of ``sac``).

``--speed`` instead runs one seed per configuration one after the other (one process at a
time, so one core), after a reference run of plain SB3 SAC with its defaults and no recording
(main measured it at 110-130 s), and prints each run's wall and CPU time and its ratio to the
reference measured in the same invocation, with the load average before and after: absolute
times on a shared machine are noise, ratios measured side by side are the figure.

``--grad`` prints SAC's gradient steps per second on one thread for [64, 64] and [256, 256]
networks and batch sizes 64-256, side by side.

Seeds are the unit: report every seed; tune on seeds >= 1000, report seeds 0..9.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import resource
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._parallel import run_parallel
from cathlog.train.algorithms import ALGORITHMS, PAPER_ALGORITHMS

EVAL_PHANTOMS = ("renal", "arch", "tortuous")


def _seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi) + 1)) if hi else [int(lo)]
    return out


REFERENCE = "sb3-sac-defaults"  # --speed: SB3's SAC as measured on main (no recording)


def run_reference(job: dict) -> dict:
    """Plain SB3 SAC with its defaults ([256, 256], batch 256), ``learning_starts=100``, on the
    default env without recording: the 110-130 s baseline measured on main."""
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import StopTrainingOnMaxEpisodes

    from cathlog.sim.env import BifurcationNavEnv

    cpu0, wall0 = time.process_time(), time.monotonic()
    env = BifurcationNavEnv(phantom=job["phantom"])
    model = SAC("MlpPolicy", env, learning_starts=100, seed=job["seed"], device="cpu")
    model.learn(job["episodes"] * 20, callback=StopTrainingOnMaxEpisodes(job["episodes"]))
    return {
        "algo": REFERENCE,
        "seed": job["seed"],
        "episodes": job["episodes"],
        "timesteps": int(model.num_timesteps),
        "train_wall_s": time.monotonic() - wall0,
        "train_cpu_s": time.process_time() - cpu0,
    }


def run_job(job: dict) -> dict:
    """One training run and its evaluations, in a fresh process."""
    import torch

    torch.set_num_threads(1)
    if job["algo"] == REFERENCE:
        return run_reference(job)
    from cathlog.train.config import EvalConfig, TrainConfig, apply_overrides
    from cathlog.train.evaluation import evaluate
    from cathlog.train.run import train

    config = TrainConfig(
        algo=job["algo"],
        seed=job["seed"],
        episodes=job["episodes"],
        expert_data=job["expert_data"] if ALGORITHMS[job["algo"]].needs_expert_data else "",
        out=str(Path(job["out"]) / job["phantom"] / job["algo"] / f"seed{job['seed']}"),
        overwrite=True,
        progress=False,
    )
    import dataclasses

    config = dataclasses.replace(
        config, env=dataclasses.replace(config.env, phantom=job["phantom"])
    )
    config = apply_overrides(config, job["set"])
    cpu0 = time.process_time() + _children_cpu()
    wall0 = time.monotonic()
    result = train(config)
    row = {
        "algo": job["algo"],
        "seed": job["seed"],
        "train": result.success_rate,
        "flanked": result.flanked_success_rate,
        "last50": result.last50_success_rate,
        "converged": result.converged_episode,
        "episodes": result.episodes,
        "interventions": result.interventions,
        "timesteps": result.timesteps,
        "train_wall_s": time.monotonic() - wall0,
        # this process plus its finished children (the recorder's writer process)
        "train_cpu_s": time.process_time() + _children_cpu() - cpu0,
        "eval": {},
    }
    for phantom in job["eval_phantoms"]:
        e = evaluate(
            EvalConfig(
                checkpoint=str(result.out),
                phantom=phantom,
                episodes=job["eval_episodes"],
                overwrite=True,
                progress=False,
            )
        )
        row["eval"][phantom] = e.success_rate
    return row


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _fmt_conv(c, n) -> str:
    return f">{n}" if c is None else str(c)


def print_row(row: dict) -> None:
    if row["algo"] == REFERENCE:
        print(
            f"{REFERENCE:17s} seed {row['seed']:5d} | {row['timesteps']} steps, no recording | "
            f"{row['train_wall_s']:5.0f} s wall {row['train_cpu_s']:5.0f} s cpu",
            flush=True,
        )
        return
    evals = " ".join(f"{k} {v:5.1%}" for k, v in row["eval"].items())
    print(
        f"{row['algo']:17s} seed {row['seed']:5d} | train {row['train']:5.1%} flanked "
        f"{row['flanked']:5.1%} last50 {row['last50']:5.1%} conv "
        f"{_fmt_conv(row['converged'], row['episodes']):>4s} interv {row['interventions']:4d} | "
        f"eval {evals} | {row['train_wall_s']:5.0f} s wall {row['train_cpu_s']:5.0f} s cpu",
        flush=True,
    )


def _mean_sd(values: list[float]) -> str:
    if not values:
        return "   -   "
    sd = statistics.stdev(values) if len(values) > 1 else 0.0
    return f"{statistics.mean(values):5.1%} ± {sd:4.1%}"


def _median_conv(rows: list[dict]) -> float:
    """Median episodes to convergence, a censored run counted as never (infinite)."""
    values = sorted(r["converged"] if r["converged"] is not None else float("inf") for r in rows)
    return statistics.median(values) if values else float("nan")


def print_speed(rows: list[dict]) -> None:
    """Mean wall and CPU time of a run per configuration, beside the reference's."""
    ref = [r for r in rows if r["algo"] == REFERENCE]
    print("\nper configuration, one run (mean over its seeds; runs in parallel, one core each):")
    for algo in [REFERENCE, *ALGORITHMS]:
        rs = [r for r in rows if r["algo"] == algo]
        if not rs:
            continue
        wall = statistics.mean(r["train_wall_s"] for r in rs)
        cpu = statistics.mean(r["train_cpu_s"] for r in rs)
        per_step = 1e3 * sum(r["train_cpu_s"] for r in rs) / sum(r["timesteps"] for r in rs)
        text = f"{algo:17s} {wall:6.0f} s wall {cpu:6.0f} s cpu ({per_step:.1f} ms cpu/step)"
        if ref:
            ratio = cpu / statistics.mean(r["train_cpu_s"] for r in ref)
            text += f" | cpu/reference {ratio:.2f} -> ~{110 * ratio:.0f}-{130 * ratio:.0f} s"
        print(text)
    if ref:
        print(f"(the reference, {REFERENCE}, took 110-130 s on main, unloaded)")


def print_study(rows: list[dict], eval_phantoms: tuple[str, ...]) -> None:
    print_speed(rows)
    rows = [r for r in rows if r["algo"] != REFERENCE]
    by_algo: dict[str, list[dict]] = {}
    for r in rows:
        by_algo.setdefault(r["algo"], []).append(r)
    print("\nper configuration (mean ± sd over seeds):")
    for algo in [a for a in ALGORITHMS if a in by_algo]:
        rs = by_algo[algo]
        evals = " ".join(
            f"{p} {_mean_sd([r['eval'][p] for r in rs if p in r['eval']])}" for p in eval_phantoms
        )
        censored = sum(r["converged"] is None for r in rs)
        med = _median_conv(rs)
        print(
            f"{algo:17s} n={len(rs):2d} | train {_mean_sd([r['train'] for r in rs])} flanked "
            f"{_mean_sd([r['flanked'] for r in rs])} | conv median "
            f"{'never' if med == float('inf') else f'{med:.0f}'} ({censored} censored) | "
            f"eval {evals}"
        )
    paper = [a for a in PAPER_ALGORITHMS if a in by_algo]
    means = {a: statistics.mean(r["train"] for r in by_algo[a]) for a in paper}
    order = sorted(paper, key=lambda a: means[a])
    print("\nordering by training success (low -> high):", " < ".join(order))
    print(
        "the paper's:                                 td3 < sac < sac-eil < sac-gail < sac-eil-gail"
    )
    if "sac-eil-gail" in by_algo and "sac" in by_algo:
        full, sac = by_algo["sac-eil-gail"], by_algo["sac"]
        renal = [r["eval"].get("renal") for r in full if "renal" in r["eval"]]
        m_full, m_sac = _median_conv(full), _median_conv(sac)
        ratio = m_full / m_sac if m_sac not in (0, float("inf")) else float("nan")
        ok_eval = bool(renal) and statistics.mean(renal) >= 0.9
        alone = statistics.mean(renal) if renal else float("nan")
        print(
            f"goal: sac-eil-gail alone on renal {alone:.1%}"
            f" (>= 90 %: {'yes' if ok_eval else 'no'}); convergence median {m_full} vs sac "
            f"{m_sac} episodes, ratio {ratio:.2f} (<= 0.75: {'yes' if ratio <= 0.75 else 'no'})"
        )


def run_speed(args, jobs: list[dict]) -> None:
    print(os.popen("uptime").read().strip(), flush=True)
    rows = []
    for job in jobs:  # one after the other: one core
        with ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as pool:
            rows.append(pool.submit(run_job, {**job, "eval_phantoms": ()}).result())
        r = rows[-1]
        print(
            f"{r['algo']:17s} seed {r['seed']}: {r['episodes']} episodes, {r['timesteps']} steps, "
            f"{r['train_wall_s']:.1f} s wall, {r['train_cpu_s']:.1f} s cpu",
            flush=True,
        )
    print(os.popen("uptime").read().strip(), flush=True)
    ref = next((r for r in rows if r["algo"] == REFERENCE), None)
    sac = next((r for r in rows if r["algo"] == "sac"), None)
    base = ref or sac
    if base:
        name = "ref" if ref else "sac"
        for r in rows:
            print(
                f"{r['algo']:17s} wall/{name} {r['train_wall_s'] / base['train_wall_s']:.2f}  "
                f"cpu/{name} {r['train_cpu_s'] / base['train_cpu_s']:.2f}  "
                f"cpu per step {1e3 * r['train_cpu_s'] / r['timesteps']:.1f} ms"
            )
    if ref and sac:
        # main measured the reference at 110-130 s on one core of this machine, unloaded
        print(
            f"sac: {sac['train_cpu_s'] / ref['train_cpu_s']:.2f} x the reference's CPU time "
            f"-> about {110 * sac['train_cpu_s'] / ref['train_cpu_s']:.0f}-"
            f"{130 * sac['train_cpu_s'] / ref['train_cpu_s']:.0f} s unloaded"
        )


def run_grad(rounds: int = 3, steps: int = 200) -> None:
    """SAC gradient steps per second on one thread for network sizes and batch sizes, on the
    env's spaces (12 observations, 2 actions), interleaved rounds, median; ratios to the
    default ([64, 64], batch 256)."""
    import gymnasium as gym
    import numpy as np
    import torch
    from stable_baselines3 import SAC

    torch.set_num_threads(1)

    class Spaces(gym.Env):
        observation_space = gym.spaces.Box(-10, 10, (12,), np.float32)
        action_space = gym.spaces.Box(-1, 1, (2,), np.float32)

        def reset(self, seed=None, options=None):
            return np.zeros(12, np.float32), {}

        def step(self, action):
            obs = np.random.default_rng().normal(size=12).astype(np.float32)
            return obs, 0.0, False, False, {}

    print(os.popen("uptime").read().strip(), flush=True)
    grid = [((64, 64), 256), ((64, 64), 128), ((64, 64), 64), ((256, 256), 256)]
    models = {}
    for arch, batch in grid:
        kw = {"policy_kwargs": {"net_arch": list(arch)}, "batch_size": batch, "seed": 0}
        models[(arch, batch)] = SAC("MlpPolicy", Spaces(), learning_starts=0, **kw)
        models[(arch, batch)].learn(300)
    rates: dict = {k: [] for k in models}
    for _ in range(rounds):
        for key, model in models.items():
            t0 = time.perf_counter()
            model.train(steps, model.batch_size)
            rates[key].append(steps / (time.perf_counter() - t0))
    base = statistics.median(rates[((64, 64), 256)])
    for (arch, batch), r in rates.items():
        med = statistics.median(r)
        print(
            f"net {list(arch)!s:10s} batch {batch:3d}: {med:6.0f} gradient steps/s "
            f"({med / base:.2f}x)"
        )
    print(os.popen("uptime").read().strip(), flush=True)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--algos", default=",".join(ALGORITHMS))
    p.add_argument("--seeds", default="0", help="e.g. 0-9 or 1000,1001")
    p.add_argument("--episodes", type=int, default=300)
    p.add_argument("--phantom", default="renal")
    p.add_argument("--expert-data", default="", help="LeRobot dataset (GAIL and -pre variants)")
    p.add_argument("--eval-phantoms", default=",".join(EVAL_PHANTOMS))
    p.add_argument("--eval-episodes", type=int, default=50)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", default="recordings/bench-train")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    p.add_argument("--json", default="", help="also write every row to this JSON-lines file")
    p.add_argument("--speed", action="store_true", help="wall time per configuration, 1 core")
    p.add_argument(
        "--grad", action="store_true", help="SAC gradient steps/s per network and batch size"
    )
    p.add_argument(
        "--reference",
        action="store_true",
        help=f"also run {REFERENCE} (plain SB3 SAC, no recording) for the speed ratio",
    )
    args = p.parse_args()
    if args.grad:
        run_grad()
        return 0
    eval_phantoms = tuple(x for x in args.eval_phantoms.split(",") if x)
    jobs = [
        {
            "algo": algo,
            "seed": seed,
            "episodes": args.episodes,
            "phantom": args.phantom,
            "expert_data": args.expert_data,
            "eval_phantoms": eval_phantoms,
            "eval_episodes": args.eval_episodes,
            "out": args.out,
            "set": args.set,
        }
        for seed in _seeds(args.seeds)
        for algo in args.algos.split(",")
    ]
    if args.speed or args.reference:
        jobs.insert(0, {**jobs[0], "algo": REFERENCE})
    for job in jobs:
        if (
            job["algo"] in ALGORITHMS
            and ALGORITHMS[job["algo"]].needs_expert_data
            and not (args.expert_data)
        ):
            p.error(f"--algos {job['algo']} needs --expert-data DIR")
    if args.speed:
        run_speed(args, jobs)
        return 0
    rows = run_parallel(run_job, jobs, args.workers, print_row, args.json)
    print_study(rows, eval_phantoms)
    return 0


if __name__ == "__main__":
    sys.exit(main())
