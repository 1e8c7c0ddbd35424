"""What an anatomy family costs per episode beside a single phantom, before and after a change.

Run: ``nice -n 10 .venv/bin/python benchmarks/bench_reset.py [--before REV] [--episodes 20]
[--rounds 2] [--json OUT.json]``.

The same measurement runs on two trees, alternated (before, after, after, before, ...) so that
the machine's load drifts over both alike: the working tree, and ``--before`` (a git revision,
exported with ``git archive`` to a temporary folder). Each run is a fresh process (image mode,
the paper's observation, which both trees have) that times, per case:

* ``episode``: ``reset(seed=i)`` and up to 20 steps of a seeded random policy, per episode (the
  env's share of a training episode: the learner's updates add the same to every case);
* ``reset``: the reset alone.

Cases: the built-in ``renal`` (one anatomy), ``family:renal`` (a new anatomy every episode),
``family:renal?pool=20&seed=30000`` over ``2 x 20`` episodes (the first pass builds the pool,
the second reuses it: printed apart). The ratio to the single phantom's episode is the issue's
figure (target: family training per episode < 1.5x the single-phantom run).

A script, not a test: wall times depend on the machine (``uptime`` is printed beside them).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
POOL = 20
CASES = ("renal", "family:renal", f"family:renal?pool={POOL}&seed=30000")


def measure(episodes: int) -> dict:
    """Run in the tree under test (its cathlog first on sys.path): per case, per episode."""
    import numpy as np

    from cathlog.control.policies import RandomPolicy
    from cathlog.sim.env import BifurcationNavEnv

    out = {}
    for case in CASES:
        env = BifurcationNavEnv(phantom=case)
        policy = RandomPolicy(0)
        env.reset(seed=10_000)  # warm-up: imports, first allocations (another anatomy)
        n = 2 * POOL if "pool" in case else episodes
        resets, totals, steps = [], [], []
        for i in range(n):
            t0 = time.perf_counter()
            obs, _ = env.reset(seed=i)
            resets.append(time.perf_counter() - t0)
            k = 0
            while k < 20:
                obs, _, terminated, truncated, _ = env.step(policy.act(obs))
                k += 1
                if terminated or truncated:
                    break
            totals.append(time.perf_counter() - t0)
            steps.append(k)
        out[case] = {
            "reset_s": resets,
            "episode_s": totals,
            "steps": steps,
            "mean_episode_s": float(np.mean(totals)),
        }
    return out


def run_tree(tree: Path, episodes: int) -> dict:
    """``measure`` in a fresh process whose ``cathlog`` is the tree's (this script is ROOT's:
    the tree comes first on the path, and the process runs in the tree's folder)."""
    code = (
        "import json, sys, cathlog; from benchmarks.bench_reset import measure; "
        "print(json.dumps({'cathlog': cathlog.__file__, **measure(int(sys.argv[1]))}))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code, str(episodes)],
        env={**os.environ, "PYTHONPATH": f"{tree}{os.pathsep}{ROOT}", "HF_HUB_OFFLINE": "1"},
        cwd=tree,
        capture_output=True,
        text=True,
        check=True,
    )
    out = json.loads(result.stdout.strip().splitlines()[-1])
    assert Path(out.pop("cathlog")).resolve().is_relative_to(tree.resolve()), "wrong cathlog"
    return out


def export(rev: str, into: Path) -> Path:
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", rev, "cathlog"], capture_output=True, check=True
    )
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive.stdout, check=True)
    return into


def _median(values):
    s = sorted(values)
    n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


def summarise(runs: list[dict]) -> dict:
    """Per case: median reset, mean episode (pool: each pass apart), over all rounds."""
    out = {}
    for case in CASES:
        resets = [v for r in runs for v in r[case]["reset_s"]]
        episodes = [r[case]["episode_s"] for r in runs]
        row = {"reset_median_s": _median(resets)}
        if "pool" in case:
            first = [v for e in episodes for v in e[:POOL]]
            second = [v for e in episodes for v in e[POOL:]]
            row["episode_s"] = sum(second) / len(second)
            row["episode_first_pass_s"] = sum(first) / len(first)
        else:
            flat = [v for e in episodes for v in e]
            row["episode_s"] = sum(flat) / len(flat)
        out[case] = row
    single = out["renal"]["episode_s"]
    for row in out.values():
        row["ratio"] = row["episode_s"] / single
        if "episode_first_pass_s" in row:
            row["ratio_first_pass"] = row["episode_first_pass_s"] / single
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", default="9ce9983", help="git revision measured beside")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--rounds", type=int, default=2, help="before/after pairs, alternated")
    parser.add_argument("--json", default="")
    args = parser.parse_args()
    print(os.popen("uptime").read().strip(), flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        before_tree = export(args.before, Path(tmp))
        runs = {"before": [], "after": []}
        for r in range(args.rounds):
            order = ("before", "after") if r % 2 == 0 else ("after", "before")
            for which in order:
                tree = before_tree if which == "before" else ROOT
                runs[which].append(run_tree(tree, args.episodes))
                print(f"  round {r}: {which} done", flush=True)
    print(os.popen("uptime").read().strip())
    table = {which: summarise(rs) for which, rs in runs.items()}
    print(f"\n{'case':36} {'':7} {'reset (med s)':>13} {'episode (s)':>12} {'x single':>9}")
    for case in CASES:
        for which in ("before", "after"):
            row = table[which][case]
            print(
                f"{case:36} {which:7} {row['reset_median_s']:13.3f} {row['episode_s']:12.3f} "
                f"{row['ratio']:9.2f}"
            )
            if "episode_first_pass_s" in row:
                print(
                    f"{'  (first pass: building the pool)':36} {which:7} {'':13} "
                    f"{row['episode_first_pass_s']:12.3f} {row['ratio_first_pass']:9.2f}"
                )
    if args.json:
        Path(args.json).write_text(json.dumps({"summary": table, "runs": runs}, indent=1))


if __name__ == "__main__":
    main()
