"""Recorder cost: bytes per step, write throughput, and env steps/s with and without it.

    .venv/bin/python benchmarks/bench_record.py [--steps N] [--out DIR]

Synthetic frames are 960x720 mono8 like the env's camera: a flat gray with sensor noise of
std 5 gray levels (the noise is what makes frames nearly incompressible). The env comparison
runs random actions in the default phantom, rendering a frame every step in every row (the
bare row too; with frame_every N the recorded run renders only the states it keeps), and
writes to DIR (default: a temporary folder in the current one).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from cathlog.record import schema as s
from cathlog.record.writer import Recorder

SHAPE = (720, 960)


def synthetic_frames(n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    base = np.full(SHAPE, 150.0)
    return [np.clip(base + rng.normal(0, 5, SHAPE), 0, 255).astype(np.uint8) for _ in range(n)]


def step(episode: int, k: int) -> s.Step:
    obs = tuple(np.linspace(-1, 1, 12) * (k + 1) / 20)
    terms = {"progress": 1.0, "rotation": -0.1, "alignment": -0.05, "success": 0.0, "failure": 0.0}
    return s.Step(episode, k, 0.5 * k, obs, (1.0, 0.0), (1.0, 0.0), 0.85, terms)


def write_synthetic(path: Path, steps: int, frames: list[np.ndarray] | None, compression: str):
    """Write ``steps`` steps in 20-step episodes; returns (seconds, bytes)."""
    t0 = time.perf_counter()
    with Recorder(path, overwrite=True, compression=compression) as rec:
        for k in range(steps):
            episode, i = divmod(k, 20)
            if frames is not None:
                rec.write_frame(0.5 * i, frames[k % len(frames)])
            rec.write_step(step(episode, i))
            if i == 19:
                rec.end_episode(s.EpisodeSummary(episode, 20, 17.0, True, 10.0))
    return time.perf_counter() - t0, path.stat().st_size


def env_steps_per_s(steps: int, recorder: Recorder | None, frame_every: int = 1) -> float:
    from cathlog.record.wrapper import RecordEpisodes
    from cathlog.sim.env import BifurcationNavEnv

    env = BifurcationNavEnv()
    if recorder is None:
        render = env.frame  # the same rendering work as the recorder's frames
    else:
        env = RecordEpisodes(env, recorder, frame_every=frame_every)
        render = None
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    episode = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 2))
        if render is not None:
            render()
        if terminated or truncated:
            episode += 1
            env.reset(seed=episode)
            if render is not None:
                render()
    return steps / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=600, help="steps per measurement")
    parser.add_argument("--out", default=None, help="folder for the files (default: a temp dir)")
    args = parser.parse_args()
    folder = Path(args.out or tempfile.mkdtemp(prefix="bench-record-", dir="."))
    folder.mkdir(parents=True, exist_ok=True)
    frames = synthetic_frames(32)
    n = args.steps

    print(f"synthetic steps, {n} per row, 20-step episodes, files in {folder}")
    for label, fr, comp in (
        ("no frames, zstd", None, "zstd"),
        ("no frames, none", None, "none"),
        ("frames, none", frames, "none"),
        ("frames, zstd", frames, "zstd"),
    ):
        seconds, size = write_synthetic(folder / "synthetic.mcap", n, fr, comp)
        print(
            f"  {label:16s} {size / n:10.0f} B/step {size / seconds / 1e6:8.1f} MB/s "
            f"{n / seconds:8.0f} steps/s"
        )

    bare = env_steps_per_s(n, None)
    print(f"env, rendering every step: {bare:.0f} steps/s bare ({1e3 / bare:.2f} ms/step)")
    path = folder / "env.mcap"
    for frame_every, compression in ((1, "none"), (2, "none"), (5, "none"), (0, "zstd")):
        with Recorder(path, overwrite=True, compression=compression) as rec:
            recorded = env_steps_per_s(n, rec, frame_every)
        print(
            f"  recorded, frame every {frame_every} ({compression:4s}): {recorded:5.0f} steps/s, "
            f"ratio {recorded / bare:.2f}, {path.stat().st_size / n:8.0f} B/step"
        )
    for p in folder.glob("*.mcap"):
        p.unlink()
    if args.out is None:
        folder.rmdir()


if __name__ == "__main__":
    main()
