import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import cathlog  # noqa: F401  (registers the env id)
from cathlog import constants as K
from cathlog.errors import ActionError, ConfigError
from cathlog.sim.camera import CameraConfig
from cathlog.sim.env import BifurcationNavEnv, EnvConfig

TINY = CameraConfig(width_px=96, height_px=72)


def _env(**kw):
    """API tests run on ground truth and a tiny camera; image mode is tested below."""
    return BifurcationNavEnv(camera=TINY, obs_mode="privileged", **kw)


def test_gymnasium_env_checker_passes():
    env = gym.make(K.ENV_ID, render_mode="rgb_array", camera=TINY, obs_mode="privileged")
    gym_check_env(env.unwrapped, skip_render_check=False)


def test_sb3_env_checker_passes():
    sb3_check_env(_env(), warn=True)


def test_render_returns_the_camera_frame():
    env = _env(render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (72, 96, 3) and img.dtype == np.uint8
    np.testing.assert_array_equal(img[:, :, 0], env.frame().image)


def _trajectory(seed, render):
    env = _env(render_mode="rgb_array")
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(123)
    out = [obs]
    for _ in range(20):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 2))
        if render:
            env.render()
        out.append(np.append(obs, [r, info[K.INFO_SIM_TIME_S]]))
        if term or trunc:
            break
    return np.concatenate(out)


def test_same_seed_same_trajectory_and_rendering_does_not_change_it():
    a, b, c = _trajectory(7, False), _trajectory(7, True), _trajectory(8, False)
    np.testing.assert_array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_reward_terms_sum_to_the_reward_and_info_has_the_keys():
    env = _env()
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.array([1.0, 0.0]))
    terms = [info[f"reward_{t}"] for t in K.REWARD_TERMS]
    assert reward == pytest.approx(sum(terms))
    for key in ("is_success", "at_bifurcation", "vessel", "tip_px", "contact_force", "sim_time_s"):
        assert key in info
    assert info["reward_progress"] > 0  # a push up the entry vessel is progress
    assert info["sim_time_s"] == pytest.approx(6.0)  # 15 mm at 3 mm/s + 1 s overhead


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf]])
def test_nan_action_is_a_clear_error(bad):
    env = _env()
    env.reset(seed=0)
    with pytest.raises(ActionError, match="finite"):
        env.step(np.array(bad))


def test_wrong_shape_is_a_clear_error_and_out_of_range_is_clipped():
    env = _env()
    env.reset(seed=0)
    with pytest.raises(ActionError, match=r"shape \(2,\)"):
        env.step(np.zeros(3))
    _, _, _, _, info = env.step(np.array([5.0, 0.0]))
    assert info["pushed_mm"] == pytest.approx(15.0)  # clipped to 1.0 x 15 mm


def test_max_steps_truncates_with_the_paper_penalty():
    env = _env()
    env.reset(seed=0)
    for i in range(20):
        _, _, term, trunc, info = env.step(np.array([0.0, 0.1]))  # rotate in place forever
        assert not term
        assert trunc == (i == 19)
    assert info["failure"] == "max_steps" and info["reward_failure"] == -150.0


def test_push_limit_terminates():
    env = _env(push_limit_mm=40.0)
    env.reset(seed=0)
    terminated = False
    for _ in range(6):
        _, _, terminated, _, info = env.step(np.array([1.0, 0.0]) * (-1) ** _)
        if terminated:
            break
    assert terminated and info["failure"] == "push_limit" and info["reward_failure"] == -150.0


def test_success_terminates_with_the_bonus():
    from cathlog.control.policies import HeuristicPolicy

    env = _env()
    policy = HeuristicPolicy(env)
    obs, _ = env.reset(seed=3)
    for _ in range(20):
        obs, _, term, trunc, info = env.step(policy.act(obs))
        if term or trunc:
            break
    assert info["is_success"] and term and not trunc
    assert info["reward_success"] == 100.0
    assert info["target_distance_mm"] <= env.phantom.target.tolerance_mm


def test_out_of_view_terminates():
    # the entry (x = 875 px of 960) lies right of a 700 px bound
    env = _env(view_x_px=(10.0, 700.0))
    env.reset(seed=0)
    _, _, term, _, info = env.step(np.array([0.0, 0.0]))
    assert term and info["failure"] == "out_of_view"


def test_observation_fields_are_documented():
    env = _env()
    obs, _ = env.reset(seed=0)
    assert obs.shape == (len(K.OBS_FIELDS),)
    assert env.observation_space.contains(obs)


def test_bad_config_names_the_field():
    with pytest.raises(ConfigError, match="obs_mode"):
        EnvConfig(obs_mode="pixels")
    with pytest.raises(ConfigError, match="render_mode"):
        BifurcationNavEnv(render_mode="human")


def test_a_step_can_hold_several_moves():
    env = _env()
    env.reset(seed=0)
    env.begin_step()
    t1 = env.move(6.0, 30.0, overhead_s=0.3)
    t2 = env.move(6.0, -30.0, overhead_s=0.3)
    _, _, _, _, info = env.end_step(np.array([0.8, 0.0]))
    assert info["step"] == 1 and info["moves"] == 2
    assert info["sim_time_s"] == pytest.approx(t1 + t2)
    assert info["pushed_mm"] == pytest.approx(12.0)
    assert info["reward_rotation"] == pytest.approx(-0.01 * 60.0)
    np.testing.assert_allclose(info["executed_action"], [0.8, 0.0])
    with pytest.raises(ActionError, match="finite"):
        env.move(float("nan"), 0.0)


# --- image mode (the default): the observation comes from perception ---------------------------


def test_image_mode_is_the_default_and_passes_the_checker():
    env = gym.make(K.ENV_ID, render_mode="rgb_array")
    assert env.unwrapped.config.obs_mode == "image"
    gym_check_env(env.unwrapped, skip_render_check=True)


def test_image_mode_perceives_close_to_the_truth_and_is_deterministic():
    from cathlog.control.policies import HeuristicPolicy

    def run(seed):
        env = BifurcationNavEnv()
        policy = HeuristicPolicy(env)
        obs, info = env.reset(seed=seed)
        out, errors = [obs], []
        for _ in range(6):
            obs, _, term, trunc, info = env.step(policy.act(obs))
            out.append(obs)
            true, seen = info[K.INFO_TRUE_POSE], info[K.INFO_PERCEIVED_POSE]
            errors.append(np.hypot(*np.subtract(true["tip_px"], seen["tip_px"])))
            if term or trunc:
                break
        return np.concatenate(out), errors, info

    a, errors, info = run(2)
    b, _, _ = run(2)
    np.testing.assert_array_equal(a, b)
    assert max(errors) < 5.0, errors
    assert info[K.INFO_PERCEPTION]["ok"] and info[K.INFO_PERCEPTION]["failures"] == 0


def test_image_mode_survives_an_invisible_catheter():
    # a catheter drawn in the lumen's gray cannot be found: failures are counted, not raised
    env = BifurcationNavEnv(camera=CameraConfig(catheter=178.0))
    obs, info = env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([1.0, 0.0]))
    p = info[K.INFO_PERCEPTION]
    assert not p["ok"] and p["failures"] >= 2 and p["reacquisitions"] >= 2
    assert np.isfinite(obs).all()
