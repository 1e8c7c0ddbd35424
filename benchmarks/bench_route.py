"""What the route observation's fields allow: the route heuristic's success beside the old one's.

Run: ``nice -n 10 .venv/bin/python benchmarks/bench_route.py [--episodes 50] [--builtin 20]
[--workers 2] [--json OUT.jsonl]``.

Three policies on the same episodes (same seeds: same anatomy and initial bend angle):

* ``route-heuristic`` on the route observation perceived from the image (``obs_mode="image"``:
  the route planned on the roadmap, the tip, D and the bend's side estimated from the frames and
  the encoder): a simple rule on the fields alone, which bounds what a policy can learn from
  them;
* the same rule on the route observation from the ground truth (``obs_mode="privileged"``);
* ``heuristic``, the old scripted policy beside them: it reads the simulator's state (route,
  vessel, arc, bend angle) and plans with the simulator's own tip model, so it is not a policy
  of the 12 fields; nothing in the 12 fields says which way a daughter leaves.

Cases: the built-in phantoms (``--builtin`` episodes each, episode seeds 9000+i) and the
families on anatomies no other run uses: ``family:NAME?pool=N&seed=20000``, episode i in the
anatomy of seed 20000+i (``--episodes`` of renal, a third as many of arch and bifurcation).

A script, not a test: it prints success rates, each with the episodes it counts.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._parallel import run_parallel

FAMILY_SEED = 20_000  # the first anatomy seed of the families' pools: used by no other run
BUILTIN_SEED = 9000
BUILTINS = ("renal", "renal-steep", "carotid", "arch", "tortuous")
POLICIES = (
    ("route-heuristic", "image", "route"),
    ("route-heuristic", "privileged", "route"),
    ("heuristic", "privileged", "paper12"),
)


def run_case(job: dict) -> dict:
    """Episodes of one (case, policy) pair; each episode's outcome."""
    import numpy as np  # noqa: F401 (warm import in the spawned worker)

    from cathlog.control.rollout import make_policy
    from cathlog.sim.env import BifurcationNavEnv

    env = BifurcationNavEnv(
        phantom=job["phantom"], obs_mode=job["obs_mode"], observation=job["observation"]
    )
    policy = make_policy(job["policy"], env)
    outcomes = []
    for i in range(job["episodes"]):
        obs, _ = env.reset(seed=job["seed0"] + i)
        policy.reset()
        while True:
            obs, _, terminated, truncated, info = env.step(policy.act(obs))
            if terminated or truncated:
                break
        outcomes.append(info["failure"] or "success")
    return {**job, "outcomes": outcomes, "successes": outcomes.count("success")}


def jobs(episodes: int, builtin: int) -> list[dict]:
    cases = [(name, name, builtin, BUILTIN_SEED) for name in BUILTINS]
    for family, n in (("renal", episodes), ("arch", episodes // 3), ("bifurcation", episodes // 3)):
        # episode seed i -> anatomy FAMILY_SEED + i: every episode in a new, unseen anatomy
        cases.append((f"family:{family}", f"family:{family}?pool={n}&seed={FAMILY_SEED}", n, 0))
    return [
        {
            "case": label,
            "phantom": phantom,
            "episodes": n,
            "seed0": seed0,
            "policy": policy,
            "obs_mode": mode,
            "observation": observation,
        }
        for label, phantom, n, seed0 in cases
        for policy, mode, observation in POLICIES
    ]


def column(row: dict) -> str:
    return f"{row['policy']} ({row['obs_mode']})"


def print_row(row: dict) -> None:
    print(f"  {row['case']:20} {column(row):32} {row['successes']:3}/{row['episodes']}", flush=True)


def print_table(rows: list[dict]) -> None:
    columns = [f"{p} ({m})" for p, m, _ in POLICIES]
    print(f"\n{'case':20} " + " ".join(f"{c:>32}" for c in columns))
    for case in dict.fromkeys(r["case"] for r in sorted(rows, key=lambda r: r["case"])):
        cells = []
        for c in columns:
            r = next(r for r in rows if r["case"] == case and column(r) == c)
            rate = 100.0 * r["successes"] / r["episodes"]
            cells.append(f"{rate:5.0f} % ({r['successes']}/{r['episodes']})".rjust(32))
        print(f"{case:20} " + " ".join(cells))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=50, help="renal family episodes")
    parser.add_argument("--builtin", type=int, default=20, help="episodes per built-in")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", default="", help="append each run as a JSON line here")
    args = parser.parse_args()
    rows = run_parallel(
        run_case, jobs(args.episodes, args.builtin), args.workers, print_row, args.json
    )
    print_table(rows)


if __name__ == "__main__":
    main()
