"""Experts: the oracle's pose image and extraction, its noise, the replay of recorded targets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cathlog.control import (
    ExpertTarget,
    Junction,
    OracleConfig,
    OracleExpert,
    ReplayExpert,
    ground_truth_pose,
    make_demonstrator,
    make_pose_source,
)
from cathlog.control.eil import zone_junction
from cathlog.control.rollout import run_episode
from cathlog.errors import ConfigError
from tests.control.worlds import drive_to_zone, make_env


@pytest.mark.parametrize("phantom", ["renal", "arch", "tortuous"])
def test_oracle_pose_from_its_image_agrees_with_ground_truth(phantom):
    env = make_env(phantom, camera=None)  # the default 960x720 camera: vision's home ground
    expert = OracleExpert(pose_source=make_pose_source("vision", env, track=False))
    for seed in (0, 1):
        drive_to_zone(env, seed)
        expert.reset(seed)
        before = env.sim.state.depth, env.sim.state.tip_angle
        target = expert.target(env, zone_junction(env, {}))
        assert (env.sim.state.depth, env.sim.state.tip_angle) == before  # a copy was posed
        assert target.image.shape == (720, 960) and target.image.dtype == np.uint8
        assert target.meta["extracted"]
        assert abs(target.d_target_px - target.meta["true_d_px"]) < 4.0
        assert np.hypot(*(target.p_target_px - target.meta["true_tip_px"])) < 4.0


def test_oracle_targets_the_route_daughter_before_the_junction(tiny_env):
    drive_to_zone(tiny_env, 0)
    junction = zone_junction(tiny_env, {})
    expert = OracleExpert(pose_source=ground_truth_pose)
    expert.reset(0)
    target = expert.target(tiny_env, junction)
    route = tiny_env.phantom.route()
    assert target.daughter == route[route.index(tiny_env.sim.tip_vessel) + 1]
    assert target.junction == junction.key
    c = expert.config
    assert target.push_mm == pytest.approx(c.clearance_mm + c.past_mm)
    assert target.meta["depth_mm"] == pytest.approx(
        tiny_env.sim.state.depth + junction.arc_mm - c.clearance_mm - tiny_env.sim.tip_arc
    )


def test_oracle_noise_and_bias_are_applied_and_seeded(tiny_env):
    drive_to_zone(tiny_env, 0)
    junction = zone_junction(tiny_env, {})

    def target(config, seed):
        expert = OracleExpert(
            config, pose_source=ground_truth_pose, rng=np.random.default_rng(seed)
        )
        expert.reset(0)
        return expert.target(tiny_env, junction)

    exact = target(OracleConfig(), 0)
    assert exact.d_target_px == pytest.approx(exact.meta["true_d_px"])
    biased = target(OracleConfig(d_bias_px=5.0, p_bias_px=(3.0, -2.0)), 0)
    assert biased.d_target_px - exact.d_target_px == pytest.approx(5.0)
    np.testing.assert_allclose(biased.p_target_px - exact.p_target_px, [3.0, -2.0], atol=1e-9)
    noisy = [target(OracleConfig(d_noise_px=2.0, p_noise_px=2.0), s) for s in (1, 1, 2)]
    assert noisy[0].d_target_px == noisy[1].d_target_px != noisy[2].d_target_px


def test_oracle_declines_far_from_the_junction_and_off_the_route(tiny_env):
    tiny_env.reset(seed=0)
    expert = OracleExpert(pose_source=ground_truth_pose)
    expert.reset(0)
    arc = tiny_env.sim.tip_arc + tiny_env.next_branch_mm()
    far = Junction("iliac_r@50.8mm", "iliac_r", arc, (0.0, 0.0))
    assert expert.target(tiny_env, far) is None  # 35 mm ahead: not yet
    unknown = Junction("image-only", "", math.nan, (0.0, 0.0))
    assert expert.target(tiny_env, unknown) is None


def _recorded_corrections(seed: int):
    env = make_env()
    wrapped, policy = make_demonstrator(env, pose_source="truth")
    records = []

    def keep(info):
        if info.get("is_intervention"):
            records.append(info["correction"])

    run_episode(wrapped, policy, 0, seed, on_step=keep)
    return env, records


def test_replay_expert_returns_recorded_targets():
    env, records = _recorded_corrections(seed=4)
    assert records
    replay = ReplayExpert(records)
    assert len(replay) == len({r["target"]["junction"] for r in records})
    replay.reset(0)
    for record in records:
        key = record["junction"]["key"]
        got = replay.target(env, Junction(key, "", math.nan, (0.0, 0.0)))
        assert got.source == "replay"
        assert got.d_target_px == pytest.approx(record["target"]["d_target_px"])
        np.testing.assert_allclose(got.p_target_px, record["target"]["p_target_px"])
        assert got.push_mm == pytest.approx(record["target"]["push_mm"])
    replay.reset(1)  # another episode: nothing recorded for it
    assert replay.target(env, Junction(records[0]["junction"]["key"], "", 0.0, (0, 0))) is None


def test_replay_expert_drives_the_same_episode_again():
    _, records = _recorded_corrections(seed=4)
    replay_env, policy = make_demonstrator(
        make_env(), expert=ReplayExpert(records), pose_source="truth"
    )
    result = run_episode(replay_env, policy, 0, 4)
    assert result.success
    assert [c["target"]["d_target_px"] for c in replay_env.corrections] == [
        r["target"]["d_target_px"] for r in records
    ]


def test_replay_record_forms_and_errors():
    target = ExpertTarget("aorta@27.2mm", 12.0, np.array([10.0, 20.0]), daughter="renal_l")
    flat = {"episode": 3, **target.to_dict()}
    for records in ([flat], [(3, target)], [{"episode": 3, "target": target.to_dict()}]):
        replay = ReplayExpert(records)
        replay.reset(3)
        got = replay.target(None, Junction("aorta@27.2mm", "aorta", 27.25, (0, 0)))
        assert got.d_target_px == 12.0 and got.daughter == "renal_l"
    with pytest.raises(ConfigError, match="junction"):
        ReplayExpert([{"episode": 0, "d_target_px": 1.0}])
    with pytest.raises(ConfigError, match="episode"):
        ReplayExpert(["not a record"])
