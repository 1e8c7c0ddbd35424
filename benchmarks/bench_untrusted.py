"""What the untrusted-input checks cost: phantom loading, refusals, JSON depth, MCAP CRCs.

Phantoms: a legal 2,000-vessel chain (each vessel one 5 mm segment leaving the end of the one
before) is parsed; a 100,000-vessel file is refused at the default limits (its size) and with
``phantom_bytes`` raised (its vessel count). CPU seconds (``time.process_time``), medians.

CRCs: one recording is read whole (``read_steps`` + every frame with ``iter_frames``) with the
chunk CRCs validated (what cathlog does) and without (the mcap reader's default), rounds
interleaved and the order alternated; the ratio of medians is the cost of the check.

    python benchmarks/bench_untrusted.py --recording recordings/train/.../train.mcap --rounds 5
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import mcap.reader

from cathlog import untrusted
from cathlog.errors import PhantomError
from cathlog.record import reader
from cathlog.sim.phantom import parse_phantom
from tests.untrusted.craft import chain_phantom, text


def _cpu(call, rounds: int) -> float:
    spent = []
    for _ in range(rounds):
        start = time.process_time()
        call()
        spent.append(time.process_time() - start)
    return statistics.median(spent)


def _refused(raw: str):
    def call():
        try:
            parse_phantom(raw, "huge.json")
        except PhantomError:
            return
        raise AssertionError("not refused")

    return call


def phantoms(rounds: int) -> None:
    chain = text(chain_phantom(2000))
    huge = text(chain_phantom(100_000))
    t = _cpu(lambda: parse_phantom(chain, "chain.json"), rounds)
    print(f"2,000-vessel chain ({len(chain) / 1e3:.0f} kB): loads in {t:.3f} s CPU")
    t = _cpu(_refused(huge), rounds)
    print(f"100,000-vessel file ({len(huge) / 1e6:.1f} MB): refused (size) in {t:.4f} s CPU")
    with untrusted.using(untrusted.Limits(phantom_bytes=10**9)):
        t = _cpu(_refused(huge), rounds)
    print(f"  with --limit phantom_bytes=1e9: refused (vessel count) in {t:.3f} s CPU")
    t = _cpu(lambda: untrusted.json_depth(huge), rounds)
    print(f"JSON depth scan of the {len(huge) / 1e6:.1f} MB file: {t:.3f} s CPU")


def _read_all(path: Path) -> int:
    steps = reader.read_steps(path)
    frames = sum(1 for _ in reader.iter_frames(path))
    return len(steps) + frames


def crcs(path: Path, rounds: int) -> None:
    real = mcap.reader.make_reader

    def unchecked(stream, validate_crcs=False, **kwargs):
        return real(stream, validate_crcs=False, **kwargs)

    def timed(check: bool) -> float:
        reader.make_reader = real if check else unchecked
        try:
            start = time.perf_counter()
            _read_all(path)
            return time.perf_counter() - start
        finally:
            reader.make_reader = real

    timed(True)  # warm-up: the file in the page cache, imports done
    on, off = [], []
    for i in range(rounds):
        for check in (True, False) if i % 2 == 0 else (False, True):
            (on if check else off).append(timed(check))
    size = path.stat().st_size / 1e6
    a, b = statistics.median(on), statistics.median(off)
    print(
        f"reading {path.name} ({size:.1f} MB) whole: CRCs checked {a:.2f} s, unchecked "
        f"{b:.2f} s (medians of {rounds}); ratio {a / b:.3f}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recording", type=Path, help="a .mcap to read for the CRC cost")
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    phantoms(args.rounds)
    if args.recording:
        crcs(args.recording, args.rounds)


if __name__ == "__main__":
    main()
