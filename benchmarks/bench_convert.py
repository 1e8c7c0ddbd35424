"""Conversion speed, size and memory: `cathlog convert` against LeRobot's own writer loop.

Throughput: a real expert recording (`cathlog record --policy expert`, 960x720 frames) is
converted with ``--images video`` and ``--images image``; beside each, in the same round, a
bare LeRobot loop (``LeRobotDataset.create``, ``add_frame``, ``save_episode``,
``finalize``) writes the same frames with the same features from memory, already decoded
and converted. The ratio (cathlog fps / bare fps) is cathlog's overhead on top of LeRobot:
reading the MCAP, pairing frames with steps, building the frames (target >= 0.8). Rounds
interleave the four runs (after an untimed warm-up, alternating which side goes first);
medians are printed.

Size: dataset bytes per step beside the MCAP's.

Memory (``--rss``): synthetic recordings of 1,000 and 10,000 steps (episodes of 20 steps;
frames cycled from the real recording, resized, with fresh sensor noise per frame) are
converted in a child process each, which prints its peak RSS (``ru_maxrss``), beside the
peak of a child that only imports LeRobot.

    python benchmarks/bench_convert.py --episodes 8 --rounds 3
    python benchmarks/bench_convert.py --rss --rss-steps 1000 10000 --rss-size 240x180
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("HF_HUB_OFFLINE", "1")


def _record(out: Path, episodes: int) -> Path:
    from cathlog.record.session import RecordConfig, run

    return Path(
        run(RecordConfig(policy="expert", episodes=episodes, out=str(out), frames="raw"), False)[
            "path"
        ]
    )


def _size(path: Path) -> int:
    return sum(p.stat().st_size for p in Path(path).rglob("*") if p.is_file())


def _frames_in_memory(rec: Path, images: str):
    """The frame dicts cathlog would add, built before timing (episode by episode)."""
    from cathlog.datasets import features as F
    from cathlog.datasets.recordings import EpisodeFrames, first_frame, iter_episodes, open_source

    src = open_source(rec)
    shape = F.image_shape(first_frame(src).shape)
    feats = F.build_features(src.names, shape, images)
    frames = EpisodeFrames(rec)
    episodes = []
    for ep in iter_episodes(src):
        keep = list(range(len(ep.steps)))
        rows = F.step_frames(ep, keep, src.names, "task")
        for k, (image, age) in enumerate(frames.steps(ep.index, len(ep.steps), rec)):
            rows[k]["observation.images.camera"] = F.to_rgb(image, shape)
            rows[k]["complementary_info.frame_age"] = np.array([age], dtype=np.int64)
        episodes.append([rows[k] for k in keep])
    frames.close()
    return feats, episodes


def _bare(root: Path, feats, episodes, images: str) -> float:
    """LeRobot alone: create, add_frame, save_episode, finalize (same options as cathlog)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    start = time.perf_counter()
    video = images == "video"
    ds = LeRobotDataset.create(
        "local/bare",
        fps=1,
        features=feats,
        root=root,
        use_videos=video,
        streaming_encoding=video,
        video_backend="pyav",
    )
    for rows in episodes:
        for row in rows:
            ds.add_frame(dict(row))  # add_frame pops "task": hand it a copy
        ds.save_episode()
    ds.finalize()
    return time.perf_counter() - start


def _cathlog(rec: Path, out: Path, images: str) -> float:
    from cathlog.datasets import ConvertConfig, convert

    start = time.perf_counter()
    convert(ConvertConfig((str(rec),), str(out), images=images, progress=False))
    return time.perf_counter() - start


def throughput(episodes: int, rounds: int) -> None:
    import torch

    torch.set_num_threads(1)
    import lerobot.datasets.lerobot_dataset  # noqa: F401  (imported once, outside the timing)

    work = Path(tempfile.mkdtemp(prefix="bench-convert-"))
    try:
        rec = _record(work / "rec", episodes)
        from cathlog.record import reader

        steps = len(reader.read_steps(rec))
        mcap_bytes = rec.stat().st_size
        prepared = {m: _frames_in_memory(rec, m) for m in ("video", "image")}
        times: dict[str, list[float]] = {
            k: [] for k in ("video", "bare video", "image", "bare image")
        }
        sizes: dict[str, int] = {}
        # warm-up (untimed), so that neither side pays the first encoder's and codecs' setup
        warm = _record(work / "warm", 1)
        for mode in ("video", "image"):
            _cathlog(warm, work / f"warm-{mode}", mode)
            feats, eps = _frames_in_memory(warm, mode)
            _bare(work / f"warm-bare-{mode}", feats, eps, mode)
        for r in range(rounds):
            for mode in ("video", "image"):
                out, bare = work / f"{mode}-{r}", work / f"bare-{mode}-{r}"
                feats, eps = prepared[mode]
                if r % 2:  # alternate which side goes first
                    times[f"bare {mode}"].append(_bare(bare, feats, eps, mode))
                times[mode].append(_cathlog(rec, out, mode))
                if not r % 2:
                    times[f"bare {mode}"].append(_bare(bare, feats, eps, mode))
                sizes[mode] = _size(out)
                shutil.rmtree(out)
                shutil.rmtree(bare)
        print(
            f"{steps} steps ({episodes} expert episodes, 960x720 frames), {rounds} rounds, "
            f"load {os.getloadavg()[0]:.2f}"
        )
        for mode in ("video", "image"):
            ours = statistics.median(times[mode])
            bare = statistics.median(times[f"bare {mode}"])
            ratios = [b / o for o, b in zip(times[mode], times[f"bare {mode}"], strict=True)]
            print(
                f"  --images {mode}: cathlog {steps / ours:6.1f} frames/s, bare LeRobot "
                f"{steps / bare:6.1f} frames/s, ratio {statistics.median(ratios):.3f} "
                f"(rounds {', '.join(f'{x:.3f}' for x in ratios)})"
            )
        print(
            f"  bytes per step: MCAP {mcap_bytes / steps / 1e3:.1f} kB, "
            + ", ".join(
                f"{m} {sizes[m] / steps / 1e3:.1f} kB ({sizes[m] / mcap_bytes:.1%})" for m in sizes
            )
        )
    finally:
        shutil.rmtree(work, ignore_errors=True)


# --- memory ------------------------------------------------------------------------------
def synthetic(path: Path, steps: int, size: tuple[int, int], sources: list[np.ndarray]) -> None:
    """A recording of ``steps`` steps in 20-step episodes, a correction every 5th step."""
    import cv2

    from cathlog.constants import OBS_NAMES, SOURCE_FUZZY, SOURCE_POLICY
    from cathlog.record import schema as s
    from cathlog.record.writer import Recorder

    rng = np.random.default_rng(0)
    frames = [cv2.resize(f, size, interpolation=cv2.INTER_AREA) for f in sources]
    length = 20
    with Recorder(path, seed=0, compression="none", run={"policy": "expert"}) as rec:
        for e in range(steps // length):
            for k in range(length + 1):
                noise = rng.normal(0, 5, frames[0].shape)
                image = np.clip(frames[(e + k) % len(frames)] + noise, 0, 255).astype(np.uint8)
                rec.write_frame(k * 6.0, image)
                if k == length:
                    break
                fix = k % 5 == 2
                if fix:
                    rec.write_correction(
                        s.ExpertCorrection(
                            e,
                            k,
                            k * 6.0,
                            "j",
                            s.Pose2(),
                            s.Pose2(),
                            s.Pose2(),
                            1,
                            2,
                            0.1,
                            1.0,
                            7,
                            True,
                        )
                    )
                rec.write_step(
                    s.Step(
                        episode=e,
                        step=k,
                        sim_time_s=k * 6.0,
                        observation=tuple(rng.random(len(OBS_NAMES)).tolist()),
                        action=(0.5, 0.1),
                        policy_action=(1.0, 0.0),
                        reward=1.0,
                        terminated=k == length - 1,
                        source=SOURCE_FUZZY if fix else SOURCE_POLICY,
                        is_intervention=fix,
                    )
                )
            rec.end_episode(
                s.EpisodeSummary(
                    e, length, 20.0, True, length * 6.0, final_observation=(0.0,) * len(OBS_NAMES)
                )
            )


def _child(args: argparse.Namespace) -> None:
    import torch

    torch.set_num_threads(1)
    if args.child == "import":
        import lerobot.datasets.lerobot_dataset  # noqa: F401
    else:
        rec, out, images = args.child.split(",")
        _cathlog(Path(rec), Path(out), images)
    print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)  # MiB (Linux: KiB)


def _run_child(spec: str) -> tuple[float, float]:
    start = time.perf_counter()
    out = subprocess.run(
        [sys.executable, __file__, "--child", spec],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "PYTHONPATH": os.getcwd()},
    )
    return float(out.stdout.strip().splitlines()[-1]), time.perf_counter() - start


def rss(step_counts: list[int], size: tuple[int, int], images: str, episodes: int) -> None:
    from cathlog.record import reader

    work = Path(tempfile.mkdtemp(prefix="bench-rss-"))
    try:
        real = _record(work / "real", episodes)
        sources = [f.image for f in reader.iter_frames(real)]
        base, _ = _run_child("import")
        print(
            f"peak RSS, --images {images}, frames {size[0]}x{size[1]}; importing LeRobot alone: "
            f"{base:.0f} MiB; load {os.getloadavg()[0]:.2f}"
        )
        for n in step_counts:
            rec = work / f"syn-{n}.mcap"
            synthetic(rec, n, size, sources)
            peak, wall = _run_child(f"{rec},{work / f'ds-{n}'},{images}")
            print(
                f"  {n:6d} steps (MCAP {rec.stat().st_size / 1e6:7.1f} MB): peak RSS "
                f"{peak:6.0f} MiB, dataset {_size(work / f'ds-{n}') / 1e6:6.1f} MB, "
                f"{wall:5.1f} s"
            )
            rec.unlink()
            shutil.rmtree(work / f"ds-{n}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--episodes", type=int, default=8, help="expert episodes to record")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--rss", action="store_true", help="measure peak RSS instead")
    p.add_argument("--rss-steps", type=int, nargs="+", default=[1000, 10000])
    p.add_argument("--rss-size", default="240x180", help="frame size WxH of the synthetic runs")
    p.add_argument("--rss-images", default="video", choices=("video", "image", "none"))
    p.add_argument("--child", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        _child(args)
    elif args.rss:
        w, h = (int(v) for v in args.rss_size.split("x"))
        rss(args.rss_steps, (w, h), args.rss_images, 2)
    else:
        throughput(args.episodes, args.rounds)


if __name__ == "__main__":
    main()
