"""What a learner does over training, read back from its run folders (issue 19's diagnosis).

::

    python benchmarks/bench_learner.py diagnose RUN [RUN ...] [--block 50]
    python benchmarks/bench_learner.py table RUN [RUN ...]

``RUN`` is a training run folder (``train.mcap``, ``episodes.csv``; an ``eval/`` folder beside
them if ``cathlog eval`` ran), or a folder above several (every run folder under it is read).

``diagnose`` prints, per run and per block of ``--block`` episodes:

* how episodes end: success / out of view / push limit / time limit (``episodes.csv``);
* where the tip is when an episode fails (the vessel of its last step, ``train.mcap``);
* the junction crossings (the recording's ``bifurcation_errors``, every algorithm): how many,
  how many entered another vessel than the route's, the crossing's rotation error against
  the orientation that enters the route's daughter (``|e_rot_deg|``, the oracle's designated
  pose) for the right and the wrong crossings, and who crossed (policy or expert);
* pulling back: the share of the policy's steps with a negative translation, the mean reward
  they earned, and how many of them were taken in an off-route vessel;
* the learner: mean critic value of the first state (``q_start``) against the discounted return
  the episode earned (``mc_return``), SAC's entropy coefficient at the block's end, the critic
  loss, the interventions per episode.

``plot RUN ... --out FILE.png`` draws, per run, the rolling 20-episode training success, the
interventions per episode (rolling 20) and SAC's entropy coefficient against the episode.

``mirror [--phantom renal] [--ahead-mm 8]`` prints what the observation says of the bend's
orientation: with the tip ``--ahead-mm`` before the first junction (ground truth, a small camera),
for theta in -180..160 deg the observed bend offset D and heading, and the route's margin at the
junction (> 0: the tip enters the route's daughter).

``alone EVAL.mcap|DIR ...`` prints how each evaluation alone ended: successes, the failures by
kind and the tip's last vessel, the share of steps turning by |a_rot| > 0.9.

``limit CHECKPOINT [--episodes 30] [--stochastic]`` plays a checkpoint's policy (no expert, on
the env it trained on) and, for each episode that ends at the 20-step limit, prints the critic's
value of the last step, Q(s_19, a_19), beside the two targets it could have been trained
towards: the termination, r_19, and the bootstrap, r_19 + gamma Q'(s_20, pi(s_20)), where s_20
(step fraction 1.0) is a state no stored transition starts from (``TrainConfig.
time_limit_bootstrap``, docs/learning.md section 6).

``table`` prints one row per run for the ablation table of ``docs/learning.md``: variant (the
TrainConfig fields that differ from the defaults), seed, training success, last 50, episodes
to convergence (``>N``: censored), interventions per episode over the last 50, and the final
policy's success alone (the run's ``eval/*/eval-summary.json``), then the mean per variant.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cathlog import constants as K
from cathlog.record.reader import read_episodes, read_steps
from cathlog.sim.catalog import load_phantom
from cathlog.train.config import TrainConfig, load_train_config
from cathlog.train.metrics import convergence_episode

ENDINGS = ("success", "out_of_view", "push_limit", "max_steps")


def run_folders(paths: list[str]) -> list[Path]:
    out: list[Path] = []
    for p in map(Path, paths):
        if (p / "episodes.csv").exists():
            out.append(p)
        else:
            out += sorted(q.parent for q in p.rglob("episodes.csv") if "eval" not in q.parts)
    return out


def variant(config: TrainConfig) -> str:
    """The fields of ``config`` that differ from TrainConfig's defaults (not seed or paths)."""
    base = TrainConfig(algo=config.algo, expert_data=config.expert_data).to_dict()
    skip = {"seed", "out", "overwrite", "progress", "frames", "frame_every", "checkpoint_every"}
    diff = [
        f"{k}={v}"
        for k, v in config.to_dict().items()
        if k not in skip and k != "env" and base.get(k) != v
    ]
    return " ".join([config.algo, *diff])


def eval_success(run: Path) -> float | None:
    for path in sorted((run / "eval").glob("*/eval-summary.json")):
        data = json.loads(path.read_text())
        if data.get("phantom", "renal") in ("renal", "") or "renal" in path.parent.name:
            return float(data["success_rate"])
    return None


def ending(row: pd.Series) -> str:
    return "success" if bool(row["success"]) else str(row["failure"] or "other")


def diagnose(run: Path, block: int) -> None:
    config = load_train_config(run / "train-config.json")
    episodes = pd.read_csv(run / "episodes.csv")
    route = load_phantom(config.env.phantom).route()
    steps = read_steps(run / "train.mcap")
    summaries = read_episodes(run / "train.mcap")
    last_vessel = steps.groupby("episode")["vessel"].last()
    print(f"\n== {run}  ({variant(config)}, seed {config.seed}; route {' -> '.join(route)})")
    head = (
        "episodes  success oov  push  time | fail: tip in (top 3)              | cross wrong"
        " |erot| ok/wrong (n pol/exp) | pull% r(pull) offroute | q_start mc_ret ent_coef"
        " critic_loss interv/ep"
    )
    print(head)
    for lo in range(0, len(episodes), block):
        ep = episodes.iloc[lo : lo + block]
        ids = set(ep["episode"])
        ends = ep.apply(ending, axis=1).value_counts()
        counts = " ".join(f"{int(ends.get(k, 0)):4d}" for k in ENDINGS)
        fails = [e for e in ep["episode"] if not bool(episodes.loc[e, "success"])]
        where = last_vessel.reindex(fails).value_counts().head(3)
        where_s = ", ".join(f"{v} {n}" for v, n in where.items()) or "-"
        crossings = [
            c
            for _, s in summaries[summaries["episode"].isin(ids)].iterrows()
            for c in (s["bifurcation_errors"] or [])
        ]
        n_cross = len(crossings)
        wrong = [c for c in crossings if c.get("entered") and not c.get("intended")]
        ok = [c for c in crossings if c.get("intended")]

        def erot(cs: list[dict]) -> str:
            vals = [abs(c["e_rot_deg"]) for c in cs if c.get("e_rot_deg") is not None]
            return f"{np.mean(vals):5.1f}" if vals else "    -"

        by = [c.get("source", "") for c in crossings]
        n_pol = sum(1 for b in by if b == "policy")
        st = steps[steps["episode"].isin(ids) & (steps["source"] == "policy")]
        pull = st[st["action.translation"] < 0]
        pull_pct = len(pull) / max(1, len(st))
        r_pull = pull["reward"].mean() if len(pull) else float("nan")
        offroute = int((~pull["vessel"].isin(route)).sum())
        ent = ep["ent_coef"].iloc[-1] if "ent_coef" in ep else float("nan")
        crit = ep["critic_loss"].mean() if "critic_loss" in ep else float("nan")
        q0 = ep["q_start"].mean() if "q_start" in ep else float("nan")
        mc = ep["mc_return"].mean() if "mc_return" in ep else float("nan")
        print(
            f"{lo:4d}-{lo + len(ep) - 1:<4d} {counts} | {where_s:34s} |"
            f" {n_cross:5d} {len(wrong):5d}"
            f"  {erot(ok)}/{erot(wrong)} ({n_pol:3d}/{n_cross - n_pol:3d})  | {pull_pct:4.0%}"
            f" {r_pull:7.2f} {offroute:5d}    | {q0:7.1f} {mc:6.1f} {ent:8.3f} {crit:11.1f}"
            f" {ep['interventions'].mean():6.2f}"
        )


def junctions(run: Path, block: int) -> None:
    """Per block and junction: the crossings by the vessel entered (the route's daughter
    first), the mean |e_rot| of each, and who crossed (policy / expert)."""
    config = load_train_config(run / "train-config.json")
    route = load_phantom(config.env.phantom).route()
    summaries = read_episodes(run / "train.mcap")
    print("per junction: entered n (|e_rot| deg), route's daughter marked *; policy/expert")
    n = int(summaries["episode"].max()) + 1
    for lo in range(0, n, block):
        part = summaries[summaries["episode"].between(lo, lo + block - 1)]
        cs = [c for errs in part["bifurcation_errors"] for c in (errs or [])]
        by: dict[str, list[dict]] = {}
        for c in cs:
            by.setdefault(c["bifurcation"], []).append(c)
        cells = []
        for key in sorted(by, key=lambda k: (route.index(k.split("@")[0]), k)):
            group = by[key]
            entered: dict[str, list[float]] = {}
            for c in group:
                entered.setdefault(c["entered"] or "-", []).append(abs(c["e_rot_deg"]))
            daughter = group[0]["daughter"]
            text = ", ".join(
                f"{'*' if v == daughter else ''}{v} {len(e)} ({np.mean(e):.0f})"
                for v, e in sorted(entered.items(), key=lambda kv: kv[0] != daughter)
            )
            pol = sum(1 for c in group if c.get("source") == "policy")
            cells.append(f"{key}: {text}; {pol}/{len(group) - pol}")
        print(f"  {lo:4d}-{lo + block - 1:<4d} " + " | ".join(cells))


def table(runs: list[Path]) -> None:
    rows = []
    for run in runs:
        config = load_train_config(run / "train-config.json")
        ep = pd.read_csv(run / "episodes.csv")
        s = ep["success"].astype(bool).to_numpy()
        rows.append(
            {
                "variant": variant(config),
                "seed": config.seed,
                "train": float(s.mean()),
                "last50": float(s[-50:].mean()),
                "converged": convergence_episode(s),
                "n": len(s),
                "interv50": float(ep["interventions"].iloc[-50:].mean()),
                "alone": eval_success(run),
            }
        )
    print(
        "variant | seed | training success | last 50 | episodes to convergence |"
        " interventions/ep (last 50) | alone on renal"
    )
    for r in rows:
        conv = f">{r['n']}" if r["converged"] is None else str(r["converged"])
        alone = "-" if r["alone"] is None else f"{r['alone']:.1%}"
        print(
            f"{r['variant']} | {r['seed']} | {r['train']:.1%} | {r['last50']:.1%} | {conv} |"
            f" {r['interv50']:.2f} | {alone}"
        )
    print("\nper variant (mean over seeds; convergence: median, censored = never):")
    for v in dict.fromkeys(r["variant"] for r in rows):
        rs = [r for r in rows if r["variant"] == v]
        conv = sorted(r["converged"] if r["converged"] is not None else np.inf for r in rs)
        med = statistics.median(conv)
        alone = [r["alone"] for r in rs if r["alone"] is not None]
        alone_s = f"{statistics.mean(alone):.1%} (worst {min(alone):.1%})" if alone else "-"
        print(
            f"{v} | {len(rs)} seeds ({', '.join(str(r['seed']) for r in rs)}) |"
            f" {statistics.mean(r['train'] for r in rs):.1%} |"
            f" {statistics.mean(r['last50'] for r in rs):.1%} |"
            f" {'>' + str(rs[0]['n']) if med == np.inf else int(med)}"
            f" ({sum(r['converged'] is not None for r in rs)}/{len(rs)} converged) |"
            f" {statistics.mean(r['interv50'] for r in rs):.2f} | {alone_s}"
        )


def plot(runs: list[Path], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for run in runs:
        config = load_train_config(run / "train-config.json")
        ep = pd.read_csv(run / "episodes.csv")
        label = f"{variant(config)} s{config.seed}"
        axes[0].plot(ep["episode"], ep["success"].astype(float).rolling(20).mean(), label=label)
        axes[1].plot(ep["episode"], ep["interventions"].rolling(20).mean(), label=label)
        if "ent_coef" in ep:
            axes[2].plot(ep["episode"], ep["ent_coef"], label=label)
    for ax, title in zip(
        axes,
        ("training success (rolling 20)", "interventions / episode (rolling 20)", "SAC alpha"),
        strict=True,
    ):
        ax.set_title(title)
        ax.set_xlabel("episode")
        ax.grid(alpha=0.3)
    axes[0].axhline(0.9, color="k", lw=0.8, ls="--")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    print(f"wrote {out}")


def mirror(phantom: str, ahead_mm: float) -> None:
    import math

    from cathlog.control.policies import junction_margin, junctions_ahead
    from cathlog.sim.camera import CameraConfig
    from cathlog.sim.env import BifurcationNavEnv, EnvConfig

    env = BifurcationNavEnv(
        EnvConfig(
            phantom=phantom,
            obs_mode="privileged",
            camera=CameraConfig(width_px=192, height_px=144),
        )
    )
    env.reset(seed=0)
    while env.next_branch_mm() > ahead_mm:
        step = min(1.0, (env.next_branch_mm() - ahead_mm + 0.5) / 13.5)
        env.step(np.array([max(step, 0.05), 0.0]))
    sim = env.sim
    b, enter = junctions_ahead(env, sim.tip_vessel, sim.tip_arc, sim.tip_arc + 20)[0]
    print(
        f"{phantom}: junction {sim.tip_vessel}@{b:.2f}mm -> {enter},"
        f" tip {b - sim.tip_arc:.1f} mm before"
    )
    print("theta_deg  D      heading            margin")
    for deg in range(-180, 180, 20):
        theta = math.radians(deg)
        sim.state.tip_angle = theta
        sim._pose = None
        obs = env.observe(env.true_pose())
        margin = junction_margin(env, b, enter, theta)
        print(f"{deg:5d}  {obs[4]:6.2f}  ({obs[2]:5.2f}, {obs[3]:5.2f})  {margin:6.2f}")
    env.close()


def alone(paths: list[str]) -> None:
    """How each evaluation (``eval.mcap``, the policy alone) ended: successes, its failures by
    kind and the tip's last vessel, and the share of steps that turn the base by more than 0.9
    of the range (a policy that spins instead of setting the bend)."""
    files = sorted(
        {
            f
            for p in paths
            for f in ([Path(p)] if p.endswith(".mcap") else Path(p).rglob("eval.mcap"))
        }
    )
    for f in files:
        eps, st = read_episodes(f), read_steps(f)
        last = st.groupby("episode").tail(1)
        fails = last[~last.episode.isin(eps[eps.success].episode)]
        kinds = Counter(zip(fails.failure, fails.vessel, strict=True))
        spin = float((st["action.rotation"].abs() > 0.9).mean())
        print(
            f"{f}: {int(eps.success.sum())}/{len(eps)} alone; |a_rot| > 0.9 on {spin:.0%} of "
            f"{len(st)} steps; failures: "
            + (", ".join(f"{k}/{v} {n}" for (k, v), n in kinds.most_common()) or "none")
        )


def limit(checkpoint: Path, episodes: int, stochastic: bool) -> None:
    """Q at the time limit: the last step's value against the termination's and the
    bootstrap's targets, for the episodes of a checkpoint's policy that end there."""
    import torch

    from cathlog.train.checkpoint import load_checkpoint
    from cathlog.train.config import train_config_from_dict
    from cathlog.train.envs import make_train_env

    ckpt = load_checkpoint(checkpoint)
    config = train_config_from_dict(ckpt.info.config)
    model = ckpt.model
    env = make_train_env(config, expert=False)

    def q(obs: np.ndarray, act: np.ndarray) -> float:
        o = torch.as_tensor(obs[None], dtype=torch.float32)
        a = torch.as_tensor(act[None], dtype=torch.float32)
        with torch.no_grad():
            return min(float(v) for v in model.critic_target(o, a))

    rows = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=7_000_000 + ep)
        first = None
        while True:
            act, _ = model.predict(obs, deterministic=not stochastic)
            q_here = q(obs, act)
            first = q_here if first is None else first
            obs, reward, terminated, truncated, info = env.step(act)
            if terminated or truncated:
                break
        if not truncated:
            continue
        q_after = q(obs, model.predict(obs, deterministic=True)[0])
        rows.append((first, q_here, reward, q_after, reward + config.gamma * q_after))
        print(
            f"episode {ep}: tip in {info.get(K.INFO_VESSEL, '?')}, Q(s_0) {first:8.1f}, "
            f"Q(s_19, a_19) {q_here:8.1f}; targets: terminal {reward:7.1f}, bootstrapped "
            f"{rows[-1][4]:8.1f} (Q'(s_20) {q_after:8.1f})"
        )
    env.close()
    kind = "stochastic" if stochastic else "deterministic"
    print(
        f"{checkpoint} ({config.algo}, time_limit_bootstrap={config.time_limit_bootstrap}): "
        f"{len(rows)} of {episodes} {kind} episodes end at the time limit",
        end="",
    )
    if rows:
        m = np.mean(rows, axis=0)
        print(
            f"; mean Q(s_19, a_19) {m[1]:.1f}, terminal target {m[2]:.1f}, bootstrapped "
            f"target {m[4]:.1f}, Q'(s_20) {m[3]:.1f}"
        )
    else:
        print()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("diagnose")
    d.add_argument("runs", nargs="+")
    d.add_argument("--block", type=int, default=50)
    t = sub.add_parser("table")
    t.add_argument("runs", nargs="+")
    m = sub.add_parser("mirror")
    m.add_argument("--phantom", default="renal")
    m.add_argument("--ahead-mm", type=float, default=8.0)
    a = sub.add_parser("alone")
    a.add_argument("paths", nargs="+", help="eval.mcap files or folders holding them")
    lim = sub.add_parser("limit")
    lim.add_argument("checkpoint", type=Path)
    lim.add_argument("--episodes", type=int, default=30)
    lim.add_argument("--stochastic", action="store_true", help="sample the policy's actions")
    p = sub.add_parser("plot")
    p.add_argument("runs", nargs="+")
    p.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    if args.cmd == "mirror":
        mirror(args.phantom, args.ahead_mm)
        return
    if args.cmd == "limit":
        limit(args.checkpoint, args.episodes, args.stochastic)
        return
    if args.cmd == "alone":
        alone(args.paths)
        return
    runs = run_folders(args.runs)
    if not runs:
        sys.exit("no run folder (episodes.csv) under the given paths")
    if args.cmd == "diagnose":
        for run in runs:
            diagnose(run, args.block)
            junctions(run, args.block)
    elif args.cmd == "plot":
        plot(runs, args.out)
    else:
        table(runs)


if __name__ == "__main__":
    main()
