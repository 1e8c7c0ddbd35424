"""Replay: identical episodes, speed per mode against the recording's own rate, tolerances.

    .venv/bin/python benchmarks/bench_replay.py [--part identity|speed|tolerance ...]
        [--episodes 100] [--speed-episodes 10] [--rounds 3] [--perturbed 20] [--out DIR]

* ``identity``: records ``--episodes`` episodes of the expert demonstrator and of the
  heuristic (renal, image observations, a frame every state: ``cathlog record`` defaults,
  seed 0) and replays each file with ``cathlog replay --mode actions`` (bit for bit): how
  many episodes are identical.
* ``speed``: each round records ``--speed-episodes`` episodes per policy afresh, timing
  ``cathlog record`` end to end (the recording's own step rate: env, policy, expert
  corrections, recorder), then times each ``cathlog replay`` mode on that file end to end
  (actions and perception on both, correction on the expert's), in an order rotated each
  round: recorded steps per second of wall time, median over the rounds, and its ratio to
  the recording's median. The replays also copy their inputs (perception copies every frame).
* ``tolerance``: what another platform could change, applied to a bit-for-bit replay of
  ``--perturbed`` episodes per policy: ``ulp``, every robot move's translation and rotation
  one unit in the last place larger (another libm or compiler rounding the kinematics; a zero
  move stays zero); ``pixel``, 1 % of every rendered frame's pixels one gray level off
  (another OpenCV SIMD path rounding the blur or the noise). For each: the largest
  |difference| per field group over the episodes that differ by numbers only, and the
  episodes where a flag, a name or a length changed, which no tolerance covers.

Files go to DIR (default: a temporary folder, removed at the end). Wall times are noisy on a
shared machine: the speed rounds interleave the rows, and the ratios are of medians.
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from cathlog.record.session import RecordConfig
from cathlog.record.session import run as record
from cathlog.replay import actions, load
from cathlog.replay.flow import ReplayConfig
from cathlog.replay.flow import run as replay

ULP = 2.0**-52  # one unit in the last place of a float64 in [1, 2)
POLICIES = ("expert", "heuristic")
MODES = ("actions", "perception", "correction")


def timed_record(out: Path, policy: str, episodes: int) -> tuple[Path, int, float]:
    """(recording, steps, seconds) of ``cathlog record`` end to end."""
    from cathlog.record import reader

    t0 = time.perf_counter()
    path = Path(
        record(RecordConfig(policy=policy, episodes=episodes, out=str(out), frames="raw"), False)[
            "path"
        ]
    )
    seconds = time.perf_counter() - t0
    return path, len(reader.read_steps(path)), seconds


def timed_replay(path: Path, mode: str, out: Path) -> tuple[int, dict, float]:
    """(exit status, numbers, seconds) of ``cathlog replay`` end to end."""
    t0 = time.perf_counter()
    status, numbers = replay(ReplayConfig(str(path), mode=mode, out=str(out)), False, echo=False)
    return status, numbers, time.perf_counter() - t0


def ulp_hook(env):
    move = env.move

    def moved(translation, rotation, overhead_s=None):
        # one ulp up, zero kept: a zero move draws no slip, on any platform
        return move(translation * (1 + ULP), rotation * (1 + ULP), overhead_s)

    env.move = moved


def pixel_hook(env):
    rng = np.random.default_rng(12345)  # its own stream: the env's draws stay as recorded
    render = env.camera.render

    def rendered(sim, stream):
        frame = render(sim, stream)
        image = frame.image.astype(np.int16)
        hit = rng.random(image.shape) < 0.01
        image[hit] += rng.choice(np.array([-1, 1], np.int16), int(hit.sum()))
        return dataclasses.replace(frame, image=np.clip(image, 0, 255).astype(np.uint8))

    env.camera.render = rendered


def perturbed(path: Path, episodes: int, hook) -> tuple[dict[str, float], list[str], int]:
    """(largest |diff| per field group over the episodes without a discrete difference, the
    first discrete difference of each episode that has one, episodes)."""
    source = load.open_source(path)
    chosen = load.select_episodes(source)[:episodes]
    results = actions.replay_actions(source, chosen, env_hook=hook)
    largest: dict[str, float] = {}
    discrete = []
    for r in results:
        if r.tally.discrete:
            fields = sorted({d.field for d in r.tally.discrete})
            first = r.tally.discrete[0].step
            discrete.append(f"episode {r.episode} from step {first}: {', '.join(fields)}")
            continue
        for k, v in r.tally.largest.items():
            largest[k] = max(largest.get(k, 0.0), v)
    return largest, discrete, len(results)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--part", choices=("identity", "speed", "tolerance"), action="append", help="(all)"
    )
    parser.add_argument("--episodes", type=int, default=100, help="identity: per recording")
    parser.add_argument("--speed-episodes", type=int, default=10, help="speed: per round")
    parser.add_argument("--rounds", type=int, default=3, help="speed: interleaved rounds")
    parser.add_argument("--perturbed", type=int, default=20, help="tolerance: per recording")
    parser.add_argument("--out", default="", help="folder for the files (default: temporary)")
    args = parser.parse_args()
    parts = args.part or ["identity", "speed", "tolerance"]
    root = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench-replay-"))
    try:
        if "identity" in parts:
            identity(root / "identity", args.episodes)
        if "speed" in parts:
            speed(root / "speed", args.speed_episodes, args.rounds)
        if "tolerance" in parts:
            tolerance(root / "tolerance", args.perturbed)
    finally:
        if not args.out:
            shutil.rmtree(root, ignore_errors=True)


def identity(root: Path, episodes: int) -> None:
    print(f"identity: {episodes} episodes per policy, renal, image observations, seed 0")
    for policy in POLICIES:
        path, steps, _ = timed_record(root / f"rec-{policy}", policy, episodes)
        status, n, _ = timed_replay(path, "actions", root / f"replay-{policy}")
        print(
            f"   {policy:9s}: {n['identical']}/{n['episodes']} identical "
            f"({n['differ']} differ, {steps} steps; exit status {status})"
        )
        shutil.rmtree(root / f"rec-{policy}", ignore_errors=True)


def speed(root: Path, episodes: int, rounds: int) -> None:
    """Each round records ``episodes`` episodes per policy afresh and replays the file in
    every mode, in an order rotated each round; medians over the rounds."""
    print(
        f"speed: {episodes} episodes per policy and round, {rounds} rounds; recorded steps per "
        "second of wall time, end to end (median, min-max), ratio of medians to the recording"
    )
    rates: dict[tuple[str, str], list[float]] = {}
    for k in range(rounds):
        for policy in POLICIES:
            path, steps, seconds = timed_record(root / f"rec-{policy}-{k}", policy, episodes)
            rates.setdefault((policy, "(record)"), []).append(steps / seconds)
            modes = [m for m in MODES if m != "correction" or policy == "expert"]
            for mode in modes[k % len(modes) :] + modes[: k % len(modes)]:
                out = root / f"replay-{policy}-{mode}-{k}"
                wall = timed_replay(path, mode, out)[2]
                rates.setdefault((policy, mode), []).append(steps / wall)
                shutil.rmtree(out, ignore_errors=True)
            shutil.rmtree(root / f"rec-{policy}-{k}", ignore_errors=True)
    print(f"   {'recording':10s} {'mode':11s} {'steps/s':>8s} {'min-max':>13s} {'ratio':>6s}")
    for (policy, mode), values in rates.items():
        median = statistics.median(values)
        base = statistics.median(rates[(policy, "(record)")])
        spread = f"{min(values):.1f}-{max(values):.1f}"
        print(f"   {policy:10s} {mode:11s} {median:8.1f} {spread:>13s} {median / base:6.2f}")


def tolerance(root: Path, episodes: int) -> None:
    print(f"tolerance: perturbed replays of {episodes} episodes per policy")
    paths = {p: timed_record(root / f"rec-{p}", p, episodes)[0] for p in POLICIES}
    for name, hook in (("ulp", ulp_hook), ("pixel", pixel_hook)):
        for policy, path in paths.items():
            largest, discrete, n = perturbed(path, episodes, hook)
            groups = ", ".join(f"{k} {v:.2g}" for k, v in sorted(largest.items())) or "none"
            print(
                f"   {name:5s} {policy:9s}: {n - len(discrete)}/{n} episodes differ by numbers "
                f"only, largest |diff| {groups}"
            )
            for line in discrete:
                print(f"         flag or name changed: {line}")


if __name__ == "__main__":
    main()
