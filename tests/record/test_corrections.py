"""Expert corrections and their fuzzy iterations, recorded by the wrapper and read back."""

import numpy as np

from cathlog import constants as K
from cathlog.control.demonstrator import make_demonstrator
from cathlog.control.rollout import run_episode
from cathlog.record import reader
from cathlog.record.wrapper import RecordEpisodes
from cathlog.record.writer import Recorder
from cathlog.sim.camera import CameraConfig
from cathlog.sim.env import BifurcationNavEnv


def test_a_demonstrator_episode_records_every_correction_and_fuzzy_iteration(tmp_path):
    env = BifurcationNavEnv(camera=CameraConfig(width_px=192, height_px=144), obs_mode="privileged")
    acting, policy = make_demonstrator(env, pose_source="truth")
    seen = []

    class Spy(RecordEpisodes):
        def step(self, action):
            out = super().step(action)
            if K.INFO_CORRECTION in out[4]:
                seen.append(out[4][K.INFO_CORRECTION])
            return out

    path = tmp_path / "run.mcap"
    with Recorder(path) as recorder:
        result = run_episode(Spy(acting, recorder, frame_every=0), policy, 0, seed=1)
    assert result.success and len(seen) >= 2

    corrections = reader.read_corrections(path)
    fuzzy = reader.read_fuzzy(path)
    steps = reader.read_steps(path)
    episodes = reader.read_episodes(path)
    assert len(corrections) == len(seen)
    assert list(corrections["iterations"]) == [c["summary"]["iterations"] for c in seen]
    assert len(fuzzy) == sum(c["summary"]["iterations"] for c in seen)
    # memberships of a triangular partition sum to one; activations are within [0, 1]
    mu = fuzzy[[c for c in fuzzy.columns if c.startswith("membership_trans.")]].to_numpy()
    np.testing.assert_allclose(mu.sum(axis=1), 1.0, atol=1e-9)
    # the intervening steps carry the policy's proposal and the source of what ran
    fuzzy_steps = steps[steps["is_intervention"]]
    assert set(fuzzy_steps["source"]) == {K.SOURCE_FUZZY}
    assert list(fuzzy_steps["step"]) == list(corrections["step"])
    assert episodes.loc[0, "corrections"] == len(seen)
    # each correction's expert pose image is attached
    info = reader.read_info(path)
    assert sum(name.startswith("expert/") for name in info.attachments) == len(seen)


def test_cathlog_record_policy_expert(tmp_path, capsys):
    from cathlog.cli import main

    out = tmp_path / "run"
    argv = ["record", "--policy", "expert", "--episodes", "1", "--frame-every", "0"]
    assert main([*argv, "--out", str(out)]) == 0
    assert "success rate 100.0% (1/1)" in capsys.readouterr().out
    assert len(reader.read_corrections(out / "run.mcap")) >= 2
    # an existing recording is never overwritten without --overwrite
    assert main([*argv, "--out", str(out)]) == 2
    assert "--overwrite" in capsys.readouterr().err


def test_recorded_corrections_replay_the_same_targets(tmp_path):
    from cathlog.record.expert_replay import replay_expert

    def episode(expert=None):
        env = BifurcationNavEnv(
            camera=CameraConfig(width_px=192, height_px=144), obs_mode="privileged"
        )
        acting, policy = make_demonstrator(env, expert=expert, pose_source="truth")
        path = tmp_path / f"run-{expert is None}.mcap"
        with Recorder(path) as recorder:
            result = run_episode(RecordEpisodes(acting, recorder, frame_every=0), policy, 0, 4)
        return result, reader.read_corrections(path)

    original, recorded = episode()
    replay = replay_expert(tmp_path / "run-True.mcap")
    assert len(replay) == len(recorded) >= 2
    replayed, again = episode(replay)
    assert replayed.success == original.success
    assert list(again["expert"]) == ["replay"] * len(again)
    cols = ["bifurcation", "target.bend_offset_px", "target.tip_x_px", "daughter", "push_mm"]
    assert again[cols].to_dict("records") == recorded[cols].to_dict("records")


def test_the_side_and_the_encoder_are_recorded_and_replayed(tmp_path):
    from cathlog.record.expert_replay import replay_expert

    env = BifurcationNavEnv(
        phantom="carotid", camera=CameraConfig(width_px=192, height_px=144), obs_mode="privileged"
    )
    acting, policy = make_demonstrator(env, pose_source="truth")
    path = tmp_path / "run.mcap"
    with Recorder(path) as recorder:
        result = run_episode(RecordEpisodes(acting, recorder, frame_every=0), policy, 0, seed=2)
    assert result.success
    corrections = reader.read_corrections(path)
    fuzzy = reader.read_fuzzy(path)
    assert list(corrections["side"]) == [-1] and list(corrections["side_final"]) == [-1]
    row = corrections.iloc[0]
    assert row["encoder_final_deg"] == fuzzy["encoder_deg"].iloc[-1] != row["encoder_start_deg"]
    assert fuzzy["side_estimate"].iloc[-1] == -1
    replay = replay_expert(path)
    assert [t.side for t in replay._targets.values()] == [-1]
