"""Junction detection from the image: in time for a correction, lead distance, false alarms.

Run: ``.venv/bin/python benchmarks/bench_junctions.py [--episodes 30] [--seed 0]
[--phantoms renal,arch,tortuous,renal-steep,carotid] [--push-mm 2] [--jobs 2]``.

For each phantom, a constant-push policy (``--push-mm`` commanded per step, no rotation; the
env's random initial bend angle sends the tip down different branches) runs N seeded
episodes in the env's image mode (``info["at_bifurcation"]`` from the roadmap image and the
perceived tip; ``max_steps`` raised so the tip can cross the whole phantom). Per crossing of
a branch point (the simulator's branch events, every junction the tip passes, taken or not):

* **in time**: the detector fired at a step whose tip was at least ``--in-time-mm`` (5 mm)
  before the branch point (along the vessel), i.e. early enough for a correction;
* **lead**: the distance to the branch point (mm) at the first step it fired on that approach
  (median and 5th percentile over crossings; 0 when it never fired);
* **false detections**: steps where it fired with no branch point within the env's
  bifurcation zone + 5 mm ahead of the tip (too early, after a crossing, or nothing there),
  per 100 steps.

Also prints, once per phantom, each true branch point with the nearest junction found in the
roadmap image (px) and how many were found. A script, not a test.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from cathlog import constants as K
from cathlog.sim.env import BifurcationNavEnv


def run_phantom(phantom: str, episodes: int, seed: int, push_mm: float, in_time_mm: float):
    env = BifurcationNavEnv(phantom=phantom, max_steps=400)
    zone = env.config.bifurcation_zone_mm
    action = np.array([push_mm / env.config.max_translation_mm, 0.0], np.float32)
    crossings, steps, false = [], 0, 0
    start = time.perf_counter()
    for i in range(episodes):
        _, info = env.reset(seed=seed + i)
        history: list[tuple[float, bool]] = []  # (inserted depth mm, fired) per step
        fired = bool(info[K.INFO_AT_BIFURCATION])
        past = 0  # steps since the last branch point was left behind
        for _ in range(env.config.max_steps):
            ahead = env.next_branch_mm()
            past = past + 1 if not np.isfinite(ahead) else 0
            if past > 12 or env.sim.state.blocked_mm > 0:
                break  # nothing left to cross (a few steps beyond the last junction are kept)
            history.append((env.sim.state.depth, fired))
            if fired and not ahead <= zone + 5.0:
                false += 1
            depth_before = env.sim.state.depth
            _, _, terminated, truncated, info = env.step(action)
            steps += 1
            fired = bool(info[K.INFO_AT_BIFURCATION])
            for event in info["branch_events"]:
                # where the tip crossed it: the depth at the branch point (the push is
                # straight, so the steps before are behind it by the difference in depth)
                vessel, arc = event.split("->")[0].split("@")
                crossing = depth_before + float(arc[:-2]) - _arc_before(env, vessel, depth_before)
                leads = [crossing - d for d, f in history if f and 0 < crossing - d <= zone + 5.0]
                crossings.append(
                    {
                        "key": event.split("->")[0],
                        "in_time": any(lead >= in_time_mm for lead in leads),
                        "lead_mm": max(leads, default=0.0),
                    }
                )
            if terminated or truncated:
                break
    points = env.perceiver.bifurcations_px
    truth = env.camera.to_px(env.phantom.bifurcation_points())
    nearest = [float(np.min(np.hypot(*(points - t).T))) if len(points) else np.inf for t in truth]
    return {
        "phantom": phantom,
        "crossings": crossings,
        "steps": steps,
        "false": false,
        "found": len(points),
        "true": len(truth),
        "nearest_px": nearest,
        "wall_s": time.perf_counter() - start,
    }


def _arc_before(env, vessel: str, depth_before: float) -> float:
    """The arc (mm) on ``vessel`` that the tip had at ``depth_before`` (it was in ``vessel`` or
    entered it from its start during the push)."""
    for seg in reversed(env.sim.state.segments):
        if seg.vessel == vessel:
            return seg.s0 + depth_before - seg.path_start
    return 0.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--phantoms", default="renal,arch,tortuous,renal-steep,carotid")
    parser.add_argument("--push-mm", type=float, default=2.0, help="commanded push per step")
    parser.add_argument("--in-time-mm", type=float, default=5.0)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    names = args.phantoms.split(",")
    n = len(names)
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(
            pool.map(
                run_phantom,
                names,
                [args.episodes] * n,
                [args.seed] * n,
                [args.push_mm] * n,
                [args.in_time_mm] * n,
            )
        )
    print(
        f"\njunction detection from the roadmap image: constant push {args.push_mm} mm/step, "
        f"{args.episodes} episodes per phantom; in time = fired >= {args.in_time_mm} mm before"
    )
    print(
        f"{'phantom':12} {'crossings':>9} {'in time%':>8} {'lead med':>8} {'p5':>5} "
        f"{'false/100':>9} {'steps':>6} {'found/true':>10} {'nearest px (per branch point)':>30}"
    )
    for r in rows:
        c = r["crossings"]
        leads = np.array([x["lead_mm"] for x in c]) if c else np.zeros(1)
        near = " ".join(f"{v:.0f}" for v in r["nearest_px"])
        print(
            f"{r['phantom']:12} {len(c):9d} {100 * np.mean([x['in_time'] for x in c]):8.1f} "
            f"{np.median(leads):8.1f} {np.percentile(leads, 5):5.1f} "
            f"{100 * r['false'] / max(1, r['steps']):9.2f} {r['steps']:6d} "
            f"{r['found']:>4d}/{r['true']:<5d} {near:>30}"
        )
        missed = sorted({x["key"] for x in c if not x["in_time"]})
        if missed:
            print(f"{'':12} late or missed at: {', '.join(missed)}")


if __name__ == "__main__":
    main()
