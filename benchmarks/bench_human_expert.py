"""The scripted person against the oracle: per seed, the training success, the last 50, the
success per 50-episode block, the corrections (count, the share that converged) and the final
policy alone, for runs laid out as ``ROOT/<expert>/seed<S>`` (``oracle``, ``human-scripted``).

Each run (docs/human-expert.md, "Measured")::

    cathlog train --algo sac-eil-gail --episodes 300 --seed S --phantom renal \\
        --expert-data DS --expert oracle|human:scripted --frames none --frame-every 0 \\
        --quiet --out ROOT/<oracle|human-scripted>/seedS
    cathlog eval --checkpoint ROOT/<...>/seedS --episodes 50 --frames none --quiet

then::

    python benchmarks/bench_human_expert.py ROOT
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cathlog.record.reader import read_corrections

EXPERTS = ("oracle", "human-scripted")


def main() -> int:
    root = Path(sys.argv[1] if len(sys.argv) > 1 else "recordings/human-measure")
    for expert in EXPERTS:
        alone_rates, train_rates = [], []
        for seed_dir in sorted((root / expert).glob("seed*")):
            summary_file = seed_dir / "summary.json"
            if not summary_file.exists():
                print(f"{expert:15s} {seed_dir.name}: unfinished")
                continue
            summary = json.loads(summary_file.read_text())
            episodes = pd.read_csv(seed_dir / "episodes.csv")
            blocks = " ".join(
                f"{episodes['success'][i : i + 50].mean():.2f}" for i in range(0, len(episodes), 50)
            )
            corrections = read_corrections(seed_dir)
            evals = sorted((seed_dir / "eval").glob("*/eval-summary.json"))
            alone = json.loads(evals[0].read_text())["success_rate"] if evals else float("nan")
            alone_rates.append(alone)
            train_rates.append(summary["success_rate"])
            print(
                f"{expert:15s} {seed_dir.name}: train {summary['success_rate']:.3f} last50 "
                f"{summary['last50_success_rate']:.2f} blocks {blocks} corrections "
                f"{len(corrections)} converged {corrections['success'].mean():.3f} alone "
                f"{alone:.2f}"
            )
        if train_rates:
            print(
                f"{expert:15s} mean over {len(train_rates)} seeds: train "
                f"{statistics.mean(train_rates):.3f} (range {min(train_rates):.3f}-"
                f"{max(train_rates):.3f}), alone {statistics.mean(alone_rates):.3f} (range "
                f"{min(alone_rates):.2f}-{max(alone_rates):.2f})"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
