"""FlatAdam is torch's Adam bit for bit, and takes its flat path where it should (issue 21)."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from cathlog.train.optim import FlatAdam

# a [64, 64] critic's tensors (two heads) and an actor's log-std head: large ones, the
# one- and two-element biases that go to the buffer's tail, a size that is neither
SHAPES = [(64, 14), (64,), (64, 64), (64,), (1, 64), (1,), (2, 64), (2,), (5, 7)]


def _params(shapes, seed: int = 0) -> list[torch.nn.Parameter]:
    g = torch.Generator().manual_seed(seed)
    return [torch.nn.Parameter(torch.randn(s, generator=g)) for s in shapes]


def _grads(params, step: int, skip: int | None = None) -> None:
    g = torch.Generator().manual_seed(1000 + step)
    for i, p in enumerate(params):
        # grads spread over many magnitudes, as a critic's are
        p.grad = None if i == skip else torch.randn(p.shape, generator=g) * 10.0 ** (i % 5 - 3)


def _same(a: list[torch.Tensor], b: list[torch.Tensor]) -> bool:
    return all(torch.equal(x, y) and x.dtype == y.dtype for x, y in zip(a, b, strict=True))


def _moments(opt, params) -> list[torch.Tensor]:
    out = []
    for p in params:
        s = opt.state[p]
        out += [s["exp_avg"], s["exp_avg_sq"], s["step"].reshape(1)]
    return out


def _run(cls, shapes, steps: int, skip_at: dict[int, int] | None = None, lr_at=None):
    params = _params(shapes)
    opt = cls(params, lr=3e-4)
    for t in range(steps):
        if lr_at and t in lr_at:
            for group in opt.param_groups:
                group["lr"] = lr_at[t]  # as SB3's _update_learning_rate does
        _grads(params, t, (skip_at or {}).get(t))
        opt.step()
        opt.zero_grad()
    return opt, params


def test_flat_adam_is_torchs_adam_bit_for_bit_and_takes_its_flat_path():
    ref, p_ref = _run(torch.optim.Adam, SHAPES, 60, lr_at={30: 1e-3})
    flat, p_flat = _run(FlatAdam, SHAPES, 60, lr_at={30: 1e-3})
    assert _same(p_ref, p_flat) and _same(_moments(ref, p_ref), _moments(flat, p_flat))
    # the flat path ran: the large tensors and the small biases (1 + 1 + 2 + 2 < 16) share a
    # buffer; the 35-element tensor takes the per-tensor operations
    (group,) = flat._flat
    large = [(64, 14), (64,), (64, 64), (64,), (1, 64), (2, 64)]
    assert [tuple(p.shape) for p in group.flat] == [*large, (1,), (2,)]
    assert [tuple(p.shape) for p in group.rest] == [(5, 7)]
    assert flat.state[p_flat[0]]["exp_avg"]._base is group.exp_avg


def test_small_tensors_beyond_the_tail_and_missing_grads_fall_back_exactly():
    shapes = [(64, 64), (64,), (9,), (9,)]  # 18 small elements: one 9 joins the tail
    skip = {5: 1, 6: 1, 20: 3}  # a step without a gradient: torch skips that parameter
    ref, p_ref = _run(torch.optim.Adam, shapes, 40, skip_at=skip)
    flat, p_flat = _run(FlatAdam, shapes, 40, skip_at=skip)
    assert _same(p_ref, p_flat) and _same(_moments(ref, p_ref), _moments(flat, p_flat))
    # after the skipped steps the parameters' step counts differ: torch's own step from then on
    assert flat._flat is None
    same, _ = _run(FlatAdam, shapes, 5)
    assert [tuple(p.shape) for p in same._flat[0].rest] == [(9,)]


def test_state_dict_round_trips_and_holds_its_own_storages():
    flat, params = _run(FlatAdam, SHAPES, 10)
    saved = flat.state_dict()
    for entry in saved["state"].values():
        for value in entry.values():
            if isinstance(value, torch.Tensor):
                assert value.untyped_storage().nbytes() == value.numel() * value.element_size()
    buf = io.BytesIO()
    torch.save(saved, buf)
    ref, p_ref = _run(torch.optim.Adam, SHAPES, 10)
    assert len(buf.getvalue()) == _saved_size(ref.state_dict())
    # resume: a fresh FlatAdam loaded from the file continues as torch's Adam does
    buf.seek(0)
    again = FlatAdam(params, lr=3e-4)
    again.load_state_dict(torch.load(buf))
    ref_again = torch.optim.Adam(p_ref, lr=3e-4)
    ref_again.load_state_dict(ref.state_dict())
    for t in range(10, 20):
        _grads(params, t)
        _grads(p_ref, t)
        again.step()
        ref_again.step()
    assert again._flat is not None
    assert _same(params, p_ref) and _same(_moments(again, params), _moments(ref_again, p_ref))


def _saved_size(state_dict) -> int:
    buf = io.BytesIO()
    torch.save(state_dict, buf)
    return len(buf.getvalue())


@pytest.mark.parametrize("learner", ["sac", "td3"])
def test_a_64x64_learner_learns_bit_for_bit_as_with_torchs_adam(learner):
    """[64, 64] nets at batch 256, what training uses (the tiny worlds of the other tests
    have no tensor large enough for the buffer)."""
    import gymnasium as gym
    from stable_baselines3.common.logger import Logger

    from cathlog.train.buffers import HybridReplayBuffer
    from cathlog.train.learners import LEARNER_CLASSES
    from cathlog.train.run import use_flat_adam

    class Env(gym.Env):
        observation_space = gym.spaces.Box(-10, 10, (12,), np.float32)
        action_space = gym.spaces.Box(-1, 1, (2,), np.float32)

    def trained(flat: bool):
        kwargs = {"ent_coef": "auto_0.1"} if learner == "sac" else {}
        model = LEARNER_CLASSES[learner](
            "MlpPolicy",
            Env(),
            buffer_size=1_000,
            batch_size=256,
            replay_buffer_class=HybridReplayBuffer,
            policy_kwargs={"net_arch": [64, 64]},
            seed=1000,
            **kwargs,
        )
        if flat:
            use_flat_adam(model)
            assert isinstance(model.critic.optimizer, FlatAdam)
        model.set_logger(Logger(folder=None, output_formats=[]))
        rng = np.random.default_rng(0)
        for _ in range(600):
            obs, nxt = rng.normal(size=(2, 1, 12)).astype(np.float32)
            act = rng.uniform(-1, 1, size=(1, 2)).astype(np.float32)
            model.replay_buffer.add(obs, nxt, act, rng.normal(size=1), rng.random(1) < 0.05, [{}])
        for _ in range(40):
            model.train(1, 256)
        if flat:
            assert model.critic.optimizer._flat is not None
        state = model.policy.state_dict()
        return [state[k] for k in sorted(state)]

    assert _same(trained(False), trained(True))


def test_a_buffer_above_atens_grain_is_exact_on_one_thread_and_not_used_on_more():
    """[256, 256] critics (140k elements, above the 32768 at which ATen splits a loop across
    threads): on one thread, as training runs, the buffer is used and exact; on more it is not
    used (a split would put scalar tails inside it)."""
    shapes = [(256, 14), (256,), (256, 256), (256,), (1, 256), (1,)] * 2
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        ref, p_ref = _run(torch.optim.Adam, shapes, 12)
        flat, p_flat = _run(FlatAdam, shapes, 12)
        assert flat._flat is not None and flat._flat[0].flat
        assert _same(p_ref, p_flat) and _same(_moments(ref, p_ref), _moments(flat, p_flat))
        torch.set_num_threads(2)
        more, _ = _run(FlatAdam, shapes, 3)
        assert more._flat[0].flat == [] and len(more._flat[0].rest) == len(shapes)
    finally:
        torch.set_num_threads(threads)


def test_a_group_added_after_the_buffers_were_built_is_stepped_as_torch_does():
    flat, params = _run(FlatAdam, SHAPES, 5)
    ref, p_ref = _run(torch.optim.Adam, SHAPES, 5)
    extra, extra_ref = _params([(64, 8)], seed=9), _params([(64, 8)], seed=9)
    flat.add_param_group({"params": extra})
    ref.add_param_group({"params": extra_ref})
    for t in range(5, 12):
        _grads(params + extra, t)
        _grads(p_ref + extra_ref, t)
        flat.step()
        ref.step()
    assert _same(params + extra, p_ref + extra_ref)
    assert flat._flat is not None and len(flat._flat) == 2
