"""ExpertInTheLoop: a correction is one transition, marked as an intervention with the policy's
proposed action; other steps are the policy's."""

from __future__ import annotations

import numpy as np
import pytest

from cathlog import constants as K
from cathlog.control import (
    INFO_CORRECTION,
    INFO_EXPERT_IMAGE,
    EILConfig,
    ExpertInTheLoop,
    OracleExpert,
    ground_truth_pose,
    info_junction,
    make_demonstrator,
    zone_junction,
)
from tests.control.worlds import make_env


def _episode(wrapped, policy, seed):
    obs, _ = wrapped.reset(seed=seed)
    policy.reset()
    steps = []
    while True:
        action = policy.act(obs)
        obs, _, terminated, truncated, info = wrapped.step(action)
        steps.append((action, info))
        if terminated or truncated:
            return steps


def test_interventions_carry_the_policy_action_and_the_correction():
    env = make_env()
    wrapped, policy = make_demonstrator(env, pose_source="truth")
    steps = _episode(wrapped, policy, seed=0)
    assert steps[-1][1][K.INFO_IS_SUCCESS]
    corrections = [(a, i) for a, i in steps if i[K.INFO_IS_INTERVENTION]]
    assert corrections and len(corrections) < len(steps)
    for action, info in steps:
        np.testing.assert_array_equal(info[K.INFO_POLICY_ACTION], action)
        if not info[K.INFO_IS_INTERVENTION]:
            assert info[K.INFO_SOURCE] == K.SOURCE_POLICY
            assert INFO_CORRECTION not in info
            continue
        assert info[K.INFO_SOURCE] == K.SOURCE_FUZZY
        record = info[INFO_CORRECTION]
        s = record["summary"]
        assert s["success"] and record["entered_intended"]
        assert len(record["steps"]) == s["iterations"]
        # one transition: every fuzzy move plus the entry push
        assert info["moves"] == s["iterations"] + 1
        c = env.config
        expected = np.clip(
            [
                (s["translation_mm"] + record["push_mm"]) / c.max_translation_mm,
                s["rotation_deg"] / c.max_rotation_deg,
            ],
            -1.0,
            1.0,
        )
        np.testing.assert_allclose(info["executed_action"], expected, atol=1e-6)
        assert info[INFO_EXPERT_IMAGE].shape == (144, 192)


def test_each_junction_is_corrected_at_most_max_attempts_times():
    env = make_env()
    wrapped, policy = make_demonstrator(env, pose_source="truth", eil=EILConfig(max_attempts=1))
    for seed in range(3):
        _episode(wrapped, policy, seed)
        keys = [c["junction"]["key"] for c in wrapped.corrections]
        assert len(keys) == len(set(keys)) > 0
        assert all(c["episode"] == seed for c in wrapped.corrections)


def test_no_junction_means_plain_policy_steps():
    env = make_env()
    wrapped = ExpertInTheLoop(
        env,
        OracleExpert(pose_source=ground_truth_pose),
        pose_source=ground_truth_pose,
        detect=lambda env, info: None,
    )
    wrapped.reset(seed=0)
    for _ in range(3):
        action = np.array([0.5, 0.1], np.float32)
        _, _, _, _, info = wrapped.step(action)
        assert not info[K.INFO_IS_INTERVENTION] and info[K.INFO_SOURCE] == K.SOURCE_POLICY
        np.testing.assert_allclose(info["executed_action"], action)


def test_detectors_follow_the_zone_and_the_info_flag(tiny_env):
    tiny_env.reset(seed=0)
    assert zone_junction(tiny_env, {}) is None  # 35 mm before the first junction
    assert info_junction(tiny_env, {K.INFO_AT_BIFURCATION: False}) is None
    j = info_junction(tiny_env, {K.INFO_AT_BIFURCATION: True})
    assert j.key == "iliac_r@50.8mm" and j.vessel == "iliac_r"
    assert j.arc_mm == pytest.approx(tiny_env.phantom.branches["iliac_r"][0][0])
