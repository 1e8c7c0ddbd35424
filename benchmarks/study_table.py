"""Every seed's figures of a finished study folder, then one row per configuration.

    python benchmarks/study_table.py recordings/paper [--train-phantom renal]

Reads each training run's ``summary.json`` and each evaluation's ``eval-summary.json`` (what
``cathlog experiment`` writes; the report reads the recordings themselves) and prints Markdown:
training success (plain, the paper's flanked rule, the last 50 episodes), the episode of
convergence (rolling 20-episode success >= 0.9; ``>N`` when censored), interventions, the
final policy's success alone on each evaluation phantom, and the run's wall time.
"""

from __future__ import annotations

import argparse
import json
import statistics as st
from pathlib import Path


def _sd(values: list[float]) -> float:
    return st.stdev(values) if len(values) > 1 else 0.0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("study", type=Path)
    p.add_argument("--train-phantom", default="renal")
    args = p.parse_args()
    from cathlog.train import ALGORITHMS

    train_root = args.study / "train" / args.train_phantom
    eval_root = args.study / "eval" / args.train_phantom
    phantoms = sorted({d.name for d in eval_root.glob("*/seed*/*") if d.is_dir()})
    if args.train_phantom in phantoms:  # the training phantom first
        phantoms.remove(args.train_phantom)
        phantoms.insert(0, args.train_phantom)
    rows: dict[str, list[tuple[dict, dict]]] = {}
    for algo in ALGORITHMS:
        seeds = sorted(train_root.glob(f"{algo}/seed*"), key=lambda d: int(d.name[4:]))
        for d in seeds:
            if not (d / "summary.json").is_file():
                continue
            s = json.loads((d / "summary.json").read_text())
            alone = {}
            for ph in phantoms:
                f = eval_root / algo / d.name / ph / "eval-summary.json"
                if f.is_file():
                    alone[ph] = json.loads(f.read_text())["success_rate"]
            rows.setdefault(algo, []).append((s, alone))
    head = " | ".join(f"alone {ph}" for ph in phantoms)
    print(
        f"| algorithm | seed | training success | flanked | last 50 | converged at "
        f"| interventions | {head} | wall s |"
    )
    print("|---" * (8 + len(phantoms)) + "|")
    for algo, runs in rows.items():
        for s, alone in runs:
            conv = s["converged_episode"]
            cells = " | ".join(f"{alone[ph]:.0%}" if ph in alone else "n/a" for ph in phantoms)
            print(
                f"| {algo} | {s['seed']} | {s['success_rate']:.1%} | "
                f"{s['flanked_success_rate']:.1%} | {s['last50_success_rate']:.1%} | "
                f"{conv if conv is not None else '>' + str(s['episodes'])} | "
                f"{s['interventions']} | {cells} | {s['wall_s']:.0f} |"
            )
    print()
    head = " | ".join(f"alone {ph}" for ph in phantoms)
    print(
        f"| algorithm | seeds | training success | flanked | last 50 | converged runs "
        f"| median episodes to convergence | {head} | wall s per run |"
    )
    print("|---" * (8 + len(phantoms)) + "|")
    for algo, runs in rows.items():
        summaries = [s for s, _ in runs]
        plain = [s["success_rate"] for s in summaries]
        conv = [s["converged_episode"] for s in summaries]
        never = 10**9
        median = st.median(sorted(c if c is not None else never for c in conv))
        episodes = summaries[0]["episodes"]
        median_text = f">{episodes}" if median >= never else f"{median:g}"
        cells = []
        for ph in phantoms:
            alone = [a[ph] for _, a in runs if ph in a]
            cells.append(f"{st.mean(alone):.1%} ± {_sd(alone):.1%}" if alone else "n/a")
        print(
            f"| {algo} | {len(runs)} | {st.mean(plain):.1%} ± {_sd(plain):.1%} | "
            f"{st.mean(s['flanked_success_rate'] for s in summaries):.1%} | "
            f"{st.mean(s['last50_success_rate'] for s in summaries):.1%} | "
            f"{sum(c is not None for c in conv)}/{len(runs)} | {median_text} | "
            f"{' | '.join(cells)} | {st.mean(s['wall_s'] for s in summaries):.0f} |"
        )


if __name__ == "__main__":
    main()
