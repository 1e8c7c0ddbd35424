"""Anatomy families: generation, solvability, the expert on them, junctions, reset cost.

Run: ``.venv/bin/python benchmarks/bench_families.py [--phantoms 100] [--families
renal,arch,bifurcation] [--workers 2] [--json OUT.json]``.

For each family, the anatomies of seeds 0..N-1 (what ``family:NAME`` draws for episodes reset
with those seeds) are generated and measured:

* generation: wall time per phantom (the kept candidate and the ones the geometric checks
  redrew), and the fraction of candidates redrawn;
* solvability: the rule of ``cathlog phantom generate`` (the demonstrator succeeds in 2 of 2
  episodes, seeds 0 and 1): the fraction rejected, and the check's time;
* the expert's success: one demonstrator episode per phantom with a seed the rule never used
  (1000 + i), on all N drawn phantoms (what training on the family meets) and on the kept ones;
* junctions from the image: for every phantom, the roadmap junctions the perception finds
  against the file's branch points that the camera can see (a branch whose first 5 mm project
  to at least 2 mm), matched within 4 mm: recall on the route's junctions and on all, and
  detections matching none;
* the reset cost: ``env.reset(seed=s)`` to a new anatomy (generation, camera scene,
  perception's roadmap) against a reset in the same anatomy, timed interleaved in one process,
  with its parts.

A script, not a test: its wall times depend on the machine (print ``uptime`` beside them).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

MATCH_MM = 4.0
FRESH_SEED = 1000


def visible_junctions(phantom) -> tuple[np.ndarray, np.ndarray]:
    """(K, 3) branch points whose branch the camera sees leave (its first 5 mm project to
    >= 2 mm), and (K,) bool: on the route."""
    route = set(phantom.route())
    pts, on_route = [], []
    for vid, branch_list in phantom.branches.items():
        for b, child in branch_list:
            c = phantom.vessels[child]
            d = c.point(min(5.0, c.length)) - c.pos[0]
            if float(np.hypot(d[0], d[1])) < 2.0:
                continue
            p = phantom.vessels[vid].point(b)
            if any(np.linalg.norm(p - q) < 1.0 for q in pts):
                continue
            pts.append(p)
            on_route.append(vid in route and child in route)
    return np.array(pts).reshape(-1, 3), np.array(on_route, bool)


def junction_match(env) -> dict:
    found = np.asarray(getattr(env.perceiver, "bifurcations_px", np.zeros((0, 2))), float)
    found = found.reshape(-1, 2)
    true, on_route = visible_junctions(env.phantom)
    true_px = env.camera.to_px(true).reshape(-1, 2)
    tol = MATCH_MM / env.camera.spec.mm_per_px
    if len(found) and len(true_px):
        d = np.linalg.norm(true_px[:, None] - found[None], axis=2)
        hit = d.min(axis=1) <= tol
        spurious = int(np.sum(d.min(axis=0) > tol))
    else:
        hit, spurious = np.zeros(len(true_px), bool), len(found)
    return {
        "true": len(true_px),
        "hit": int(hit.sum()),
        "route": int(on_route.sum()),
        "route_hit": int(hit[on_route].sum()),
        "spurious": spurious,
    }


def run_phantom(family: str, seed: int) -> dict:
    """Everything measured on one family seed (in a worker process)."""
    from cathlog.control import make_demonstrator
    from cathlog.control.rollout import run_episode
    from cathlog.control.solvable import SolvableConfig, check_solvable
    from cathlog.sim.env import BifurcationNavEnv
    from cathlog.sim.families import generate

    t0 = time.perf_counter()
    g = generate(family, seed)
    gen_s = time.perf_counter() - t0
    verdict = check_solvable(g.phantom, SolvableConfig())
    env = BifurcationNavEnv(phantom=g.phantom)
    junctions = junction_match(env)
    wrapped, policy = make_demonstrator(env)
    fresh = run_episode(wrapped, policy, 0, FRESH_SEED + seed)
    env.close()
    return {
        "family": family,
        "seed": seed,
        "attempt": g.attempt,
        "generate_s": gen_s,
        "solved": verdict.solved,
        "check_s": verdict.seconds,
        "fresh_success": fresh.success,
        "fresh_failure": fresh.failure,
        "junctions": junctions,
        "params": {k: v for k, v in g.params.items() if not isinstance(v, dict | list)},
    }


def reset_cost(family: str, rounds: int) -> dict:
    """Interleaved: reset to a new anatomy, then reset again in the same one; and the parts."""
    from cathlog.sim.camera import Camera
    from cathlog.sim.env import BifurcationNavEnv
    from cathlog.sim.families import generate

    env = BifurcationNavEnv(phantom=f"family:{family}")
    env.reset(seed=10_000)  # warm-up (imports, first allocations)
    new, same, gen, cam, per = [], [], [], [], []
    for i in range(rounds):
        seed = 10_001 + i
        t = time.perf_counter()
        env.reset(seed=seed)
        new.append(time.perf_counter() - t)
        t = time.perf_counter()
        env.reset(seed=seed)
        same.append(time.perf_counter() - t)
        t = time.perf_counter()
        g = generate(family, seed)
        gen.append(time.perf_counter() - t)
        t = time.perf_counter()
        Camera(g.phantom, env.config.camera)
        cam.append(time.perf_counter() - t)
        t = time.perf_counter()
        env._build(g.phantom)  # camera + perceiver: the perceiver is the difference
        per.append(time.perf_counter() - t - cam[-1])
    med = {k: float(np.median(v)) for k, v in dict(new=new, same=same, gen=gen, cam=cam).items()}
    med["perceiver"] = float(np.median(per))
    med["ratio"] = med["new"] / med["same"]
    return med


def _rate(values) -> str:
    v = np.asarray(list(values), float)
    return f"{100 * v.mean():5.1f} %" if len(v) else "  n/a"


def print_tables(rows: list[dict], costs: dict[str, dict], load: tuple) -> None:
    print(f"\nload average before / after: {load[0]} / {load[1]}")
    print(
        f"\n{'family':12} {'n':>4} {'gen ms':>7} {'redrawn':>8} {'rejected':>9} {'check s':>8} "
        f"{'expert all':>10} {'expert kept':>11} | {'junctions':>9} {'route':>7} {'spurious':>8}"
    )
    for family in dict.fromkeys(r["family"] for r in rows):
        rs = [r for r in rows if r["family"] == family]
        attempts = sum(r["attempt"] for r in rs)
        j = {k: sum(r["junctions"][k] for r in rs) for k in rs[0]["junctions"]}
        print(
            f"{family:12} {len(rs):4d} {1000 * np.median([r['generate_s'] for r in rs]):7.0f} "
            f"{100 * attempts / (attempts + len(rs)):6.1f} % "
            f"{100 * np.mean([not r['solved'] for r in rs]):7.1f} % "
            f"{np.median([r['check_s'] for r in rs]):8.2f} "
            f"{_rate(r['fresh_success'] for r in rs):>10} "
            f"{_rate(r['fresh_success'] for r in rs if r['solved']):>11} | "
            f"{100 * j['hit'] / max(1, j['true']):7.1f} % "
            f"{100 * j['route_hit'] / max(1, j['route']):5.1f} % "
            f"{j['spurious'] / len(rs):6.2f}/ph"
        )
    print("\n(gen ms: median per phantom, redrawn candidates included; rejected: by the expert")
    print(" rule, 2 of 2 demonstrator episodes; expert all / kept: one fresh-seed demonstrator")
    print(" episode per drawn / kept phantom; junctions: found within 4 mm, all visible / route)")
    if costs:
        print(
            f"\n{'reset (median s)':16} {'new':>6} {'same':>6} {'ratio':>6} | {'generate':>8} "
            f"{'camera':>7} {'perceiver':>9}"
        )
        for family, c in costs.items():
            print(
                f"{family:16} {c['new']:6.3f} {c['same']:6.3f} {c['ratio']:6.1f} | "
                f"{c['gen']:8.3f} {c['cam']:7.3f} {c['perceiver']:9.3f}"
            )
    failed = [r for r in rows if not r["solved"] or not r["fresh_success"]]
    if failed:
        print("\nphantoms the expert failed on (seed: rule verdict, fresh episode's failure):")
        for r in failed:
            print(f"  {r['family']}-{r['seed']}: solved={r['solved']} fresh={r['fresh_failure']!r}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--phantoms", type=int, default=100, help="seeds per family")
    parser.add_argument("--families", default="renal,arch,bifurcation")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--reset-rounds", type=int, default=10)
    parser.add_argument(
        "--json", default="", help="write every row to this JSON file (and FILE.jsonl as they come)"
    )
    args = parser.parse_args()
    families = args.families.split(",")
    load0 = os.getloadavg()
    jobs = [(f, s) for f in families for s in range(args.phantoms)]
    rows = []
    sink = open(f"{args.json}l", "w") if args.json else None
    with ProcessPoolExecutor(args.workers) as pool:
        for row in pool.map(run_phantom, *zip(*jobs, strict=True), chunksize=2):
            rows.append(row)
            if sink:  # every row as it arrives, so a cut-off run keeps what it measured
                sink.write(json.dumps(row, default=str) + "\n")
                sink.flush()
            if len(rows) % 10 == 0:
                print(f"{len(rows)}/{len(jobs)} phantoms measured", flush=True)
        rounds = [args.reset_rounds] * len(families)
        costs = dict(zip(families, pool.map(reset_cost, families, rounds), strict=True))
    load1 = os.getloadavg()
    print_tables(
        rows, costs, (tuple(round(x, 1) for x in load0), tuple(round(x, 1) for x in load1))
    )
    if sink:
        sink.close()
    if args.json:
        Path(args.json).write_text(
            json.dumps({"rows": rows, "reset": costs}, indent=1, default=str)
        )


if __name__ == "__main__":
    main()
