"""Recorder cost per frame format: bytes per step, env steps/s with and without the recorder,
strict vs fast durability, and the projected size of a paper-profile study.

    .venv/bin/python benchmarks/bench_record.py [--steps N] [--rounds R] [--out DIR]
        [--sections writer,env,study] [--rows raw,jpeg,png,video,none,training,training-fast]

1. Writer throughput. Synthetic 20-step episodes of 960x720 mono8 frames like the camera's
   (flat gray plus sensor noise of std 5 gray levels) and a /step each, timed from the first
   step after two warm-up episodes until ``close()`` returns: what the writer process
   sustains per format (frames it encodes and writes per second).
2. Env rows. The default env (``BifurcationNavEnv()``: image observations, a 960x720 frame
   rendered and perceived every step) with the same random actions and episode seeds, bare
   and recorded through ``RecordEpisodes`` with a frame every state in each format
   (``Recorder``'s compression "auto": none for raw frames, zstd otherwise), strict (the
   default) and, for the training preset, ``fast``. Every round runs each row once, in an
   order rotated each round, after one untimed episode; the table gives the median steps/s
   over the rounds, their spread (min-max), the ratio of the recorded median to the bare
   one (the target: the recorder costs at most 10% of a step, ratio >= 0.91), the median of
   the ratios within each round (runs seconds apart: steadier when the load changes), the env
   process's CPU time per step and its ratio to the bare one (what the env pays itself,
   apart from waiting for the writer: steadier than wall time on a loaded machine), and bytes
   per recorded step.
3. Study projection for ``FrameConfig.TRAINING``: the sizes of its regular frames and key
   frames (from the training row's file, random-policy episodes without corrections; as
   stored, zstd included), everything else per step (the "none" row's file, the same
   episodes) and per expert correction (from the demonstrator's episodes, an expert
   correction at every junction), put together for the paper's protocol: 6
   configurations x 10 seeds x 300 episodes of 15 steps (270,000 steps), two of the
   configurations (SAC-EIL, SAC-EIL-GAIL) corrected from episode 50 on at every junction
   the demonstrator meets (an upper bound: a learning policy that fails early meets fewer).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from cathlog.record import schema as s
from cathlog.record.frames import TRAINING_FRAMES, FrameConfig
from cathlog.record.writer import Recorder

SHAPE = (720, 960)
EPISODE = 20  # steps per synthetic episode (the env's max_steps)
TARGET_RATIO = 1 / 1.1
STUDY = {"configurations": 6, "seeds": 10, "episodes": 300, "steps_per_episode": 15}
EIL_CONFIGURATIONS, EIL_FROM_EPISODE = 2, 50
BUDGET_BYTES = 10e9

FORMATS: dict[str, FrameConfig] = {
    "raw": FrameConfig(format="raw"),
    "jpeg": FrameConfig(format="jpeg"),
    "png": FrameConfig(format="png"),
    "video": FrameConfig(format="video"),
    "none": FrameConfig(format="none"),
    "training": TRAINING_FRAMES,
}


def synthetic_frames(n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    base = np.full(SHAPE, 150.0)
    return [np.clip(base + rng.normal(0, 5, SHAPE), 0, 255).astype(np.uint8) for _ in range(n)]


def step(episode: int, k: int) -> s.Step:
    obs = tuple((np.linspace(-1, 1, 12) * (k + 1) / 20).tolist())
    terms = {"progress": 1.0, "rotation": -0.1, "alignment": -0.05, "success": 0.0, "failure": 0.0}
    return s.Step(episode, k, 0.5 * k, obs, (1.0, 0.0), (1.0, 0.0), 0.85, terms)


def write_episode(rec: Recorder, episode: int, steps: int, frames: list[np.ndarray] | None):
    for i in range(steps):
        if frames is not None:
            rec.write_frame(0.5 * i, frames[(episode * EPISODE + i) % len(frames)])
        rec.write_step(step(episode, i))
    rec.end_episode(s.EpisodeSummary(episode, steps, 0.85 * steps, True, 0.5 * steps))


def write_synthetic(path: Path, steps: int, images, **recorder) -> tuple[float, float]:
    """``steps`` steps in 20-step episodes after two 1-step warm-up episodes (when the second
    ends, the writer process is up and has written the first); (seconds, bytes/step)."""
    path.unlink(missing_ok=True)
    rec = Recorder(path, **recorder)
    for episode in range(2):
        write_episode(rec, episode, 1, images)
    t0 = time.perf_counter()
    for episode in range(2, 2 + steps // EPISODE):
        write_episode(rec, episode, EPISODE, images)
    rec.close()
    seconds = time.perf_counter() - t0
    return seconds, path.stat().st_size / (2 + steps // EPISODE * EPISODE)


def env_run(env, actions: np.ndarray, path: Path | None, **recorder) -> tuple[float, float, int]:
    """(steps/s, CPU s/step of this process, steps taken) of ``actions`` after an untimed
    episode, recorded to ``path`` (a Recorder with ``recorder``) unless it is None."""
    from cathlog.record.wrapper import RecordEpisodes

    rec = None
    if path is not None:
        path.unlink(missing_ok=True)
        rec = Recorder(path, **recorder)
        env = RecordEpisodes(env, rec)
    episode, warm_up = 0, 0
    env.reset(seed=episode)
    for a in actions[:EPISODE]:  # the same first episode every run, untimed
        warm_up += 1
        *_, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            break
    t0, cpu0 = time.perf_counter(), time.process_time()
    episode += 1
    env.reset(seed=episode)
    for a in actions:
        *_, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            episode += 1
            env.reset(seed=episode)
    seconds, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    if rec is not None:
        rec.close()
    return len(actions) / seconds, cpu / len(actions), warm_up + len(actions)


def bench_writer(folder: Path, n: int) -> None:
    frames = synthetic_frames(32)
    print(f"1. writer: {n} synthetic steps per row, {EPISODE}-step episodes, 960x720 mono8")
    rows = [
        ("no frames, zstd", None, {"compression": "zstd"}),
        ("raw, none", frames, {"compression": "none"}),
        ("raw, zstd", frames, {"compression": "zstd"}),
        *[(f"{name}, zstd", frames, {"frames": FORMATS[name]}) for name in ("jpeg", "png")],
        *[(f"{name}, zstd", frames, {"frames": FORMATS[name]}) for name in ("video", "training")],
    ]
    for label, fr, recorder in rows:
        seconds, per_step = write_synthetic(folder / "synthetic.mcap", n, fr, **recorder)
        print(f"  {label:16s} {per_step:10.0f} B/step {n / seconds:8.0f} steps/s")


ENV_ROWS: dict[str, dict] = {
    **{name: {"frames": frames} for name, frames in FORMATS.items()},
    "training-fast": {"frames": TRAINING_FRAMES, "fast": True},
}


def bench_env(folder: Path, n: int, rounds: int, names: list[str]) -> tuple[Path, Path]:
    """The env rows; returns the training and none rows' files (for the projection)."""
    from cathlog.sim.env import BifurcationNavEnv

    env = BifurcationNavEnv()
    actions = np.random.default_rng(0).uniform(-1, 1, (n, 2))
    rows: dict[str, dict | None] = {"bare": None, **{name: ENV_ROWS[name] for name in names}}
    rates: dict[str, list[float]] = {row: [] for row in rows}
    cpus: dict[str, list[float]] = {row: [] for row in rows}
    per_step: dict[str, float] = {}
    print(f"2. env: BifurcationNavEnv(), {n} random steps per run, {rounds} rounds, a frame")
    print("   every state (key frames at episode ends)")
    for r in range(rounds):
        order = list(rows)[r % len(rows) :] + list(rows)[: r % len(rows)]
        for row in order:
            recorder = rows[row]
            path = None if recorder is None else folder / f"env-{row}.mcap"
            rate, cpu, steps = env_run(env, actions, path, **(recorder or {}))
            rates[row].append(rate)
            cpus[row].append(cpu)
            if path is not None:
                per_step[row] = path.stat().st_size / steps
        print(f"  round {r}: " + ", ".join(f"{row} {rates[row][-1]:.0f}" for row in rows))
    bare = statistics.median(rates["bare"])
    bare_cpu = statistics.median(cpus["bare"])
    print(
        f"  {'':16s} {'steps/s':>8s} {'(min-max)':>13s} {'ms/step':>8s} {'ratio':>6s} "
        f"{'paired':>6s} {'CPU ms':>7s} {'ratio':>6s}  B/step"
    )
    for row, values in rates.items():
        median, cpu = statistics.median(values), statistics.median(cpus[row])
        paired = statistics.median(v / b for v, b in zip(values, rates["bare"], strict=True))
        size = f"{per_step[row]:8.0f}" if row in per_step else ""
        print(
            f"  {row:16s} {median:8.1f} ({min(values):5.0f}-{max(values):5.0f}) "
            f"{1e3 / median:8.2f} {median / bare:6.3f} {paired:6.3f} {1e3 * cpu:7.2f} "
            f"{bare_cpu / cpu:6.3f} {size}"
        )
    for row in ("training", "training-fast"):
        if row in rates:
            ratio = statistics.median(rates[row]) / bare
            print(
                f"{row}: ratio {ratio:.3f}, the recorder costs {100 * (1 / ratio - 1):.1f}% of "
                f"a bare step (target <= 10%, ratio >= {TARGET_RATIO:.3f})"
            )
    if {"training", "training-fast"} <= set(rates):
        strict, fast = rates["training"], rates["training-fast"]
        paired = statistics.median(f / s for f, s in zip(fast, strict, strict=True))
        ratio = statistics.median(fast) / statistics.median(strict)
        print(
            f"strict vs fast (training): fast/strict steps/s {ratio:.3f} "
            f"(paired per round {paired:.3f})"
        )
    return folder / "env-training.mcap", folder / "env-none.mcap"


def frame_sizes(path: Path) -> tuple[list[int], list[int], int]:
    """(regular frame sizes, key frame sizes, total bytes of frames) of a recording: key
    frames are those at an episode's end and at a correction's step."""
    from mcap.reader import make_reader

    from cathlog.record import reader

    steps = reader.read_steps(path)
    episodes = reader.read_episodes(path)
    corrections = reader.read_corrections(path)
    keyed = set(episodes.log_time_ns)
    if len(corrections):
        at = steps.set_index(["episode", "step"]).log_time_ns
        keyed |= {at[(e, k)] for e, k in zip(corrections.episode, corrections.step, strict=True)}
    regular, key = [], []
    with open(path, "rb") as f:
        for _, _, message in make_reader(f).iter_messages(topics=[s.TOPIC_IMAGE]):
            (key if message.log_time in keyed else regular).append(len(message.data))
    return regular, key, sum(regular) + sum(key)


def record_demonstrator(path: Path, episodes: int) -> None:
    from cathlog.control.demonstrator import make_demonstrator
    from cathlog.control.rollout import run_episode
    from cathlog.record.wrapper import RecordEpisodes
    from cathlog.sim.env import BifurcationNavEnv

    expert_env, policy = make_demonstrator(BifurcationNavEnv())
    path.unlink(missing_ok=True)
    with Recorder(path, frames=TRAINING_FRAMES, run={s.KEY_RUN_KIND: "train"}) as rec:
        env = RecordEpisodes(expert_env, rec)
        for i in range(episodes):
            run_episode(env, policy, i, i)


def project(training: Path, none: Path, demonstrator: Path) -> None:
    """Section 3: the paper-profile study's size for FrameConfig.TRAINING."""
    from cathlog.record import reader

    regular, key, frame_bytes = frame_sizes(training)
    steps = len(reader.read_steps(training))
    other = none.stat().st_size / steps  # B per step, all but frames (the same episodes)
    # zstd shaves a little off JPEG data (headers, tables): frames as stored
    stored = (training.stat().st_size - none.stat().st_size) / frame_bytes
    d_regular, d_key, d_frames = frame_sizes(demonstrator)
    d_steps = len(reader.read_steps(demonstrator))
    d_episodes = reader.read_episodes(demonstrator)
    corrections = len(reader.read_corrections(demonstrator))
    # what a correction adds beyond a step's: its records, fuzzy iterations, the expert image
    extra = (demonstrator.stat().st_size - stored * d_frames - other * d_steps) / corrections
    r = stored * statistics.mean(regular + d_regular)
    k = stored * statistics.mean(key + d_key)
    per_episode = corrections / len(d_episodes)
    c = STUDY
    episodes = c["configurations"] * c["seeds"] * c["episodes"]
    total_steps = episodes * c["steps_per_episode"]
    corrected = EIL_CONFIGURATIONS * c["seeds"] * (c["episodes"] - EIL_FROM_EPISODE)
    n_corrections = corrected * per_episode
    # a frame per state: one per step and the last state's, a key frame; at a correction
    # the frame is a key frame instead of a regular one
    size = total_steps * (r + other) + episodes * k + n_corrections * (k - r + extra)
    print("3. study projection, FrameConfig.TRAINING (JPEG q40, key frames and expert images q75)")
    print(
        f"  measured: regular frame {r / 1e3:.1f} kB, key frame {k / 1e3:.1f} kB, all else "
        f"{other / 1e3:.2f} kB/step; a correction adds {extra / 1e3:.1f} kB besides its key frame "
        f"({per_episode:.1f} corrections per demonstrator episode of "
        f"{d_episodes.length.mean():.1f} steps)"
    )
    print(
        f"  demonstrator episodes (a correction at every junction): "
        f"{demonstrator.stat().st_size / d_steps / 1e3:.1f} kB/step as recorded"
    )
    print(
        f"  paper profile: {episodes:,} episodes, {total_steps:,} steps, {n_corrections:,.0f} "
        f"corrections: {size / 1e9:.2f} GB = {size / total_steps / 1e3:.1f} kB/step "
        f"(budget {BUDGET_BYTES / 1e9:.0f} GB, {BUDGET_BYTES / total_steps / 1e3:.0f} kB/step)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=600, help="steps per measurement")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved env rounds (>= 3)")
    parser.add_argument("--demo-episodes", type=int, default=20, help="demonstrator episodes")
    parser.add_argument("--out", default=None, help="folder for the files (default: a temp dir)")
    parser.add_argument("--sections", default="writer,env,study", help="which sections to run")
    parser.add_argument("--rows", default=",".join(ENV_ROWS), help="env rows beside bare")
    args = parser.parse_args()
    if args.rounds < 3:
        parser.error(f"--rounds {args.rounds}: at least 3, for a median and a spread")
    sections = set(args.sections.split(","))
    names = [r for r in args.rows.split(",") if r]
    if unknown := sections - {"writer", "env", "study"} or set(names) - set(ENV_ROWS):
        parser.error(f"unknown sections or rows: {sorted(unknown)}")
    if "study" in sections:  # the projection reads the training and none rows' files
        sections.add("env")
        names += [r for r in ("training", "none") if r not in names]
    folder = Path(args.out or tempfile.mkdtemp(prefix="bench-record-", dir="."))
    folder.mkdir(parents=True, exist_ok=True)
    print(f"files in {folder}")
    if "writer" in sections:
        bench_writer(folder, args.steps)
    if "env" in sections:
        training, none = bench_env(folder, args.steps, args.rounds, names)
    if "study" in sections:
        demonstrator = folder / "demonstrator.mcap"
        record_demonstrator(demonstrator, args.demo_episodes)
        project(training, none, demonstrator)
    for p in folder.glob("*.mcap"):
        p.unlink()
    if args.out is None:
        folder.rmdir()


if __name__ == "__main__":
    main()
