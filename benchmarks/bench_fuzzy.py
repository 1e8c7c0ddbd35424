"""Time cathlog's fuzzy controller against scikit-fuzzy's compute() on the same inputs.

Run: ``.venv/bin/python benchmarks/bench_fuzzy.py [--pairs 200] [--seed 0]``. Prints the time
per call of both, their ratio, the batched time per input pair, and the largest disagreement.
A script, not a test: its numbers depend on the machine.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from cathlog.control import FuzzyController
from cathlog.control.fuzzy import skfuzzy_simulation


def time_ours(controller, e_trans, e_rot, repeats: int) -> tuple[float, np.ndarray]:
    """Best-of-``repeats`` seconds per scalar call, and the (translation mm, rotation deg)."""
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        out = [
            (result.translation_mm, result.rotation_deg)
            for result in map(controller, e_trans, e_rot)
        ]
        best = min(best, (time.perf_counter() - start) / len(e_trans))
    return best, np.array(out)


def time_skfuzzy(simulation, e_trans, e_rot) -> tuple[float, np.ndarray]:
    """Seconds per compute() and the (translation mm, rotation deg), in one pass: it is slow,
    and a second pass would be served from its cache."""
    out = []
    start = time.perf_counter()
    for t, r in zip(e_trans, e_rot, strict=True):
        simulation.input["e_trans"] = t
        simulation.input["e_rot"] = r
        simulation.compute()
        out.append((simulation.output["translation"], simulation.output["rotation"]))
    return (time.perf_counter() - start) / len(e_trans), np.array(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=200, help="input pairs (e_trans, e_rot)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random input pairs")
    args = parser.parse_args()

    rng = np.random.default_rng(args.seed)
    # a little beyond the outermost centres, so saturation is timed too
    e_trans = rng.uniform(-2.5, 2.5, args.pairs)  # cm
    e_rot = rng.uniform(-75.0, 75.0, args.pairs)  # deg
    controller = FuzzyController()
    simulation = skfuzzy_simulation(controller)
    controller(0.0, 0.0)  # warm-up outside the timing

    ours_s, ours_out = time_ours(controller, e_trans, e_rot, repeats=20)
    sk_s, sk_out = time_skfuzzy(simulation, e_trans, e_rot)
    batch_s = np.inf
    for _ in range(20):  # best of 20: the first call also pays for allocating the batch
        start = time.perf_counter()
        controller(e_trans, e_rot)
        batch_s = min(batch_s, (time.perf_counter() - start) / args.pairs)

    print(f"input pairs:                   {args.pairs} (seed {args.seed})")
    print(f"cathlog FuzzyController call:  {ours_s * 1e6:9.1f} us/call")
    print(f"scikit-fuzzy compute():        {sk_s * 1e6:9.1f} us/call")
    print(f"ratio skfuzzy / cathlog:       {sk_s / ours_s:9.1f} x")
    print(f"cathlog batched (one call):    {batch_s * 1e6:9.1f} us/pair")
    diff = np.abs(ours_out - sk_out).max(axis=0)
    print(f"max |difference| vs skfuzzy:   {diff[0]:.1e} mm, {diff[1]:.1e} deg")


if __name__ == "__main__":
    main()
