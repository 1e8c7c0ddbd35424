"""Recorder cost: bytes per step, write throughput, and env steps/s with and without it.

    .venv/bin/python benchmarks/bench_record.py [--steps N] [--rounds R] [--out DIR]

Synthetic rows write 20-step episodes of 960x720 mono8 frames like the env's camera (a flat
gray with sensor noise of std 5 gray levels: the noise makes frames nearly incompressible)
and a /step record each, timed from the first step after two warm-up episodes (the writer
process is up) until ``close()`` returns: the throughput of the writer process.

The env rows run the default env (``BifurcationNavEnv()``: image observations, a 960x720
frame rendered and perceived every step) with the same random actions and episode seeds,
bare and recorded through ``RecordEpisodes`` with a frame every step, every 2nd step and
none (compression "none" with frames, "zstd" without, as ``cathlog record`` chooses). Every
round runs each row once, in an order rotated each round, after one untimed episode; the
table gives the median steps/s over the rounds, their spread (min-max) and the ratio of the
recorded median to the bare one. The target: the recorder costs at most 10% of a step
(ratio >= 1/1.1 = 0.91). Files go to DIR (default: a temporary folder in the current one).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from cathlog.record import schema as s
from cathlog.record.writer import Recorder

SHAPE = (720, 960)
EPISODE = 20  # steps per synthetic episode (the env's max_steps)
TARGET_RATIO = 1 / 1.1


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


def write_synthetic(path: Path, steps: int, frames: list[np.ndarray] | None, compression: str):
    """``steps`` steps in 20-step episodes after two 1-step warm-up episodes (when the second
    ends, the writer process is up and has written the first); (seconds, bytes/step)."""
    path.unlink(missing_ok=True)
    rec = Recorder(path, compression=compression)
    for episode in range(2):
        write_episode(rec, episode, 1, frames)
    t0 = time.perf_counter()
    for episode in range(2, 2 + steps // EPISODE):
        write_episode(rec, episode, EPISODE, frames)
    rec.close()
    seconds = time.perf_counter() - t0
    return seconds, path.stat().st_size / (2 + steps // EPISODE * EPISODE)


def env_run(env, actions: np.ndarray, path: Path | None, frame_every: int) -> tuple[float, int]:
    """(steps/s, steps taken) of ``actions`` after an untimed episode, recorded to ``path``
    (with a frame every ``frame_every`` steps) unless it is None."""
    from cathlog.record.wrapper import RecordEpisodes

    rec = None
    if path is not None:
        path.unlink(missing_ok=True)
        rec = Recorder(path, compression="none" if frame_every else "zstd")
        env = RecordEpisodes(env, rec, frame_every=frame_every)
    episode, warm_up = 0, 0
    env.reset(seed=episode)
    for a in actions[:EPISODE]:  # the same first episode every run, untimed
        warm_up += 1
        *_, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            break
    t0 = time.perf_counter()
    episode += 1
    env.reset(seed=episode)
    for a in actions:
        *_, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            episode += 1
            env.reset(seed=episode)
    seconds = time.perf_counter() - t0
    if rec is not None:
        rec.close()
    return len(actions) / seconds, warm_up + len(actions)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=600, help="steps per measurement")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved env rounds (>= 3)")
    parser.add_argument("--out", default=None, help="folder for the files (default: a temp dir)")
    args = parser.parse_args()
    if args.rounds < 3:
        parser.error(f"--rounds {args.rounds}: at least 3, for a median and a spread")
    folder = Path(args.out or tempfile.mkdtemp(prefix="bench-record-", dir="."))
    folder.mkdir(parents=True, exist_ok=True)
    n = args.steps

    frames = synthetic_frames(32)
    print(f"synthetic steps: {n} per row, {EPISODE}-step episodes, 960x720 mono8, in {folder}")
    for label, fr, comp in (
        ("no frames, zstd", None, "zstd"),
        ("no frames, none", None, "none"),
        ("frames, none", frames, "none"),
        ("frames, zstd", frames, "zstd"),
    ):
        seconds, per_step = write_synthetic(folder / "synthetic.mcap", n, fr, comp)
        print(
            f"  {label:16s} {per_step:10.0f} B/step {per_step * n / seconds / 1e6:8.1f} MB/s "
            f"{n / seconds:8.0f} steps/s"
        )

    from cathlog.sim.env import BifurcationNavEnv

    env = BifurcationNavEnv()
    actions = np.random.default_rng(0).uniform(-1, 1, (n, 2))
    rows = {"bare": None, "frames every step": 1, "frames every 2nd": 2, "no frames": 0}
    rates: dict[str, list[float]] = {row: [] for row in rows}
    per_step: dict[str, float] = {}
    print(f"env: BifurcationNavEnv(), {n} random steps per run, {args.rounds} rounds")
    for r in range(args.rounds):
        order = list(rows)[r % len(rows) :] + list(rows)[: r % len(rows)]
        for row in order:
            path = None if rows[row] is None else folder / "env.mcap"
            rate, steps = env_run(env, actions, path, rows[row] or 0)
            rates[row].append(rate)
            if path is not None:
                per_step[row] = path.stat().st_size / steps
        print(f"  round {r}: " + ", ".join(f"{row} {rates[row][-1]:.0f}" for row in rows))
    bare = statistics.median(rates["bare"])
    print(f"  {'':18s} {'steps/s':>8s} {'(min-max)':>13s} {'ms/step':>8s} {'ratio':>6s}  B/step")
    for row, values in rates.items():
        median = statistics.median(values)
        size = f"{per_step[row]:8.0f}" if row in per_step else ""
        print(
            f"  {row:18s} {median:8.1f} ({min(values):5.0f}-{max(values):5.0f}) "
            f"{1e3 / median:8.2f} {median / bare:6.3f} {size}"
        )
    ratio = statistics.median(rates["frames every step"]) / bare
    print(
        f"frames every step: ratio {ratio:.3f}, the recorder costs {100 * (1 / ratio - 1):.1f}% "
        f"of a bare step (target <= 10%, ratio >= {TARGET_RATIO:.3f})"
    )
    for p in folder.glob("*.mcap"):
        p.unlink()
    if args.out is None:
        folder.rmdir()


if __name__ == "__main__":
    main()
