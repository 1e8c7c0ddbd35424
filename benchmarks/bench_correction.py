"""Expert-in-the-loop correction and the scripted demonstrator on the built-in phantoms.

Run: ``.venv/bin/python benchmarks/bench_correction.py [--episodes 200] [--seed 0]
[--sources truth,vision] [--phantoms renal,arch,tortuous] [--detect zone,image] [--jobs 2]``.

For each phantom and pose source, runs the demonstrator (push forward between junctions, the
oracle expert and the fuzzy loop at each; ``make_demonstrator``) for N seeded episodes on the
env's default 960x720 camera. ``truth``: ground-truth poses and observations; ``vision``: the
vision pose source in the loop and for the oracle's ExtractPose(I_expert), image-derived
observations (the env's default). Prints two tables:

* corrections: how many, converged (both errors within eps_rot / eps_trans), entered the
  expert's daughter, iterations (median, p95), the final errors as the loop saw them and as
  ground truth (the final true tip and D against the true tip and D of the oracle's pose image),
  |e_trans| in cm and |e_rot| in deg (linear mapping, as the loop), median and p95;
* episodes: demonstrator success rate, steps and simulated time per episode (mean), and the
  wall time of the run.

A script, not a test: its wall times depend on the machine.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from cathlog import constants as K
from cathlog.control import CorrectionConfig, info_junction, make_demonstrator, zone_junction
from cathlog.control.rollout import run_episode
from cathlog.sim.env import BifurcationNavEnv


def run_condition(
    phantom: str, source: str, episodes: int, seed: int, detect: str = "zone"
) -> dict:
    """All episodes of one (phantom, pose source); plain values back (for the process pool).
    ``detect``: "zone" (the simulator's junction zone, the demonstrator's default) or
    "image" (the env's image-based ``info["at_bifurcation"]``)."""
    obs_mode = "privileged" if source == "truth" else "image"
    env = BifurcationNavEnv(phantom=phantom, obs_mode=obs_mode)
    cfg = CorrectionConfig()
    detector = zone_junction if detect == "zone" else info_junction
    wrapped, policy = make_demonstrator(env, pose_source=source, correction=cfg, detect=detector)
    mm_per_px = env.camera.spec.mm_per_px
    d_max = env.config.catheter.max_offset_mm / mm_per_px
    corrections, results = [], []
    start = time.perf_counter()
    for i in range(episodes):

        def keep(info):
            if info.get(K.INFO_IS_INTERVENTION):
                record = info["correction"]
                s, meta = record["summary"], record["target"]["meta"]
                last = record["steps"][-1] if record["steps"] else None
                true_tip = np.array(last["true_tip_px"] if last else meta["true_tip_px"])
                true_d = last["true_bend_offset_px"] if last else meta["true_d_px"]
                corrections.append(
                    {
                        "success": s["success"],
                        "iterations": s["iterations"],
                        "e_trans_cm": abs(s["e_trans_cm"]),
                        "e_rot_deg": abs(s["e_rot_deg"]),
                        "true_e_trans_cm": float(
                            np.hypot(*(true_tip - meta["true_tip_px"])) * mm_per_px / 10.0
                        ),
                        "true_e_rot_deg": abs(meta["true_d_px"] - true_d) * 90.0 / d_max,
                        "entered_intended": record["entered_intended"],
                        "side": int(record["target"].get("side", 0)),
                    }
                )

        r = run_episode(wrapped, policy, i, seed + i, on_step=keep)
        results.append((r.success, r.steps, r.sim_time_s))
    return {
        "phantom": phantom,
        "source": f"{source}/{detect}",
        "corrections": corrections,
        "episodes": results,
        "wall_s": time.perf_counter() - start,
        "eps": (cfg.eps_trans_cm, cfg.eps_rot_deg),
    }


def _med_p95(values) -> str:
    v = np.asarray(values, float)
    return f"{np.median(v):5.2f} {np.percentile(v, 95):6.2f}"


def print_tables(rows: list[dict]) -> None:
    eps_t, eps_r = rows[0]["eps"]
    print(f"\ncorrections at bifurcations (eps_trans = {eps_t} cm, eps_rot = {eps_r} deg)")
    print(
        f"{'phantom':11} {'source':12} {'n':>5} {'conv%':>6} {'daught%':>7} {'it med':>6} "
        f"{'p95':>4} {'side%':>5} | {'|e_t| cm med p95':>16} {'|e_r| deg med p95':>17} | "
        f"{'true |e_t| cm':>14} {'true |e_r| deg':>14}"
    )
    for row in rows:
        c = row["corrections"]
        it = np.array([x["iterations"] for x in c], float)
        print(
            f"{row['phantom']:11} {row['source']:12} {len(c):5d} "
            f"{100 * np.mean([x['success'] for x in c]):6.1f} "
            f"{100 * np.mean([bool(x['entered_intended']) for x in c]):7.1f} "
            f"{np.median(it):6.1f} {np.percentile(it, 95):4.0f} "
            f"{100 * np.mean([x['side'] != 0 for x in c]):5.1f} | "
            f"{_med_p95([x['e_trans_cm'] for x in c]):>16} "
            f"{_med_p95([x['e_rot_deg'] for x in c]):>17} | "
            f"{_med_p95([x['true_e_trans_cm'] for x in c]):>14} "
            f"{_med_p95([x['true_e_rot_deg'] for x in c]):>14}"
        )
    print("\ndemonstrator episodes")
    print(
        f"{'phantom':11} {'source':12} {'episodes':>8} {'success%':>8} {'steps':>6} "
        f"{'sim s':>6} {'wall s':>7}"
    )
    for row in rows:
        e = np.array(row["episodes"], float)
        print(
            f"{row['phantom']:11} {row['source']:12} {len(e):8d} {100 * e[:, 0].mean():8.1f} "
            f"{e[:, 1].mean():6.2f} {e[:, 2].mean():6.1f} {row['wall_s']:7.1f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200, help="episodes per condition")
    parser.add_argument("--seed", type=int, default=0, help="episode i is reset with seed + i")
    parser.add_argument("--phantoms", default="renal,arch,tortuous", help="comma-separated")
    parser.add_argument("--sources", default="truth,vision", help="pose sources, comma-separated")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes")
    parser.add_argument(
        "--detect",
        default="zone",
        help="junction detectors, comma-separated: zone (the simulator's, the demonstrator's "
        "default) and/or image (the env's image-based at_bifurcation)",
    )
    args = parser.parse_args()
    conditions = [
        (p, s, args.episodes, args.seed, d)
        for d in args.detect.split(",")
        for s in args.sources.split(",")
        for p in args.phantoms.split(",")
    ]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(run_condition, *zip(*conditions, strict=True)))
    print_tables(rows)


if __name__ == "__main__":
    main()
