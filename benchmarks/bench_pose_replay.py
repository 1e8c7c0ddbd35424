"""Perception on a training run's own frames, this checkout beside a reference, same run.

::

    git clone -q /work/main /tmp/speed-ref
    .venv/bin/python benchmarks/bench_pose_replay.py --reference /tmp/speed-ref [--calls 400]

First the ``estimate_pose`` calls of a short ``cathlog train --algo sac`` run (seed 1000, no
frames recorded) are captured with this checkout: each frame and its arguments (the tracker's
ROI around the last tip, the entry point, the bend length), the first ``--calls`` of the run.
Then each tree, in a subprocess of its own (``PYTHONPATH`` set to it) and in interleaved
rounds, replays them: CPU time per call (``time.process_time``, the minimum over its
repeats; with a reference, the ratio of each round's two replays, run back to back, and its
median: steadier on a loaded machine than the ratio of the minima) and a digest of every
estimate (all fields of each ``PoseEstimate``), also of whole-frame searches of every fourth
frame. Equal digests: the same poses, to the bit.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve()
CURRENT = HERE.parents[1]


def capture(out: Path, calls: int, episodes: int) -> None:
    import cathlog.cli
    import cathlog.control.pose_source
    import cathlog.train.run  # every module that calls estimate_pose, imported
    import cathlog.vision.pose as pose

    captured = []
    original = pose.estimate_pose

    def record(frame, **kwargs):
        if len(captured) < calls:
            captured.append((frame.copy(), kwargs))
        return original(frame, **kwargs)

    for module in list(sys.modules.values()):
        if getattr(module, "__name__", "").startswith("cathlog") and (
            getattr(module, "estimate_pose", None) is original
        ):
            module.estimate_pose = record
    with tempfile.TemporaryDirectory() as run:
        argv = ["train", "--algo", "sac", "--episodes", str(episodes), "--seed", "1000"]
        cathlog.cli.main([*argv, "--out", run, "--overwrite", "--quiet", "--frames", "none"])
    out.write_bytes(pickle.dumps(captured, protocol=pickle.HIGHEST_PROTOCOL))


def replay(path: Path, repeats: int) -> dict:
    import dataclasses
    import hashlib
    import time

    import numpy as np

    import cathlog.vision.pose as pose

    calls = pickle.loads(path.read_bytes())
    whole = [(f, {k: v for k, v in kw.items() if k != "last_tip_px"}) for f, kw in calls[::4]]
    digest = hashlib.sha256()
    for frame, kwargs in calls + whole:
        estimate = pose.estimate_pose(frame, **kwargs)
        for f in dataclasses.fields(estimate):
            value = getattr(estimate, f.name)
            data = value.tobytes() if isinstance(value, np.ndarray) else repr(value).encode()
            digest.update(f.name.encode() + data)
    times = []
    for _ in range(repeats):
        start = time.process_time()
        for frame, kwargs in calls:
            pose.estimate_pose(frame, **kwargs)
        times.append((time.process_time() - start) / len(calls))
    return {
        "tree": str(Path(pose.__file__).resolve().parents[2]),
        "ms": 1e3 * min(times),
        "digest": digest.hexdigest()[:16],
        "roi_calls": sum(kw.get("last_tip_px") is not None for _f, kw in calls),
        "calls": len(calls),
    }


def _load() -> str:
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--reference", default="", help="a checkout to time beside this one")
    p.add_argument("--calls", type=int, default=400)
    p.add_argument("--episodes", type=int, default=25, help="of the captured run")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--repeats", type=int, default=3, help="replays per round (min taken)")
    p.add_argument("--capture", default="", help=argparse.SUPPRESS)
    p.add_argument("--replay", default="", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.capture:
        capture(Path(args.capture), args.calls, args.episodes)
        return 0
    if args.replay:
        print(json.dumps(replay(Path(args.replay), args.repeats)))
        return 0
    work = Path(tempfile.mkdtemp(prefix="bench-pose-replay-"))
    frames = work / "calls.pkl"
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}
    run = [sys.executable, str(HERE)]
    subprocess.run(
        [
            *run,
            "--capture",
            str(frames),
            "--calls",
            str(args.calls),
            "--episodes",
            str(args.episodes),
        ],
        env={**env, "PYTHONPATH": str(CURRENT)},
        check=True,
        stdout=subprocess.DEVNULL,
    )
    trees = {"current": CURRENT}
    if args.reference:
        trees["reference"] = Path(args.reference).resolve()
    print(f"{_load()}")
    results: dict[str, list[dict]] = {name: [] for name in trees}
    for r in range(args.rounds):
        for name in list(trees) if r % 2 == 0 else list(trees)[::-1]:
            out = subprocess.run(
                [*run, "--replay", str(frames), "--repeats", str(args.repeats)],
                env={**env, "PYTHONPATH": str(trees[name])},
                check=True,
                capture_output=True,
                text=True,
            )
            res = json.loads(out.stdout.strip().splitlines()[-1])
            if Path(res["tree"]) != trees[name]:
                raise SystemExit(
                    f"the replay imported cathlog from {res['tree']}, not {trees[name]}"
                )
            results[name].append(res)
            print(f"  round {r} {name}: {res['ms']:.3f} ms CPU a call, digest {res['digest']}")
    first = results["current"][0]
    print(f"{first['calls']} calls ({first['roi_calls']} in an ROI around the last tip)")
    best = {name: min(x["ms"] for x in rs) for name, rs in results.items()}
    line = f"estimate_pose, ms CPU a call (min of rounds): current {best['current']:.3f}"
    if "reference" in best:
        ratio = best["reference"] / best["current"]
        line += f", reference {best['reference']:.3f}, reference / current {ratio:.2f}"
        # each round's two replays ran back to back: their ratio is steadier than the minima
        pairs = [
            ref["ms"] / cur["ms"]
            for cur, ref in zip(results["current"], results["reference"], strict=True)
        ]
        line += f"; per round {', '.join(f'{x:.2f}' for x in pairs)}"
        line += f" (median {statistics.median(pairs):.2f})"
    print(line)
    digests = {name: {x["digest"] for x in rs} for name, rs in results.items()}
    same = len(set().union(*digests.values())) == 1
    print(f"digests {digests}: {'the same poses' if same else 'THE POSES DIFFER'}; {_load()}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
