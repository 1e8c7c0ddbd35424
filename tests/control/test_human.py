"""The human expert, played by a script through injected text streams."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

from cathlog.control import HumanExpert, ground_truth_pose, run_human_episode
from cathlog.control.eil import zone_junction
from tests.control.worlds import drive_to_zone, make_env


def _ask(env, answers: str, tmp_path):
    out = io.StringIO()
    expert = HumanExpert(
        input=io.StringIO(answers), output=out, image_dir=tmp_path, pose_source=ground_truth_pose
    )
    expert.reset(0)
    return expert.target(env, zone_junction(env, {})), out.getvalue()


def test_candidate_by_number(tiny_env, tmp_path):
    drive_to_zone(tiny_env, 0)
    target, text = _ask(tiny_env, "2\n", tmp_path)
    assert "Current frame:" in text and "  6: D =" in text
    assert (tmp_path / "ep000_iliac_r_50.8mm_current.png").exists()
    assert len(list(tmp_path.glob("*_candidate*.png"))) == 6
    # candidate 2 is the bend turned by 60 deg, just before the junction
    line = next(s for s in text.splitlines() if s.startswith("  2: D ="))
    assert f"{target.d_target_px:+6.1f}" in line
    assert target.source == "human" and target.daughter in ("aorta", "iliac_l")
    assert target.push_mm == pytest.approx(4.0)


def test_typed_pose_after_a_bad_answer(tiny_env, tmp_path):
    drive_to_zone(tiny_env, 0)
    target, text = _ask(tiny_env, "hello\n9\n12.5 100 80 3\n", tmp_path)
    assert "cannot read 'hello'" in text and "no candidate 9" in text
    assert target.d_target_px == 12.5 and target.push_mm == 3.0
    np.testing.assert_array_equal(target.p_target_px, [100.0, 80.0])
    assert target.daughter == ""  # a typed pose says nothing about the branch


def test_bend_only_keeps_the_tip(tiny_env, tmp_path):
    drive_to_zone(tiny_env, 0)
    target, _ = _ask(tiny_env, "-7\n", tmp_path)
    np.testing.assert_allclose(target.p_target_px, tiny_env.frame().tip_px)


@pytest.mark.parametrize("answers", ["s\n", "", "x\ny\nz\n"])
def test_skip_end_of_input_and_giving_up(tiny_env, tmp_path, answers):
    drive_to_zone(tiny_env, 0)
    target, text = _ask(tiny_env, answers, tmp_path)
    assert target is None and "skip" in text


def test_a_person_can_run_a_whole_episode(tmp_path):
    env = make_env()
    out = io.StringIO()
    # at every junction pick the candidate the listing says enters the route's next vessel
    route = env.phantom.route()

    class Person(io.StringIO):
        def readline(self, *args):
            listing = out.getvalue().split("Bifurcation")[-1]
            for line in listing.splitlines():
                if line.startswith("  ") and "enters" in line:
                    number, way = line.split(":")[0].strip(), line.split("enters ")[1].split()[0]
                    if way in route:
                        return number + "\n"
            return "s\n"

    result = run_human_episode(env, seed=2, input=Person(), output=out, image_dir=tmp_path)
    text = out.getvalue()
    assert result.success, text
    assert "correction converged" in text and "iteration 1:" in text
    assert "reached the target" in text
    assert list(tmp_path.glob("*_final.png"))
    assert math.isfinite(result.sim_time_s)
