"""sac-hil: the selective expert, the second buffer, the labelled proposal, the BC term; the
learner's per-episode probe and the shared learner's knobs."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch

from cathlog import constants as K
from cathlog.control.eil import WouldFail, info_junction
from cathlog.control.policies import junction_margin, junctions_ahead
from cathlog.errors import ConfigError
from cathlog.train import train
from cathlog.train.expert_data import ExpertData
from cathlog.train.hil import CathlogHilSAC, HilReplayBuffer, HilSettings, q_filtered_bc_step
from tests.train.conftest import tiny_config

OBS = gym.spaces.Box(-10, 10, (12,), np.float32)
ACT = gym.spaces.Box(-1, 1, (2,), np.float32)


def _at_junction():
    from cathlog.sim.env import BifurcationNavEnv
    from tests.control.worlds import drive_to_zone
    from tests.train.conftest import TINY_ENV

    env = BifurcationNavEnv(TINY_ENV)
    drive_to_zone(env, seed=0, stop_mm=5.0)
    info = env._info({t: 0.0 for t in K.REWARD_TERMS}, failure="")
    junction = info_junction(env, info)
    assert junction is not None
    return env, junction


def test_the_selective_expert_stops_only_a_push_into_the_wrong_way():
    env, junction = _at_junction()
    sim = env.sim
    gate = WouldFail(margin=0.05)
    (b, enter), *_ = [
        d
        for d in junctions_ahead(env, sim.tip_vessel, sim.tip_arc, junction.arc_mm + 1e-6)
        if abs(d[0] - junction.arc_mm) < 1e-6
    ]

    def margin_after(rotation: float) -> float:
        _, tip = sim.preview_rotation(math.radians(rotation * env.config.max_rotation_deg))
        return junction_margin(env, b, enter, tip)

    rotations = np.linspace(-1, 1, 41)
    margins = np.array([margin_after(r) for r in rotations])
    good, bad = rotations[margins.argmax()], rotations[margins.argmin()]
    assert margins.max() >= 0.05 > margins.min()
    before = (sim.state.depth, sim.state.tip_angle, sim.state.base_angle)
    # a full push crosses the junction: the way it takes decides
    assert gate(env, junction, np.array([1.0, good]))
    assert not gate(env, junction, np.array([1.0, bad]))
    # a small push stops short of the branch point: the policy may still set the bend
    assert gate(env, junction, np.array([0.05, bad]))
    assert gate(env, junction, np.array([-1.0, bad]))  # pulling back never crosses
    assert (sim.state.depth, sim.state.tip_angle, sim.state.base_angle) == before


def _hil_buffer(n: int = 40) -> HilReplayBuffer:
    buf = HilReplayBuffer(100, OBS, ACT, device="cpu")
    for i in range(n):
        buf.add(
            np.full((1, 12), 5.0 if i % 4 == 0 else 0.0, np.float32),
            np.zeros((1, 12), np.float32),
            np.zeros((1, 2), np.float32),
            np.array([float(i)]),
            np.array([False]),
            [{K.INFO_IS_INTERVENTION: i % 4 == 0}],
        )
    return buf


def test_half_of_each_batch_from_the_interventions_and_none_before_there_are_any():
    empty = HilReplayBuffer(100, OBS, ACT, device="cpu")
    empty.attach_demos(0.5)
    for _ in range(3):
        empty.add(
            np.zeros((1, 12), np.float32),
            np.zeros((1, 12), np.float32),
            np.zeros((1, 2), np.float32),
            np.zeros(1),
            np.array([False]),
            [{K.INFO_IS_INTERVENTION: False}],
        )
    assert empty.sample(16).observations.shape == (16, 12)  # all online, no demo yet
    buf = _hil_buffer()
    buf.attach_demos(0.5)
    batch = buf.sample(64)
    demo = (batch.observations == 5.0).all(dim=1)
    # 32 drawn from the interventions, plus the online half's own (1 in 4)
    assert demo[32:].all() and 32 + 2 <= int(demo.sum()) <= 32 + 20
    n = 30
    data = ExpertData(
        observations=np.full((n, 12), 7.0, np.float32),
        actions=np.full((n, 2), 0.5, np.float32),
        rewards=np.full(n, 99.0, np.float32),
        next_observations=np.zeros((n, 12), np.float32),
        dones=np.zeros(n, np.float32),
        is_intervention=np.zeros(n, bool),
        episodes=3,
    )
    buf.attach_demos(0.5, data)
    demos = buf.sample_demos(400)
    from_data = (demos.observations == 7.0).all(dim=1)
    from_online = (demos.observations == 5.0).all(dim=1)
    assert bool((from_data | from_online).all())
    # uniform over the union: 10 interventions against 30 dataset transitions
    assert 0.6 < float(from_data.float().mean()) < 0.9
    assert torch.all(demos.rewards[from_data] == 99.0)


class _Env(gym.Env):
    observation_space, action_space = OBS, ACT

    def reset(self, seed=None, options=None):
        return np.zeros(12, np.float32), {}

    def step(self, action):
        return np.zeros(12, np.float32), 0.0, False, False, {}


def _model() -> CathlogHilSAC:
    model = CathlogHilSAC(
        "MlpPolicy", _Env(), policy_kwargs={"net_arch": [8]}, replay_buffer_class=HilReplayBuffer
    )
    model.hil = HilSettings(override_reward=-150.0, bc_weight=1.0)
    return model


def test_an_overridden_proposal_is_stored_as_a_failure_beside_the_expert_step():
    model = _model()
    model._last_obs = np.full((1, 12), 2.0, np.float32)
    proposal = np.array([0.9, -0.9], np.float32)
    executed = np.array([0.1, 0.4], np.float32)
    info = {
        K.INFO_EXECUTED_ACTION: executed,
        K.INFO_IS_INTERVENTION: True,
        K.INFO_POLICY_ACTION: proposal,
    }
    buf = model.replay_buffer
    model._store_transition(
        buf, proposal[None], np.zeros((1, 12)), np.array([3.0]), np.array([False]), [info]
    )
    assert buf.pos == 2
    # first the stopped proposal: a terminal failure, not an intervention
    np.testing.assert_array_equal(buf.actions[0, 0], proposal)
    assert buf.rewards[0, 0] == -150.0 and buf.dones[0, 0] == 1.0 and not buf.interventions[0, 0]
    np.testing.assert_array_equal(buf.observations[0, 0], np.full(12, 2.0))
    # then what the expert executed, with the env's reward
    np.testing.assert_array_equal(buf.actions[1, 0], executed)
    assert buf.rewards[1, 0] == 3.0 and buf.dones[1, 0] == 0.0 and buf.interventions[1, 0]
    # a policy step stores one transition
    policy = {K.INFO_IS_INTERVENTION: False, K.INFO_POLICY_ACTION: proposal}
    model._store_transition(
        buf, proposal[None], np.zeros((1, 12)), np.zeros(1), np.array([False]), [policy]
    )
    assert buf.pos == 3


def test_the_q_filtered_bc_step_moves_the_actor_towards_the_expert_where_q_agrees():
    torch.manual_seed(0)
    model = _model()
    buf = _hil_buffer()
    demos = buf.sample_demos(64)
    target = torch.full((64, 2), 0.8)
    demos = demos._replace(actions=target)

    def gap() -> float:
        with torch.no_grad():
            mu = model.actor(demos.observations, deterministic=True)
        return float(((mu - target) ** 2).sum())

    before = gap()
    # a critic that rates the expert's action highest lets every sample through
    for p in model.critic.parameters():
        p.requires_grad_(False)
    model.critic.forward = lambda obs, act: (-((act - 0.8) ** 2).sum(1, keepdim=True),) * 2
    for _ in range(300):
        q_filtered_bc_step(model, demos, 1.0)
    assert gap() < 0.5 * before
    # a critic that rates the actor's own action higher filters every sample out
    model.critic.forward = lambda obs, act: (-((act + 5.0) ** 2).sum(1, keepdim=True),) * 2
    assert q_filtered_bc_step(model, demos, 1.0) == 0.0


def test_sac_hil_trains_with_a_selective_expert_and_logs_the_learner(tmp_path):
    config = tiny_config(tmp_path, "sac-hil", expert_data="", episodes=6)
    result = train(config)
    log = pd.read_csv(result.out / "episodes.csv")
    assert log["interventions"][:2].sum() == 0  # none before correction_start
    assert {"q_start", "q_mean", "mc_return", "ent_coef", "critic_loss"} <= set(log.columns)
    assert log["ent_coef"].between(0, 1.01).all()
    first = log.iloc[0]
    assert np.isfinite(first["q_start"]) and np.isfinite(first["mc_return"])
    # the discounted return of a policy episode is the rewards' discounted sum
    assert first["mc_return"] <= 0 or first["success"]


def test_the_shared_learner_knobs_reach_sb3_and_bad_values_name_the_field(tmp_path):
    from cathlog.train.envs import make_train_env
    from cathlog.train.run import build_model
    from cathlog.train.schedule import TrainClock

    def truncated_batch(model):
        for _ in range(3):
            model.replay_buffer.add(
                np.zeros((1, 12), np.float32),
                np.zeros((1, 12), np.float32),
                np.zeros((1, 2), np.float32),
                np.array([10.0]),
                np.array([True]),
                [{"TimeLimit.truncated": True}],
            )
        return model.replay_buffer.sample(8)

    # the default: the 20-step limit ends the episode for the critic, as the paper's does
    config = tiny_config(tmp_path, "sac", reward_scale=0.1, ent_coef_init=0.05)
    assert config.time_limit_bootstrap is False
    env = make_train_env(config)
    model = build_model(config, env, None, TrainClock())
    assert model.replay_buffer.handle_timeout_termination is False
    assert model.replay_buffer.reward_scale == 0.1
    assert math.isclose(float(model.log_ent_coef.exp()), 0.05, rel_tol=1e-6)
    batch = truncated_batch(model)
    assert torch.allclose(batch.rewards, torch.full_like(batch.rewards, 1.0))
    assert torch.all(batch.dones == 1.0)  # no bootstrap from the state after the limit
    # time_limit_bootstrap=true: SB3's timeout handling, the truncation bootstraps
    boot = build_model(
        tiny_config(tmp_path, "sac", time_limit_bootstrap=True), env, None, TrainClock()
    )
    assert torch.all(truncated_batch(boot).dones == 0.0)
    env.close()
    with pytest.raises(ConfigError, match="ent_coef_init"):
        tiny_config(tmp_path, "sac", ent_coef_init=0.0)
    with pytest.raises(ConfigError, match="hil_demo_fraction"):
        tiny_config(tmp_path, "sac-hil", hil_demo_fraction=1.0)
    with pytest.raises(ConfigError, match="hil_demo_source"):
        tiny_config(tmp_path, "sac-hil", hil_demo_source="everything")
    with pytest.raises(ConfigError, match="expert dataset"):
        tiny_config(tmp_path, "sac-hil", expert_data="", hil_demo_source="interventions+data")


def test_the_single_step_expert_takes_over_only_a_failing_proposal():
    """proposal_fails: a push through the junction the wrong way, past the target or deeper
    into a wrong vessel; SelectiveTakeover then executes the heuristic's step instead."""
    from cathlog.train.hil import SelectiveTakeover, proposal_fails
    from cathlog.train.schedule import TrainClock

    env, _ = _at_junction()
    sim = env.sim
    margins = {}
    for r in np.linspace(-1, 1, 41):
        margins[r] = proposal_fails(env, np.array([1.0, r]))
    assert "junction" in margins.values() and "" in margins.values()
    bad = next(r for r, why in margins.items() if why == "junction")
    assert proposal_fails(env, np.array([0.05, bad])) == ""  # stops short of the branch point
    assert proposal_fails(env, np.array([-1.0, bad])) == ""  # pulling back never fails
    clock = TrainClock(episode=0)
    wrapped = SelectiveTakeover(env, clock, start=1)
    _, _, _, _, info = wrapped.step(np.array([0.0, 0.0]))
    assert not info[K.INFO_IS_INTERVENTION]  # before ``start``: the policy's step
    clock.episode = 1
    state = (sim.state.depth, sim.state.tip_angle)
    _, _, _, _, info = wrapped.step(np.array([1.0, bad], np.float32))
    assert info[K.INFO_IS_INTERVENTION] and info[K.INFO_SOURCE] == K.SOURCE_EXPERT
    assert info["takeover"] == "junction"
    np.testing.assert_allclose(info[K.INFO_POLICY_ACTION], [1.0, bad], rtol=1e-6)
    assert not np.allclose(info[K.INFO_EXECUTED_ACTION], [1.0, bad])
    assert (sim.state.depth, sim.state.tip_angle) != state
    # wherever the tip went, the route's way was taken or the junction is still ahead
    assert sim.tip_vessel in env.phantom.route()


def test_in_practice_episodes_a_wrong_crossing_passes_and_only_the_way_deeper_is_stopped():
    """hil_practice: in that share of episodes (drawn per episode from the seed) the expert lets
    the wrong crossing happen; the push deeper into the wrong way is still its to stop."""
    from cathlog.train.hil import SelectiveTakeover, proposal_fails
    from cathlog.train.schedule import TrainClock

    env, _ = _at_junction()
    bad = next(r for r in np.linspace(-1, 1, 41) if proposal_fails(env, np.array([1.0, r])))
    clock = TrainClock(episode=0)
    half = SelectiveTakeover(env, clock, practice=0.5, seed=3)
    draws = [half.watches_junctions(e) for e in range(200)]
    assert 70 < sum(draws) < 130  # about half the episodes are guarded
    assert draws == [
        SelectiveTakeover(env, clock, practice=0.5, seed=3).watches_junctions(e) for e in range(200)
    ]  # a pure function of (seed, episode)
    assert all(SelectiveTakeover(env, clock).watches_junctions(e) for e in range(50))
    wrapped = SelectiveTakeover(env, clock, practice=1.0)
    _, _, _, _, info = wrapped.step(np.array([1.0, bad], np.float32))
    assert not info[K.INFO_IS_INTERVENTION]  # the wrong crossing was the policy's
    assert env.sim.tip_vessel not in env.phantom.route()
    _, _, _, _, info = wrapped.step(np.array([1.0, 0.0], np.float32))
    assert info[K.INFO_IS_INTERVENTION] and info["takeover"] == "deeper"
    assert info[K.INFO_EXECUTED_ACTION][0] < 0  # the expert's step pulls back


def test_from_hil_alone_from_a_share_of_the_episodes_is_the_policys_alone(tmp_path):
    """hil_alone: from hil_alone_from on, in that share of the episodes (drawn per episode
    from the seed) the expert watches nothing; before it, and in the other episodes, it
    stops the failing push as always."""
    from cathlog.train.hil import SelectiveTakeover, proposal_fails
    from cathlog.train.schedule import TrainClock

    env, _ = _at_junction()
    bad = next(r for r in np.linspace(-1, 1, 41) if proposal_fails(env, np.array([1.0, r])))
    clock = TrainClock(episode=0)
    half = SelectiveTakeover(env, clock, alone=0.5, alone_from=10, seed=3)
    draws = [half.leaves_alone(e) for e in range(200)]
    assert not any(draws[:10]) and 60 < sum(draws[10:]) < 130
    assert draws == [
        SelectiveTakeover(env, clock, alone=0.5, alone_from=10, seed=3).leaves_alone(e)
        for e in range(200)
    ]  # a pure function of (seed, episode)
    assert not any(SelectiveTakeover(env, clock).leaves_alone(e) for e in range(50))
    clock.episode = next(e for e, alone in enumerate(draws) if alone)
    wrapped = SelectiveTakeover(env, clock, alone=0.5, alone_from=10, seed=3)
    _, _, _, _, info = wrapped.step(np.array([1.0, bad], np.float32))
    assert not info[K.INFO_IS_INTERVENTION]  # the wrong crossing was the policy's
    assert env.sim.tip_vessel not in env.phantom.route()
    _, _, _, _, info = wrapped.step(np.array([1.0, 0.0], np.float32))
    assert not info[K.INFO_IS_INTERVENTION]  # and so is the push deeper
    env, _ = _at_junction()
    clock.episode = next(e for e, alone in enumerate(draws) if e >= 10 and not alone)
    wrapped = SelectiveTakeover(env, clock, alone=0.5, alone_from=10, seed=3)
    _, _, _, _, info = wrapped.step(np.array([1.0, bad], np.float32))
    assert info[K.INFO_IS_INTERVENTION] and info["takeover"] == "junction"
    with pytest.raises(ConfigError, match="hil_alone"):
        tiny_config(tmp_path, "sac-hil", hil_alone=1.5)


def test_pushing_past_the_target_or_deeper_off_the_route_fails():
    from cathlog.control.policies import HeuristicPolicy
    from cathlog.sim.env import BifurcationNavEnv
    from cathlog.train.hil import proposal_fails
    from tests.train.conftest import TINY_ENV

    env = BifurcationNavEnv(TINY_ENV)
    env.reset(seed=1)
    heuristic = HeuristicPolicy(env)
    target = env.phantom.target
    while env.sim.tip_vessel != target.vessel:
        _, _, terminated, truncated, _ = env.step(heuristic.act(None))
        assert not (terminated or truncated)
    slip = env.sim.config.slip_factor
    full = env.config.max_translation_mm * slip
    # push on (no junction in the target vessel) until the target is ~6 mm ahead
    while target.arc_mm - env.sim.tip_arc > 8.0:
        step = min(1.0, (target.arc_mm - env.sim.tip_arc - 6.0) / full)
        env.step(np.array([step, 0.0]))
    to_go = target.arc_mm - env.sim.tip_arc
    assert 0 < to_go and to_go + target.tolerance_mm < full
    assert proposal_fails(env, np.array([1.0, 0.0])) == "overshoot"
    exact = to_go / full
    assert proposal_fails(env, np.array([min(exact, 1.0), 0.0])) == ""
    # a push past the window (nothing guards the bare env): the heuristic expert pulls back
    # to the target, where it used to push 0 until the time limit
    _, _, terminated, _, _ = env.step(np.array([1.0, 0.0]))
    assert not terminated and env.sim.tip_arc > target.arc_mm + target.tolerance_mm
    back = heuristic.act(None)
    assert back[0] < 0 and back[1] == 0
    _, _, terminated, _, info = env.step(back)
    assert abs(env.sim.tip_arc - target.arc_mm) <= target.tolerance_mm
    assert terminated and info[K.INFO_IS_SUCCESS]
    # off the route: any push deeper fails, pulling back does not
    env.reset(seed=1)
    env.sim.state.segments[-1].vessel = "iliac_l"
    assert proposal_fails(env, np.array([0.5, 0.0])) == "deeper"
    assert proposal_fails(env, np.array([-0.5, 0.0])) == ""


def test_obs_history_stacks_observations_for_training_and_evaluation(tmp_path):
    from cathlog.train.config import EvalConfig
    from cathlog.train.evaluation import evaluate

    config = tiny_config(tmp_path, "sac-hil", obs_history=2, episodes=3, checkpoint_every=0)
    result = train(config)
    from cathlog.train.checkpoint import load_checkpoint

    model = load_checkpoint(result.out / "checkpoints" / "final.zip").model
    # sac-hil's own observation is the route one (22 fields), two of them stacked
    assert config.observation == config.env.observation == K.OBS_ROUTE
    assert model.observation_space.shape == (2 * len(K.ROUTE_OBS_NAMES),)
    from cathlog.record.reader import read_steps

    steps = read_steps(result.out / "train.mcap")
    # recorded as the env's
    assert len(steps.filter(like="observation.").columns) == len(K.ROUTE_OBS_NAMES)
    e = evaluate(EvalConfig(checkpoint=str(result.out), episodes=2, progress=False))
    assert e.episodes == 2
    with pytest.raises(ConfigError, match="obs_history"):
        tiny_config(tmp_path, "sac-gail", obs_history=2)


def test_a_sac_hil_checkpoint_acts_in_sim_and_record_on_its_observation_history(tmp_path):
    # `cathlog sim/record --policy CKPT.zip` stack the observations as training did: the same
    # actions as the model fed by the training env stack's FrameStackObservation
    from gymnasium.wrappers import FlattenObservation, FrameStackObservation

    from cathlog.sim.env import BifurcationNavEnv
    from cathlog.train.policy import make_policy
    from cathlog.train.run import train

    config = tiny_config(tmp_path, "sac-hil", expert_data="", episodes=3, checkpoint_every=0)
    result = train(config)
    env = BifurcationNavEnv(config.env)  # sac-hil's own observation: route
    policy = make_policy(str(result.checkpoint), env)
    assert policy.history == 2
    stacked = FlattenObservation(FrameStackObservation(BifurcationNavEnv(config.env), 2))
    obs, _ = env.reset(seed=11)
    ref, _ = stacked.reset(seed=11)
    policy.reset()
    for _ in range(5):
        action = policy.act(obs)
        expected, _ = policy.model.predict(ref, deterministic=True)
        np.testing.assert_array_equal(action, np.asarray(expected, np.float32))
        obs, _, term, trunc, _ = env.step(action)
        ref, *_ = stacked.step(action)
        if term or trunc:
            break
