"""Generalisation: train on an anatomy family (or one phantom), evaluate alone on anatomy
never seen.

Run (the whole measurement, ~10 runs x ~10-20 min on 2 workers)::

    python benchmarks/bench_generalisation.py --algos sac-eil-gail,sac --seeds 0-4 \\
        --train family:renal,renal \\
        --expert-data family:renal=datasets/expert-family-renal,renal=datasets/expert-renal

The expert datasets (50 demonstrator episodes each; the family's at seeds 1,000,000+, which
no training or evaluation episode uses)::

    cathlog record --policy expert --episodes 50 --phantom family:renal --seed 1000000 \\
        --out recordings/expert-family-renal --frame-every 0
    cathlog convert recordings/expert-family-renal --out datasets/expert-family-renal \\
        --repo-id local/expert-family-renal --images none

Each job trains one configuration on one training phantom with one seed (``cathlog.train``:
300 episodes, episode i reset with seed S x 100,000 + i, so on ``family:renal`` each episode
is a new anatomy, of family seed S x 100,000 + i), then evaluates the final policy alone
(deterministic, no expert) for ``--eval-episodes`` episodes on each of ``--eval``: by default
``family:renal`` (the anatomies of seeds 2,000,000,000 + i: generated with seeds no training
run used), the built-in ``renal``, and the other families. One row per job as it finishes;
then per (training phantom, configuration) the mean and sd over seeds, the training episodes
to convergence (rolling 20-episode training success >= 0.9; ``>N`` censored) and the goal
(>= 80 % alone on the unseen renal anatomies). Report every seed; never tune on them.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._parallel import run_parallel

EVAL = ("family:renal", "renal", "family:arch", "family:bifurcation")


def _seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi) + 1)) if hi else [int(lo)]
    return out


def run_job(job: dict) -> dict:
    """Train one run and evaluate its final policy on every evaluation phantom."""
    import dataclasses

    import torch

    torch.set_num_threads(1)
    from cathlog.sim.families import phantom_label
    from cathlog.train.algorithms import ALGORITHMS
    from cathlog.train.config import EvalConfig, TrainConfig, apply_overrides
    from cathlog.train.evaluation import evaluate
    from cathlog.train.run import train

    needs = ALGORITHMS[job["algo"]].needs_expert_data
    config = TrainConfig(
        algo=job["algo"],
        seed=job["seed"],
        episodes=job["episodes"],
        expert_data=job["expert_data"] if needs else "",
        out=str(
            Path(job["out"]) / phantom_label(job["train"]) / job["algo"] / f"seed{job['seed']}"
        ),
        overwrite=True,
        progress=False,
    )
    config = dataclasses.replace(
        config,
        env=dataclasses.replace(config.env, phantom=job["train"], observation=job["observation"]),
    )
    config = apply_overrides(config, job["set"])
    wall0 = time.monotonic()
    result = train(config)
    row = {
        "train_phantom": job["train"],
        "algo": job["algo"],
        "seed": job["seed"],
        "train": result.success_rate,
        "last50": result.last50_success_rate,
        "converged": result.converged_episode,
        "episodes": result.episodes,
        "interventions": result.interventions,
        "train_wall_s": time.monotonic() - wall0,
        "eval": {},
    }
    wall1 = time.monotonic()
    for item in job["eval"]:
        phantom, _, n = item.partition("=")
        e = evaluate(
            EvalConfig(
                checkpoint=str(result.out),
                phantom=phantom,
                episodes=int(n) if n else job["eval_episodes"],
                overwrite=True,
                progress=False,
            )
        )
        row["eval"][phantom] = e.success_rate
    row["eval_wall_s"] = time.monotonic() - wall1
    return row


def _conv(c, n) -> str:
    return f">{n}" if c is None else str(c)


def print_row(r: dict) -> None:
    evals = " ".join(f"{k} {v:5.1%}" for k, v in r["eval"].items())
    print(
        f"{r['train_phantom']:14s} {r['algo']:13s} seed {r['seed']} | train {r['train']:5.1%} "
        f"last50 {r['last50']:5.1%} conv {_conv(r['converged'], r['episodes']):>4s} interv "
        f"{r['interventions']:4d} | alone: {evals} | {r['train_wall_s']:4.0f} + "
        f"{r['eval_wall_s']:4.0f} s",
        flush=True,
    )


def _mean_sd(values: list[float]) -> str:
    if not values:
        return "   -   "
    sd = statistics.stdev(values) if len(values) > 1 else 0.0
    return f"{statistics.mean(values):5.1%} ± {sd:4.1%}"


def print_study(rows: list[dict], evals: tuple[str, ...]) -> None:
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["train_phantom"], r["algo"]), []).append(r)
    print("\nper training phantom and configuration (mean ± sd over seeds):")
    for (phantom, algo), rs in sorted(groups.items()):
        conv = sorted(r["converged"] if r["converged"] is not None else float("inf") for r in rs)
        med = statistics.median(conv)
        cells = " ".join(
            f"{p} {_mean_sd([r['eval'][p] for r in rs if p in r['eval']])}" for p in evals
        )
        print(
            f"{phantom:14s} {algo:13s} n={len(rs)} | train {_mean_sd([r['train'] for r in rs])} "
            f"| conv median {'never' if med == float('inf') else f'{med:.0f}'} "
            f"({sum(c == float('inf') for c in conv)} censored) | alone: {cells}"
        )
    for (phantom, algo), rs in sorted(groups.items()):
        unseen = [r["eval"]["family:renal"] for r in rs if "family:renal" in r["eval"]]
        if phantom.startswith("family:renal") and unseen:
            m = statistics.mean(unseen)
            print(
                f"goal: {algo} trained on {phantom}, alone on unseen renal anatomies "
                f"{m:.1%} (>= 80 %: {'yes' if m >= 0.8 else 'no'})"
            )


def _expert_data(text: str) -> dict[str, str]:
    """``PHANTOM=DIR,PHANTOM=DIR`` (or one DIR for every training phantom)."""
    if "=" not in text:
        return {"*": text} if text else {}
    out = {}
    for item in text.split(","):
        key, _, value = item.rpartition("=")
        out[key] = value
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--algos", default="sac-eil-gail,sac")
    p.add_argument("--seeds", default="0-4", help="e.g. 0-4")
    p.add_argument("--episodes", type=int, default=300)
    p.add_argument("--train", default="family:renal", help="training phantoms, comma-separated")
    p.add_argument("--expert-data", default="", help="PHANTOM=DIR,... (GAIL's expert data)")
    p.add_argument(
        "--eval", default=",".join(EVAL), help="evaluation phantoms, PHANTOM[=EPISODES],..."
    )
    p.add_argument("--eval-episodes", type=int, default=50)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", default="recordings/bench-generalisation")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    p.add_argument(
        "--observation", default="paper12", help="the env's observation: paper12 or route"
    )
    p.add_argument("--json", default="", help="append every row to this JSON-lines file")
    args = p.parse_args()
    from cathlog.train.algorithms import ALGORITHMS

    expert = _expert_data(args.expert_data)
    evals = tuple(x for x in args.eval.split(",") if x)
    names = tuple(x.partition("=")[0] for x in evals)
    jobs = []
    for seed in _seeds(args.seeds):
        for train_phantom in args.train.split(","):
            for algo in args.algos.split(","):
                data = expert.get(train_phantom, expert.get("*", ""))
                if ALGORITHMS[algo].needs_expert_data and not data:
                    p.error(f"--algos {algo} on {train_phantom} needs --expert-data")
                jobs.append(
                    {
                        "algo": algo,
                        "seed": seed,
                        "episodes": args.episodes,
                        "train": train_phantom,
                        "expert_data": data,
                        "eval": evals,
                        "eval_episodes": args.eval_episodes,
                        "out": args.out,
                        "set": args.set,
                        "observation": args.observation,
                    }
                )
    rows = run_parallel(run_job, jobs, args.workers, print_row, args.json)
    print_study(rows, names)
    return 0


if __name__ == "__main__":
    sys.exit(main())
