"""The route observation: 22 fields, planned once per anatomy, and the paper's 12 unchanged."""

from __future__ import annotations

import numpy as np
import pytest

from cathlog import constants as K
from cathlog.control.policies import route_exit_mm
from cathlog.errors import ConfigError
from cathlog.sim.camera import CameraConfig
from cathlog.sim.env import BifurcationNavEnv, EnvConfig

TINY = CameraConfig(width_px=192, height_px=144)
FIELD = {name: i for i, name in enumerate(K.ROUTE_OBS_NAMES)}


def test_the_default_observation_is_the_papers_twelve_fields():
    env = BifurcationNavEnv(phantom="renal", obs_mode="privileged", camera=TINY)
    assert env.config.observation == K.OBS_PAPER12
    assert env.observation_space.shape == (12,) and env.obs_names == K.OBS_NAMES
    route = BifurcationNavEnv(
        phantom="renal", obs_mode="privileged", camera=TINY, observation="route"
    )
    assert route.observation_space.shape == (22,) and route.obs_names[:12] == K.OBS_NAMES
    a, _ = env.reset(seed=3)
    b, _ = route.reset(seed=3)
    np.testing.assert_array_equal(a, b[:12])  # the first twelve are the paper's, as before
    assert K.obs_version_of(route.obs_names) == "route"
    with pytest.raises(ConfigError, match="observation must be one of 'paper12', 'route'"):
        EnvConfig(observation="route2")


def test_route_fields_see_a_wrong_branch_and_the_way_back():
    # pushed straight at the renal phantom's first fork, the tip takes the left iliac (seed
    # 1): off the route, and the next junction is the one it left the route at
    env = BifurcationNavEnv(phantom="renal", obs_mode="privileged", observation="route")
    obs, _ = env.reset(seed=1)
    assert obs[FIELD["route_off"]] == 0.0 and 0 < obs[FIELD["route_junction"]] < 1
    assert env.observation_space.contains(obs)
    offs = []
    for _ in range(5):
        obs, *_ = env.step(np.array([1.0, 0.0], np.float32))
        offs.append(float(obs[FIELD["route_off"]]))
        exit_mm = route_exit_mm(env)  # on a route vessel, before the route leaves it
        in_route = env.sim.tip_vessel in env.phantom.route() and (
            exit_mm is None or env.sim.tip_arc <= exit_mm
        )
        assert (obs[FIELD["route_off"]] == 0.0) == in_route, env.sim.tip_vessel
    assert max(offs) > 0.2  # ~ 10 mm into the wrong iliac
    assert obs[FIELD["route_junction"]] == pytest.approx(obs[FIELD["route_off"]])
    # the route turns at that fork, and the other way (the left iliac) lies on the other side
    turn = np.arctan2(obs[FIELD["route_turn_sin"]], obs[FIELD["route_turn_cos"]])
    other = np.arctan2(obs[FIELD["route_other_sin"]], obs[FIELD["route_other_cos"]])
    assert abs(turn - other) > np.radians(30)


def test_image_mode_plans_the_route_once_per_anatomy_on_the_roadmap():
    env = BifurcationNavEnv(phantom="family:renal?pool=2&seed=40", observation="route")
    seen = {}
    for seed in range(4):  # two anatomies, each twice
        obs, _ = env.reset(seed=seed)
        jmap = env.perceiver.junction_map
        plan = env._route_plan
        assert plan is not None and plan.junction_map is jmap
        assert seen.setdefault(env.generated.seed, plan) is plan  # the same plan, not re-planned
        assert len(jmap.routes) == 1
        assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
        # planned in the image: its junctions are the roadmap's, not the phantom's branch points
        assert len(plan.route.junction_arc_px) >= 1
        assert np.all(plan.route.allowance_px > 0)
    assert len(seen) == 2


def test_bend_side_in_image_mode_comes_from_the_encoder_and_the_perceived_offset():
    env = BifurcationNavEnv(phantom="renal", observation="route")
    obs, _ = env.reset(seed=2)
    assert obs[FIELD["bend_side"]] == 0.0  # nothing to fit yet
    sides = []
    for _ in range(6):  # turn the bend round, in place: the fit sees D vary with the encoder
        obs, *_ = env.step(np.array([0.0, 0.5], np.float32))
        sides.append(int(obs[FIELD["bend_side"]]))
    truth = int(np.sign(np.sin(env.sim.state.tip_angle)))
    assert sides[-1] == truth and truth != 0
