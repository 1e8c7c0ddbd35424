"""Tuning runs of one learner variant: train a configuration on several seeds (two at a time
on the 2 cores), then run each final policy alone; the figures come from
``bench_learner.py table OUT`` (issue 19's ablation table, docs/learning.md).

    python benchmarks/tune_learner.py --algo sac-hil --seeds 1009-1014 --out DIR \\
        [--set hil_practice=0.3 ...] [--episodes 300] [--phantom renal] [--eval-episodes 30]

Each run is ``cathlog train --frames none --frame-every 0 --checkpoint-every 0`` into
``DIR/ALGO/seedN`` (its log beside it, ``seedN.log``), then ``cathlog eval`` of the final
policy on ``--eval-phantom`` (default the training phantom), niced so that other work on
the machine keeps its share. Use tuning seeds (>= 1000), never the study's 0-9.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path


def seeds_of(text: str) -> list[int]:
    """``1009-1014`` or ``1000,1003``."""
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out.extend(range(int(lo), int(hi or lo) + 1))
    return out


def commands(args: argparse.Namespace, seed: int) -> tuple[Path, list[list[str]]]:
    cathlog = [shutil.which("cathlog") or str(Path(sys.executable).with_name("cathlog"))]
    out = args.out / args.algo / f"seed{seed}"
    train = [
        *cathlog, "train", "--algo", args.algo, "--seed", str(seed),
        "--episodes", str(args.episodes), "--phantom", args.phantom,
        "--frames", "none", "--frame-every", "0", "--checkpoint-every", "0",
        "--out", str(out), "--overwrite", "--quiet",
    ]  # fmt: skip
    if args.expert_data:
        train += ["--expert-data", str(args.expert_data)]
    for kv in args.set:
        train += ["--set", kv]
    evaluate = [
        *cathlog, "eval", "--checkpoint", str(out), "--phantom", args.eval_phantom or args.phantom,
        "--episodes", str(args.eval_episodes), "--frames", "none", "--frame-every", "0", "--quiet",
    ]  # fmt: skip
    return out, [train, evaluate]


def run(args: argparse.Namespace, seed: int, children: set) -> str:
    out, steps = commands(args, seed)
    out.parent.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    with open(out.parent / f"seed{seed}.log", "w") as log:
        for cmd in steps:
            log.write("$ " + " ".join(cmd) + "\n")
            log.flush()
            child = subprocess.Popen(
                ["nice", "-n", str(args.nice), *cmd], stdout=log, stderr=subprocess.STDOUT
            )
            children.add(child)
            rc = child.wait()
            children.discard(child)
            if rc:
                return f"seed {seed}: {cmd[1]} failed (exit {rc}), see {log.name}"
    return f"seed {seed}: done in {time.monotonic() - start:.0f} s -> {out}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--algo", required=True)
    ap.add_argument("--seeds", type=seeds_of, required=True, help="e.g. 1009-1014")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--episodes", type=int, default=300)
    ap.add_argument("--phantom", default="renal")
    ap.add_argument("--eval-phantom", default="")
    ap.add_argument("--eval-episodes", type=int, default=30)
    ap.add_argument("--expert-data", type=Path)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--nice", type=int, default=10)
    args = ap.parse_args()
    if any(s < 1000 for s in args.seeds):
        sys.exit("--seeds: tune on seeds >= 1000; 0-9 are the study's (docs/learning.md)")
    from cathlog.errors import CathlogError
    from cathlog.train import get_algorithm

    try:
        spec = get_algorithm(args.algo)
    except CathlogError as err:
        sys.exit(str(err))
    if spec.needs_expert_data and not args.expert_data:
        sys.exit(f"--algo {args.algo} reads the expert dataset: pass --expert-data DIR")
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    children: set = set()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))
    pool = ThreadPoolExecutor(args.workers)
    try:
        futures = [pool.submit(run, args, s, children) for s in args.seeds]
        for f in as_completed(futures):
            print(f.result(), flush=True)
    except BaseException:  # Ctrl-C or kill: the runs end with it, not orphaned
        pool.shutdown(wait=False, cancel_futures=True)
        for child in list(children):
            child.terminate()
        raise
    pool.shutdown()
    print(f"table: python benchmarks/bench_learner.py table {args.out}")


if __name__ == "__main__":
    main()
