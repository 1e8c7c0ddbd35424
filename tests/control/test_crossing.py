"""MeasureCrossings: the deviation from the oracle's pose at each junction crossing."""

from __future__ import annotations

import numpy as np
import pytest

from cathlog import constants as K
from cathlog.control import ExpertInTheLoop, ground_truth_pose
from cathlog.control.crossing import CrossingConfig, MeasureCrossings, parse_event
from cathlog.control.eil import zone_junction
from cathlog.control.policies import HeuristicPolicy, RandomPolicy
from cathlog.errors import ConfigError
from tests.control.worlds import make_env


def _episodes(env, policy, seeds) -> list[dict]:
    infos = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        policy.reset()
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy.act(obs))
            infos.append(info)
            done = terminated or truncated
    return infos


def _crossings(infos) -> list[dict]:
    return [c for i in infos for c in i.get(K.INFO_CROSSINGS, ())]


def test_parse_event_reads_the_simulators_spelling():
    assert parse_event("aorta@27.2mm->renal_l") == ("aorta", 27.2, "renal_l")
    assert parse_event("iliac_r@50.8mm->iliac_r") == ("iliac_r", 50.8, "iliac_r")
    assert parse_event("nonsense") is None


def test_bad_config_names_the_field():
    with pytest.raises(ConfigError, match=r"compare_at.*'halfway'"):
        CrossingConfig(compare_at="halfway")
    with pytest.raises(ConfigError, match="designated_mm"):
        CrossingConfig(designated_mm=-1.0)


@pytest.mark.parametrize("policy", ["heuristic", "random"])
def test_measuring_changes_nothing_of_the_run(policy):
    def run(wrap: bool):
        env = make_env()
        acting = MeasureCrossings(env) if wrap else env
        pol = HeuristicPolicy(env) if policy == "heuristic" else RandomPolicy(3)
        return _episodes(acting, pol, seeds=range(4))

    bare, measured = run(False), run(True)
    assert len(bare) == len(measured)
    for a, b in zip(bare, measured, strict=True):
        assert a[K.INFO_TIP_PX].tolist() == b[K.INFO_TIP_PX].tolist()
        assert a["branch_events"] == b["branch_events"]
        assert (a["episode_return"], a[K.INFO_SIM_TIME_S]) == (b["episode_return"], b["sim_time_s"])
    assert _crossings(measured) and not _crossings(bare)


def test_corrections_are_not_disturbed_either():
    """The expert's correction loop draws from the env's generator: measuring must not."""

    def run(wrap: bool):
        env = make_env()
        eil = ExpertInTheLoop(env, detect=zone_junction, pose_source=ground_truth_pose)
        acting = MeasureCrossings(eil) if wrap else eil
        return _episodes(acting, RandomPolicy(5), seeds=range(3))

    bare, measured = run(False), run(True)
    assert [i[K.INFO_TIP_PX].tolist() for i in bare] == [
        i[K.INFO_TIP_PX].tolist() for i in measured
    ]
    assert any(K.INFO_CORRECTION in i for i in measured)


def test_the_heuristic_matches_the_oracle_and_random_actions_do_not():
    """The heuristic plans the bend with the oracle's own planner: at the designated point its
    pose is the oracle's within a pixel; random actions are tens of pixels off."""
    env = make_env()
    heuristic = _crossings(_episodes(MeasureCrossings(env), HeuristicPolicy(env), range(4)))
    random = _crossings(_episodes(MeasureCrossings(make_env()), RandomPolicy(1), range(12)))
    assert len(heuristic) >= 8 and len(random) >= 3
    h = np.array([abs(c["e_trans_px"]) + abs(c["e_rot_px"]) for c in heuristic])
    r = np.array([abs(c["e_trans_px"]) + abs(c["e_rot_px"]) for c in random])
    assert np.median(h) < 1.0 < 3.0 < np.median(r)
    assert all(c["intended"] for c in heuristic)
    for c in heuristic + random:
        assert c["e_rot_px"] == pytest.approx(
            c["target"]["bend_offset_px"] - c["actual"]["bend_offset_px"]
        )
        # the paper's E<->e map: 90 deg over D_max
        assert c["e_rot_deg"] == pytest.approx(c["e_rot_px"] * 90.0 / c["d_max_px"])
        assert c["bifurcation"].startswith(c["bifurcation"].split("@")[0] + "@")


def test_last_state_compares_the_pose_the_crossing_step_started_from():
    env = make_env()
    measured = MeasureCrossings(env, CrossingConfig(compare_at="last_state"))
    infos = _episodes(measured, HeuristicPolicy(env), range(3))
    crossings = _crossings(infos)
    assert crossings and all(c["compare_at"] == "last_state" for c in crossings)
    # the heuristic stops short of each junction (3 mm) and turns there before pushing through,
    # so the state before the crossing is behind the designated point
    assert np.median([abs(c["e_trans_px"]) for c in crossings]) > 2.0


def test_same_seed_same_measures():
    def run():
        env = make_env()
        return _crossings(_episodes(MeasureCrossings(env), RandomPolicy(2), range(6)))

    assert run() == run()


def test_a_converged_correction_is_measured_about_its_own_final_error():
    """With the expert correcting at each junction, the crossing error at the designated
    point is close to what the correction left (both in px; truth poses here)."""
    env = make_env()
    eil = ExpertInTheLoop(env, detect=zone_junction, pose_source=ground_truth_pose)
    measured = MeasureCrossings(eil)

    class Push:
        def reset(self):
            pass

        def act(self, obs):
            return np.array([0.3, 0.0], np.float32)

    infos = _episodes(measured, Push(), range(3))
    pairs = [
        (i[K.INFO_CORRECTION], c)
        for i in infos
        if K.INFO_CORRECTION in i and i[K.INFO_CORRECTION]["summary"]["success"]
        for c in i.get(K.INFO_CROSSINGS, ())
        if c["bifurcation"] == i[K.INFO_CORRECTION]["junction"]["key"]
    ]
    assert len(pairs) >= 3
    for correction, crossing in pairs:
        assert crossing["source"] == K.SOURCE_FUZZY
        left = abs(correction["summary"]["e_trans_px"])
        assert abs(crossing["e_trans_px"]) == pytest.approx(left, abs=1.5)


def test_recorded_into_the_episode_summary(tmp_path):
    from cathlog.record import reader
    from cathlog.record.wrapper import RecordEpisodes
    from cathlog.record.writer import Recorder

    env = make_env()
    path = tmp_path / "run.mcap"
    with Recorder(path, background=False) as rec:
        infos = _episodes(RecordEpisodes(MeasureCrossings(env), rec), RandomPolicy(1), range(12))
    want = _crossings(infos)
    errors = [e for row in reader.read_episodes(path).bifurcation_errors for e in row]
    assert [e["kind"] for e in errors] == ["crossing"] * len(want)
    assert [e["bifurcation"] for e in errors] == [c["bifurcation"] for c in want]
    assert [e["e_rot_px"] for e in errors] == pytest.approx([c["e_rot_px"] for c in want])
    assert [e["entered"] for e in errors] == [c["entered"] for c in want]
    steps = reader.read_steps(path)
    for e in errors:  # the step it happened in
        assert (steps.step == e["step"]).any()


def test_the_cached_designated_pose_is_the_one_the_oracle_computes():
    def run(cache: bool):
        env = make_env()
        measured = MeasureCrossings(env, CrossingConfig(cache=cache))
        return _crossings(_episodes(measured, RandomPolicy(4), range(10))), measured

    cached, wrapper = run(True)
    fresh, _ = run(False)
    assert cached == fresh and len(wrapper._targets) < len(cached)
    assert not CrossingConfig(pose="vision").cacheable
    from cathlog.control.expert import OracleConfig

    assert not CrossingConfig(oracle=OracleConfig(d_noise_px=1.0)).cacheable
