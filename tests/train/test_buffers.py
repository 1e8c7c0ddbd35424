"""The replay buffer relabels rewards when sampled, mixes expert batches, and the learner stores
the executed action; the schedule's weights at known episodes."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
import torch.nn.functional as F

from cathlog import constants as K
from cathlog.train.buffers import HybridReplayBuffer, RewardRelabel
from cathlog.train.discriminator import Discriminator, discriminator_step
from cathlog.train.expert_data import ExpertData
from cathlog.train.schedule import HybridSchedule, TrainClock

OBS = gym.spaces.Box(-10, 10, (12,), np.float32)
ACT = gym.spaces.Box(-1, 1, (2,), np.float32)


def _buffer(n: int = 50) -> HybridReplayBuffer:
    buf = HybridReplayBuffer(100, OBS, ACT, device="cpu")
    rng = np.random.default_rng(0)
    for i in range(n):
        info = {K.INFO_IS_INTERVENTION: i % 5 == 0}
        buf.add(
            rng.normal(size=(1, 12)).astype(np.float32),
            rng.normal(size=(1, 12)).astype(np.float32),
            rng.uniform(-1, 1, (1, 2)).astype(np.float32),
            np.array([float(i)]),
            np.array([False]),
            [info],
        )
    return buf


def test_schedule_weights_at_known_episodes():
    s = HybridSchedule(k=0.04, total_episodes=300, warmup=50, delta=0.1)
    assert s.weights(0) == s.weights(49)
    assert (s.weights(49).w_sac, s.weights(49).w_gail, s.weights(49).noise) == (1.0, 0.0, 0.0)
    mid = s.weights(150)  # t = T/2: alpha = 0.5
    assert mid.w_sac == pytest.approx(0.75) and mid.w_gail == pytest.approx(0.25)
    assert mid.noise == 0.1
    a100 = 1 / (1 + math.exp(-0.04 * (100 - 150)))
    assert s.alpha(100) == pytest.approx(a100)
    assert s.weights(100).w_gail == pytest.approx(0.5 * a100)
    assert s.weights(100).w_sac + 2 * s.weights(100).w_gail == pytest.approx(1.0 + 0.5 * a100)
    late = s.weights(10_000)
    assert late.w_sac == pytest.approx(0.5) and late.w_gail == pytest.approx(0.5)
    assert s.alpha(-1e6) == 0.0 and s.alpha(1e6) == 1.0  # no overflow


def test_gail_rewards_are_relabelled_when_sampled_not_when_stored():
    buf = _buffer()
    torch.manual_seed(0)
    disc = Discriminator(12, 2, (8,))
    clock = TrainClock(episode=0)
    schedule = HybridSchedule(k=0.04, total_episodes=300, warmup=50, delta=0.0)
    buf.attach(RewardRelabel(disc, schedule, clock, np.random.default_rng(0), scale=2.0))
    idx = np.arange(10, 20)
    stored = buf.rewards[idx, 0]

    # in the warm-up the reward is the env's
    warm = buf._get_samples(idx)
    assert np.allclose(warm.rewards.numpy().ravel(), stored)

    clock.episode = 150  # w_SAC = 0.75, w_GAIL = 0.25
    obs, act = torch.as_tensor(buf.observations[idx, 0]), torch.as_tensor(buf.actions[idx, 0])
    expected = 0.75 * stored + 0.25 * 2.0 * F.softplus(disc.logits(obs, act)).detach().numpy()[:, 0]
    got = buf._get_samples(idx).rewards.numpy().ravel()
    assert np.allclose(got, expected, atol=1e-5)
    assert np.array_equal(buf.rewards[idx, 0], stored)  # the buffer keeps r_env

    # train D: the same stored transitions now get other rewards (never stale)
    opt = torch.optim.Adam(disc.parameters(), lr=1e-2)
    for _ in range(20):
        discriminator_step(disc, opt, (obs, act), (obs + 1.0, act), grad_penalty=0.0)
    again = buf._get_samples(idx).rewards.numpy().ravel()
    assert not np.allclose(again, got)
    # the public sampling path goes through the same relabelling
    assert buf.sample(8).rewards.shape == (8, 1)


def test_reward_noise_is_uniform_in_plus_minus_delta():
    buf = _buffer()
    disc = Discriminator(12, 2, (8,))
    torch.nn.init.zeros_(disc.net[-1].weight)
    torch.nn.init.constant_(disc.net[-1].bias, -100.0)  # D = 0: r_GAIL = 0
    clock = TrainClock(episode=10_000)  # w_SAC = 0.5
    relabel = RewardRelabel(
        disc, HybridSchedule(warmup=0, delta=0.5), clock, np.random.default_rng(1)
    )
    buf.attach(relabel)
    idx = np.tile(np.arange(50), 20)
    got = buf._get_samples(idx).rewards.numpy().ravel()
    noise = got - 0.5 * buf.rewards[idx, 0]
    assert noise.min() >= -0.5 - 1e-6 and noise.max() <= 0.5 + 1e-6
    assert noise.std() == pytest.approx(1 / math.sqrt(12), rel=0.15)  # U(-0.5, 0.5)


def test_half_of_each_batch_from_the_expert_data():
    buf = _buffer()
    n = 30
    expert = ExpertData(
        observations=np.full((n, 12), 7.0, np.float32),
        actions=np.full((n, 2), 0.5, np.float32),
        rewards=np.full(n, 99.0, np.float32),
        next_observations=np.zeros((n, 12), np.float32),
        dones=np.zeros(n, np.float32),
        is_intervention=np.zeros(n, bool),
        episodes=3,
    )
    buf.attach(expert=expert, expert_fraction=0.5)
    batch = buf.sample(64)
    assert batch.observations.shape == (64, 12)
    from_expert = (batch.observations == 7.0).all(dim=1)
    assert int(from_expert.sum()) == 32
    assert torch.all(batch.rewards[from_expert] == 99.0)


def test_interventions_are_stored_and_split_the_discriminator_samples():
    buf = _buffer(50)
    assert buf.count(True) == 10 and buf.count(False) == 40
    obs, _ = buf.sample_pairs(200, interventions=True)
    corrections = buf.observations[np.arange(0, 50, 5), 0]
    assert all(any(np.array_equal(o, c) for c in corrections) for o in obs.numpy())


def test_the_learner_stores_the_executed_action_not_the_proposal():
    from cathlog.train.learners import CathlogSAC

    class Env(gym.Env):
        observation_space, action_space = OBS, ACT

        def reset(self, seed=None, options=None):
            return np.zeros(12, np.float32), {}

        def step(self, action):
            return np.zeros(12, np.float32), 0.0, False, False, {}

    model = CathlogSAC(
        "MlpPolicy", Env(), policy_kwargs={"net_arch": [8]}, replay_buffer_class=HybridReplayBuffer
    )
    model._last_obs = np.zeros((1, 12), np.float32)
    proposal = np.array([[0.9, -0.9]], np.float32)
    before = proposal.copy()
    executed = np.array([0.1, 0.4], np.float32)
    info = {K.INFO_EXECUTED_ACTION: executed, K.INFO_IS_INTERVENTION: True}
    model._store_transition(
        model.replay_buffer, proposal, np.zeros((1, 12)), np.zeros(1), np.array([False]), [info]
    )
    assert np.array_equal(model.replay_buffer.actions[0, 0], executed)
    assert model.replay_buffer.interventions[0, 0]
    assert np.array_equal(proposal, before)  # the caller's array is left alone


def test_the_expert_zone_covers_the_reach_of_one_push():
    from cathlog.control.eil import info_junction
    from cathlog.sim.env import BifurcationNavEnv
    from cathlog.train.envs import FromEpisode, WithinReach
    from tests.control.worlds import drive_to_zone
    from tests.train.conftest import TINY_ENV

    env = BifurcationNavEnv(TINY_ENV)
    drive_to_zone(env, seed=0, stop_mm=13.0)
    ahead = env.next_branch_mm()
    assert 10.0 < ahead <= 15.0
    info = env._info({t: 0.0 for t in K.REWARD_TERMS}, failure="")
    assert info_junction(env, info) is None  # the env's 10 mm zone: not yet
    junction = WithinReach(15.0)(env, info)
    assert junction is not None and junction.vessel == env.sim.tip_vessel
    assert WithinReach(5.0)(env, info) is None
    clock = TrainClock(episode=1)
    gated = FromEpisode(WithinReach(15.0), clock, start=2)
    assert gated(env, info) is None
    clock.episode = 2
    assert gated(env, info) == junction


def test_the_expert_hands_junctions_back_as_its_probability_falls():
    """eil_final_probability: every junction at the correction start, none at the end when 0,
    one draw per junction and episode (the same answer on every step of an approach), and
    the same draws for the same seed."""
    from cathlog.control.expert import Junction
    from cathlog.train.envs import FromEpisode
    from cathlog.train.schedule import TrainClock

    junctions = [Junction(f"aorta@{a}mm", "aorta", float(a), (0.0, 0.0)) for a in range(40)]

    def taken(seed: int, episode: int) -> list[bool]:
        clock = TrainClock(episode=episode)
        calls = iter(junctions)
        gate = FromEpisode(
            lambda env, info: next(calls), clock, 10, final_probability=0.0, end=110, seed=seed
        )
        first = [gate(None, {}) is not None for _ in junctions]
        calls = iter(junctions)
        again = [gate(None, {}) is not None for _ in junctions]
        assert first == again  # decided once per junction and episode
        return first

    assert not any(taken(0, 5))  # before the correction start: silent
    assert all(taken(0, 10))  # probability 1 at the start
    assert not any(taken(0, 110))  # 0 at the end
    middle = taken(0, 60)  # 0.5 halfway
    assert 8 < sum(middle) < 32
    assert middle == taken(0, 60) and middle != taken(1, 60)
    always = FromEpisode(lambda env, info: junctions[0], TrainClock(episode=300), 10)
    assert always(None, {}) is junctions[0]  # the default (1): every junction, as the paper
