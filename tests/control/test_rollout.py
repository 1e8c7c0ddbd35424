import numpy as np
import pytest

from cathlog.control.rollout import run_episodes, summarize
from cathlog.errors import CheckpointError, ConfigError
from cathlog.sim.camera import CameraConfig
from cathlog.sim.env import BifurcationNavEnv
from cathlog.train.policy import CheckpointPolicy, make_policy


def _env(**kw):
    return BifurcationNavEnv(
        camera=CameraConfig(width_px=96, height_px=72), obs_mode="privileged", **kw
    )


@pytest.mark.parametrize("phantom", ["renal", "arch", "tortuous"])
def test_heuristic_reaches_the_target_random_does_not(phantom):
    env = _env(phantom=phantom)
    heuristic = list(run_episodes(env, make_policy("heuristic", env), 10, seed=100))
    random = list(run_episodes(env, make_policy("random", env, 0), 10, seed=100))
    assert summarize(heuristic)["success_rate"] >= 0.8
    assert summarize(random)["success_rate"] <= 0.2
    assert 6 <= summarize(heuristic)["mean_steps_success"] <= 12  # the paper: 7.6 to 9.2


def test_episode_i_replays_from_its_seed():
    env = _env()
    policy = make_policy("random", env, 5)
    a = list(run_episodes(env, policy, 3, seed=40))
    b = list(run_episodes(env, make_policy("random", env, 5), 3, seed=40))
    assert a == b


def test_a_trained_sb3_checkpoint_acts_as_a_policy(tmp_path):
    from stable_baselines3 import SAC

    env = _env()
    model = SAC("MlpPolicy", env, policy_kwargs={"net_arch": [8]}, learning_starts=16, seed=0)
    model.learn(32)
    path = tmp_path / "sac.zip"
    model.save(path)
    policy = make_policy(str(path), env)
    assert isinstance(policy, CheckpointPolicy) and policy.algorithm == "sac"
    obs, _ = env.reset(seed=0)
    action = policy.act(obs)
    assert action.shape == (2,) and np.all(np.abs(action) <= 1)


def test_unknown_policy_and_missing_checkpoint_are_clear(tmp_path):
    env = _env()
    with pytest.raises(
        ConfigError, match="--policy must be one of heuristic, route-heuristic, random"
    ):
        make_policy("greedy", env)
    with pytest.raises(ConfigError, match="no such checkpoint"):
        make_policy(str(tmp_path / "none.zip"), env)
    bogus = tmp_path / "bogus.zip"
    bogus.write_bytes(b"not a zip")
    with pytest.raises(CheckpointError, match="not a checkpoint"):
        make_policy(str(bogus), env)


def test_cathlog_sim_runs_a_checkpoint_as_cathlog_record_does(tmp_path, capsys):
    import torch
    from stable_baselines3 import SAC

    from cathlog.cli import main

    torch.set_num_threads(1)
    model = SAC("MlpPolicy", _env(), policy_kwargs={"net_arch": [8]}, learning_starts=16, seed=0)
    model.learn(32)
    path = tmp_path / "sac.zip"
    model.save(path)
    argv = ["sim", "--episodes", "1", "--phantom", "tortuous", "--json"]
    assert main([*argv, "--policy", str(path)]) == 0
    assert '"episode": 0' in capsys.readouterr().out
    assert main([*argv, "--policy", str(tmp_path / "missing.zip")]) == 2
    assert "no such checkpoint" in capsys.readouterr().err
    assert main([*argv, "--policy", "greedy"]) == 2
    assert ".zip" in capsys.readouterr().err


def test_the_route_heuristic_steers_from_the_route_fields_alone():
    from cathlog.control.policies import RouteHeuristicPolicy

    with pytest.raises(ConfigError, match="--observation route"):
        RouteHeuristicPolicy(BifurcationNavEnv(phantom="renal", obs_mode="privileged"))
    env = BifurcationNavEnv(phantom="renal", obs_mode="privileged", observation="route")
    policy = make_policy("route-heuristic", env)

    # it keeps the env's configuration, never the env (whose state it could read)
    assert not any(isinstance(v, BifurcationNavEnv) for v in vars(policy).values())
    wins = 0
    for seed in range(4):
        obs, _ = env.reset(seed=7000 + seed)
        policy.reset()
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy.act(obs))
            done = terminated or truncated
        wins += bool(info["is_success"])
    assert wins >= 3  # measured 20/20 on renal (benchmarks/bench_route.py)
