"""FlatAdam against torch's Adam: one optimizer step, and a whole SAC gradient step, same run.

::

    .venv/bin/python benchmarks/bench_flat_adam.py [--rounds 12] [--steps 200]

1. Optimizer step: the tensors of a [64, 64] critic (two Q heads, 12 tensors) with fixed
   gradients, stepped by torch's ``Adam`` (its CPU default, the single-tensor loop; and with
   ``foreach=True`` and ``fused=True``) and by :class:`cathlog.train.optim.FlatAdam`.
2. Gradient step: SB3's SAC (cathlog's ``CathlogSAC``, [64, 64], batch 256, one torch thread)
   on a filled buffer, ``train(1, 256)`` with torch's Adam and with FlatAdam
   (``cathlog.train.run.use_flat_adam``).

Variants run in interleaved rounds in one process (the machine's load drifts over all alike);
the table gives CPU time (``time.process_time``) per step, median and min over the rounds,
and the ratio to torch's default. Then it checks, each in a fresh model with the same seed,
that FlatAdam's parameters after ``--steps`` gradient steps are torch Adam's to the bit
(fused Adam's are not).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import statistics
import time

import numpy as np
import torch

CRITIC_SHAPES = [(64, 14), (64,), (64, 64), (64,), (1, 64), (1,)] * 2


def _optimizers() -> dict:
    from cathlog.train.optim import FlatAdam

    made = {}
    for name, cls, kw in (
        ("torch Adam", torch.optim.Adam, {}),
        ("torch Adam foreach", torch.optim.Adam, {"foreach": True}),
        ("torch Adam fused", torch.optim.Adam, {"fused": True}),
        ("FlatAdam", FlatAdam, {}),
    ):
        g = torch.Generator().manual_seed(0)
        params = [torch.nn.Parameter(torch.randn(s, generator=g)) for s in CRITIC_SHAPES]
        opt = cls(params, lr=3e-4, **kw)
        for p in params:
            p.grad = torch.randn(p.shape, generator=g)
        opt.step()
        made[name] = opt
    return made


def _model(flat: bool):
    import gymnasium as gym
    from stable_baselines3.common.logger import Logger

    from cathlog.train.buffers import HybridReplayBuffer
    from cathlog.train.learners import CathlogSAC
    from cathlog.train.run import use_flat_adam

    class Env(gym.Env):
        observation_space = gym.spaces.Box(-10, 10, (12,), np.float32)
        action_space = gym.spaces.Box(-1, 1, (2,), np.float32)

    model = CathlogSAC(
        "MlpPolicy",
        Env(),
        buffer_size=10_000,
        batch_size=256,
        replay_buffer_class=HybridReplayBuffer,
        policy_kwargs={"net_arch": [64, 64]},
        ent_coef="auto_1",
        seed=1000,
    )
    if flat:
        use_flat_adam(model)
    model.set_logger(Logger(folder=None, output_formats=[]))
    rng = np.random.default_rng(0)
    for _ in range(5000):
        obs, nxt = rng.normal(size=(2, 1, 12)).astype(np.float32)
        act = rng.uniform(-1, 1, size=(1, 2)).astype(np.float32)
        model.replay_buffer.add(obs, nxt, act, rng.normal(size=1), rng.random(1) < 0.05, [{}])
    return model


def _rounds(variants: dict, fn, rounds: int, reps: int) -> dict[str, list[float]]:
    times: dict[str, list[float]] = {k: [] for k in variants}
    names = list(variants)
    for r in range(rounds):
        for name in names if r % 2 == 0 else names[::-1]:
            start = time.process_time()
            for _ in range(reps):
                fn(variants[name])
            times[name].append((time.process_time() - start) / reps)
    return times


def _table(title: str, times: dict[str, list[float]], unit: float, label: str) -> None:
    base = statistics.median(next(iter(times.values())))
    print(f"{title:28s} {'median':>9s} {'min':>9s} {'ratio':>7s}  ({label})")
    for name, t in times.items():
        med = statistics.median(t)
        print(f"  {name:26s} {med * unit:9.3f} {min(t) * unit:9.3f} {base / med:7.2f}")


def _digest(model) -> str:
    h = hashlib.sha256()
    for k, v in sorted(model.policy.state_dict().items()):
        h.update(k.encode() + v.numpy().tobytes())
    return h.hexdigest()[:16]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rounds", type=int, default=12)
    p.add_argument("--steps", type=int, default=200, help="gradient steps for the bit check")
    args = p.parse_args()
    torch.set_num_threads(1)
    print(f"load average {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    opts = _optimizers()
    with torch.no_grad():
        _table("optimizer step", _rounds(opts, lambda o: o.step(), args.rounds, 300), 1e6, "us")
    models = {"torch Adam": _model(False), "FlatAdam": _model(True)}
    for m in models.values():
        m.train(1, 256)
    step = _rounds(models, lambda m: m.train(1, 256), args.rounds, 50)
    _table("SAC gradient step", step, 1e3, "ms")
    digests = {}
    for name, flat in (("torch Adam", False), ("FlatAdam", True)):
        m = _model(flat)
        for _ in range(args.steps):
            m.train(1, 256)
        digests[name] = _digest(m)
    same = digests["torch Adam"] == digests["FlatAdam"]
    print(f"parameters after {args.steps} gradient steps: {digests} -> identical: {same}")
    print(f"load average {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
