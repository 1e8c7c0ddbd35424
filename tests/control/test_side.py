"""Out-of-plane targets: the expert's side of the image plane and the robot's encoder."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

from cathlog.control import (
    BendSideEstimator,
    CorrectionConfig,
    CorrectionLoop,
    HumanExpert,
    OracleExpert,
    ground_truth_pose,
    make_demonstrator,
    render_pose,
)
from cathlog.control.eil import zone_junction
from cathlog.control.rollout import run_episode
from cathlog.errors import ConfigError
from tests.control.worlds import drive_to_zone, make_env


def test_the_estimator_recovers_the_bend_angle_from_encoder_and_offsets():
    # D = A cos(θ) with θ = φ - 40 deg; a dead band the model knows
    est = BendSideEstimator(backlash_deg=0.0, lag=1.0, min_span_deg=10.0)
    est.start(0.0)
    amplitude, offset = 28.0, 40.0
    est.observe(amplitude * math.cos(math.radians(0.0 - offset)))
    assert est.fit() is None and est.side(10.0) == 0  # one sample cannot tell the side
    for enc in (15.0, 30.0):
        est.moved(enc)
        est.observe(amplitude * math.cos(math.radians(enc - offset)))
    theta, a = est.fit()
    assert theta == pytest.approx(30.0 - offset, abs=1e-6)
    assert a == pytest.approx(amplitude)
    assert est.side(10.0) == 0  # θ = -10 deg: within the dead zone of the image plane
    est.moved(-60.0)
    est.observe(amplitude * math.cos(math.radians(-60.0 - offset)))
    assert est.side(10.0) == -1  # θ = -100 deg: away from the camera


def test_the_estimator_models_the_dead_band():
    est = BendSideEstimator(backlash_deg=8.0, lag=0.5)
    est.start(0.0)
    est.moved(3.0)  # inside the play
    assert est.tip == 0.0
    est.moved(14.0)  # goal 10, half of it
    assert est.tip == pytest.approx(5.0)


def _mirror_start(env, theta_deg: float):
    """The tip just before the carotid bifurcation with the bend at θ; the target pose is
    the same depth with the bend mirrored (-θ): the same D in the image."""
    drive_to_zone(env, 0, stop_mm=2.0)
    sim = env.sim
    goal = render_pose(env, sim.state.depth, math.radians(-theta_deg), np.random.default_rng(0))
    sim.state.base_angle = sim.state.tip_angle = math.radians(theta_deg)
    sim._pose = None
    env._frame = None
    return goal


@pytest.mark.parametrize("side", [-1, 0])
def test_the_loop_turns_the_bend_to_the_experts_side(side):
    env = make_env("carotid", camera=None)
    goal = _mirror_start(env, 100.0)  # leaning towards the camera; the target leans away
    loop = CorrectionLoop(pose_source=ground_truth_pose)
    env.begin_step()
    result = loop.run(env, goal.bend_offset_px, goal.tip_px, side=side)
    env.end_step(np.zeros(2, np.float32))
    s = result.summary
    assert s.success
    lean = math.sin(env.sim.state.tip_angle)
    if side == 0:  # the plain loop: the mirror image looks the same and is accepted
        assert lean > 0.5
    else:
        assert lean < -0.5 and s.side == -1 and s.side_final == -1
        assert s.iterations > 3  # it had to turn through the image plane
        assert s.encoder_final_deg != s.encoder_start_deg
        assert [st.encoder_deg for st in result.steps][-1] == pytest.approx(s.encoder_final_deg)
        assert result.steps[-1].side_estimate == -1


def test_the_oracle_gives_the_side_where_no_mirror_proof_pose_exists():
    env = make_env("carotid")
    drive_to_zone(env, 0)
    expert = OracleExpert(pose_source=ground_truth_pose, rng=np.random.default_rng(0))
    expert.reset(0)
    target = expert.target(env, zone_junction(env, {}))
    assert target.daughter == "ica" and not target.meta["mirror_safe"]
    assert target.side == -1  # the internal carotid leaves away from the camera
    assert target.to_dict()["side"] == -1
    renal = make_env("renal")
    drive_to_zone(renal, 0)
    expert.reset(0)
    assert expert.target(renal, zone_junction(renal, {})).side == 0  # mirror-proof: either


def test_the_demonstrator_enters_the_out_of_plane_daughter():
    env = make_env("carotid")
    wrapped, policy = make_demonstrator(env, pose_source="truth")
    results = [run_episode(wrapped, policy, i, i) for i in range(6)]
    assert all(r.success for r in results)


def _human(env, answers: str, tmp_path):
    out = io.StringIO()
    expert = HumanExpert(
        input=io.StringIO(answers), output=out, image_dir=tmp_path, pose_source=ground_truth_pose
    )
    expert.reset(0)
    return expert.target(env, zone_junction(env, {})), out.getvalue()


def test_a_person_is_asked_for_the_side_only_where_it_matters(tmp_path):
    env = make_env("carotid")
    drive_to_zone(env, 0)
    target, text = _human(env, "0 100 50\nx\na\n", tmp_path)
    assert "towards the camera (t), away from it (a)" in text and "cannot read 'x'" in text
    assert target.side == -1
    target, text = _human(env, "4\n", tmp_path)  # candidate 4: the bend at 180 deg, in plane
    assert "away from it (a)" not in text and target.side == 0
    target, text = _human(env, "5\n", tmp_path)  # candidate 5: 240 deg, leaning away
    assert "leans away from the camera" in text and target.side == -1
    renal = make_env("renal")
    drive_to_zone(renal, 0)
    target, text = _human(renal, "12.5 100 80\n", tmp_path)
    assert "away from it (a)" not in text and target.side == 0


def test_a_bad_side_is_refused():
    env = make_env("carotid")
    drive_to_zone(env, 0)
    env.begin_step()
    with pytest.raises(ConfigError, match="side"):
        CorrectionLoop(pose_source=ground_truth_pose).run(env, 0.0, np.zeros(2), side=2)
    with pytest.raises(ConfigError, match="side_window"):
        CorrectionConfig(side_window=1)
