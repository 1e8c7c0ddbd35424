"""The correction loop (Algorithm 1, lines 7-13): converges, fails cleanly, records everything."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cathlog.control import (
    CorrectionConfig,
    CorrectionLoop,
    OracleExpert,
    PoseReading,
    ground_truth_pose,
    render_pose,
    rotation_error_deg,
    translation_error_px,
)
from cathlog.control.correction import REASON_MAX_ITERATIONS, REASON_PERCEPTION
from cathlog.control.eil import zone_junction
from cathlog.errors import ConfigError
from tests.control.worlds import drive_to_zone


def _oracle_target(env):
    expert = OracleExpert(pose_source=ground_truth_pose, rng=np.random.default_rng(0))
    expert.reset(0)
    junction = zone_junction(env, {})
    assert junction is not None
    return expert.target(env, junction)


def _run(env, d, p, config=None, source=ground_truth_pose):
    loop = CorrectionLoop(config, pose_source=source)
    env.begin_step()
    result = loop.run(env, d, p)
    env.end_step(np.zeros(2, np.float32))
    return result


def test_rotation_error_mappings_known_answers():
    # linear: the paper's (E_max - E) x 90 / E_max applied to both offsets
    assert rotation_error_deg(30.0, 0.0, 30.0, "linear") == pytest.approx(90.0)
    assert rotation_error_deg(-30.0, 30.0, 30.0, "linear") == pytest.approx(-180.0)
    # arccos: the angle between bend orientations, G(D) = arccos(D / D_max)
    half = 30.0 * math.cos(math.radians(60.0))
    assert rotation_error_deg(30.0, half, 30.0, "arccos") == pytest.approx(60.0)
    # both say "D must grow" with a positive sign
    assert rotation_error_deg(10.0, 5.0, 30.0, "arccos") > 0


def test_translation_error_sign_follows_the_shaft_axis():
    reading = PoseReading(
        ok=True,
        tip_px=np.array([100.0, 100.0]),
        bend_offset_px=0.0,
        heading=np.array([0.0, 1.0]),
        shaft_dir=np.array([0.0, 1.0]),  # pointing up the image: rows decrease
    )
    assert translation_error_px(np.array([100.0, 90.0]), reading) == pytest.approx(10.0)
    assert translation_error_px(np.array([100.0, 110.0]), reading) == pytest.approx(-10.0)
    assert translation_error_px(np.array([103.0, 96.0]), reading, "axial") == pytest.approx(4.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_loop_converges_on_a_reachable_target(tiny_env, seed):
    drive_to_zone(tiny_env, seed)
    target = _oracle_target(tiny_env)
    cfg = CorrectionConfig()
    result = _run(tiny_env, target.d_target_px, target.p_target_px, cfg)
    s = result.summary
    assert s.success and s.reason == "converged"
    assert abs(s.e_rot_deg) <= cfg.eps_rot_deg
    assert abs(s.e_trans_cm) <= cfg.eps_trans_cm
    assert 1 <= s.iterations == len(result.steps) <= cfg.max_iterations


def test_unreachable_targets_fail_after_max_iterations(tiny_env):
    drive_to_zone(tiny_env, 0)
    d_max = tiny_env.config.catheter.max_offset_mm / tiny_env.camera.spec.mm_per_px
    tip = tiny_env.frame().tip_px
    cfg = CorrectionConfig(max_iterations=8)
    # a bend offset the catheter cannot show, and a tip pixel off to the side of every vessel
    for d, p in ((3.0 * d_max, tip), (0.0, tip + np.array([0.0, 60.0]))):
        result = _run(tiny_env, d, p, cfg)
        assert not result.summary.success
        assert result.summary.reason == REASON_MAX_ITERATIONS
        assert result.summary.iterations == len(result.steps) == 8


def test_wrong_initial_rotation_sign_is_flipped_by_the_probe(tiny_env):
    drive_to_zone(tiny_env, 0)
    sim = tiny_env.sim
    # bend towards the camera (D ~ 0); the target is the same depth with the bend fully left
    # (θ = 0): a positive base rotation makes D shrink, so the +1 hypothesis is wrong
    goal = render_pose(tiny_env, sim.state.depth, 0.0, np.random.default_rng(0))
    sim.state.base_angle = sim.state.tip_angle = math.radians(90.0)
    sim._pose = None
    tiny_env._frame = None
    cfg = CorrectionConfig(initial_rotation_sign=1, probe_tol_px=0.5)
    result = _run(tiny_env, goal.bend_offset_px, goal.tip_px, cfg)
    assert result.summary.flips >= 1
    assert result.steps[0].flipped
    assert result.summary.success


def test_iteration_records_are_complete(tiny_env):
    drive_to_zone(tiny_env, 3)
    target = _oracle_target(tiny_env)
    result = _run(tiny_env, target.d_target_px, target.p_target_px)
    record = json.loads(json.dumps(result.to_dict()))  # plain values only
    assert record["summary"]["iterations"] == len(record["steps"]) > 0
    times = [s["sim_time_s"] for s in record["steps"]]
    assert times == sorted(times) and times[0] > 0
    for k, step in enumerate(record["steps"]):
        assert step["iteration"] == k
        assert step["pose_after"]["ok"]
        assert len(step["fuzzy"]["rule_activation"]) == 25
        assert step["fuzzy"]["translation_mm"] == pytest.approx(step["translation_mm"])
        assert abs(step["rotation_deg"]) == pytest.approx(abs(step["fuzzy"]["rotation_deg"]))
        assert step["move_time_s"] > 0
    total = sum(s["translation_mm"] for s in record["steps"])
    assert record["summary"]["translation_mm"] == pytest.approx(total)


def test_lost_perception_ends_the_loop(tiny_env):
    drive_to_zone(tiny_env, 0)
    calls = []

    def blind(frame):
        calls.append(frame)
        return PoseReading(ok=False, failure="no_catheter")

    result = _run(tiny_env, 0.0, np.zeros(2), CorrectionConfig(reacquire=2), source=blind)
    assert result.summary.reason == REASON_PERCEPTION and not result.summary.success
    assert result.steps == [] and len(calls) == 3  # the frame and two re-acquisitions


def test_config_errors_name_the_field():
    with pytest.raises(ConfigError, match="rot_mapping"):
        CorrectionConfig(rot_mapping="cubic")
    with pytest.raises(ConfigError, match="max_iterations"):
        CorrectionConfig(max_iterations=0)
