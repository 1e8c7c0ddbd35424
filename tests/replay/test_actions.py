"""--mode actions: recorded episodes re-execute identically; a difference is found and named."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cathlog import constants as K
from cathlog.record import reader
from cathlog.record import schema as s
from cathlog.replay import actions, load
from cathlog.replay.output import ReplayWriter, read_replay
from tests.replay.edit import rewrite


def test_expert_episodes_replay_identically_move_by_move(expert_recording):
    source = load.open_source(expert_recording)
    results = actions.replay_actions(source, load.select_episodes(source))
    assert [r.verdict for r in results] == ["identical", "identical"]
    steps = reader.read_steps(expert_recording)
    assert sum(r.steps for r in results) == len(steps)
    # the corrections ran move by move: more robot moves than steps
    fuzzy = reader.read_fuzzy(expert_recording)
    assert (steps.source == K.SOURCE_FUZZY).any()
    assert sum(r.moves for r in results) > len(steps) + len(fuzzy) // 2
    # each step's observation, reward, flags, tips, perception and the summaries were compared
    assert all(r.tally.compared > 40 * r.steps for r in results)
    # ... the summaries' errors at junction crossings too, measured again in the replay
    summaries = [summary for _, summary in source.summaries.values()]
    assert any(e.kind == s.ERROR_CROSSING for x in summaries for e in x.bifurcation_errors)


def test_heuristic_episodes_replay_identically_with_sparse_frames(heuristic_recording):
    source = load.open_source(heuristic_recording)
    assert load.frame_every(source) == 2
    results = actions.replay_actions(source, [1])  # one episode alone, as in the run
    assert results[0].verdict == "identical" and results[0].episode == 1


def test_a_changed_reward_is_named_with_its_step_and_size(expert_recording, tmp_path):
    def edit(topic: str, data: bytes) -> bytes:
        if topic != s.TOPIC_STEP:
            return data
        msg = s.StepProto.FromString(data)
        if msg.episode == 1 and msg.step == 3:
            msg.reward += 0.25
        return msg.SerializeToString()

    tampered = rewrite(expert_recording, tmp_path / "tampered.mcap", message=edit)
    source = load.open_source(tampered)
    first, second = actions.replay_actions(source, [0, 1])
    assert first.verdict == "identical"
    assert second.verdict == "differs"
    d = second.tally.reported
    assert (d.step, d.field) == (3, "reward")
    assert d.size == pytest.approx(0.25)
    assert "step 3, reward" in second.line()


def test_a_perturbed_env_differs_and_a_tolerance_absorbs_tiny_perturbations(expert_recording):
    def nudge(scale: float):
        def hook(env):
            move = env.move

            def moved(translation, rotation, overhead_s=None):
                return move(translation * (1 + scale), rotation, overhead_s)

            env.move = moved

        return hook

    source = load.open_source(expert_recording)
    exact = actions.replay_actions(source, [0], env_hook=nudge(1e-12))[0]
    assert exact.verdict == "differs"  # bit for bit: a 1e-12 relative nudge is seen
    assert exact.tally.reported.size < 1e-6
    lenient = actions.replay_actions(source, [0], env_hook=nudge(1e-12), tolerance=1e-6)[0]
    assert lenient.verdict == "within_tolerance"
    coarse = actions.replay_actions(source, [0], env_hook=nudge(0.2), tolerance=1e-6)[0]
    assert coarse.verdict == "differs" and coarse.tally.reported.size > 1e-6


def test_a_correction_without_its_moves_is_refused(expert_recording, tmp_path):
    def drop_fuzzy(topic: str, data: bytes) -> bytes:
        if topic == s.TOPIC_FUZZY:
            msg = s.FuzzyStepProto.FromString(data)
            msg.step += 1000  # now belongs to no step
            return msg.SerializeToString()
        return data

    broken = rewrite(expert_recording, tmp_path / "no-moves.mcap", message=drop_fuzzy)
    with pytest.raises(Exception, match="cannot be replayed move by move"):
        actions.replay_actions(load.open_source(broken), [0])


def test_the_replay_file_holds_copies_beside_the_replayed_records(expert_recording, tmp_path):
    source = load.open_source(expert_recording)
    path = tmp_path / "replay.mcap"
    with ReplayWriter(path, source, mode="actions", config={}, episodes=[0]) as writer:
        (result,) = actions.replay_actions(source, [0], writer=writer)
    info = reader.read_info(path)
    assert info.metadata[s.META_RUN][s.KEY_RUN_KIND] == "replay"
    assert info.metadata[s.META_REPLAY][s.KEY_REPLAY_SOURCE_SHA256] == source.sha256
    assert info.attachments == ("renal.json",)
    copied, replayed = reader.read_steps(path), read_replay(path, s.TOPIC_REPLAY_STEP)
    assert len(copied) == len(replayed) == result.steps
    cols = [c for c in copied.columns if c.startswith("observation.")] + ["reward"]
    assert np.array_equal(copied[cols].to_numpy(), replayed[cols].to_numpy())
    assert (copied.log_time_ns.to_numpy() == replayed.log_time_ns.to_numpy()).all()
    (row,) = read_replay(path, s.TOPIC_REPLAY_RESULT).to_dict("records")
    assert row["verdict"] == "identical" and row["first_step"] == -1
    assert math.isnan(row["difference"]) and row["compared"] == result.tally.compared


def test_an_episode_recorded_alone_equals_it_in_its_run(expert_recording, tmp_path):
    """Experts and the loop start each episode afresh, so episode i of a run (seed s + i) is
    what a run of that one episode records: nothing leaks from the episodes before it."""
    from tests.replay.conftest import record

    alone = record(tmp_path, policy="expert", episodes=1, seed=4)  # the run's episode 1
    drop = ["episode", "log_time_ns", "file"]
    in_run = reader.read_steps(expert_recording).query("episode == 1").drop(columns=drop)
    by_itself = reader.read_steps(alone).drop(columns=drop)
    assert in_run.reset_index(drop=True).equals(by_itself.reset_index(drop=True))
    fuzzy_run = reader.read_fuzzy(expert_recording).query("episode == 1").drop(columns=drop)
    fuzzy_alone = reader.read_fuzzy(alone).drop(columns=drop)
    assert len(fuzzy_alone) > 0
    assert fuzzy_run.reset_index(drop=True).equals(fuzzy_alone.reset_index(drop=True))


def test_nested_records_compare_field_by_field_and_nan_equals_nan():
    from cathlog.replay.compare import compare_values

    a = s.BifurcationError("aorta@27.2mm", float("nan"), 3.0)
    b = s.BifurcationError("aorta@27.2mm", float("nan"), 3.5)
    found = []
    assert compare_values("errors", (a,), (a,), 4, found) > 3 and found == []
    compare_values("errors", (a,), (b,), 4, found)
    assert [(d.field, d.size) for d in found] == [("errors.0.e_rot_deg", 0.5)]


def test_a_family_recording_replays_each_episode_in_its_own_anatomy(tmp_path):
    from tests.replay.conftest import record

    path = record(
        tmp_path,
        policy="heuristic",
        episodes=2,
        phantom="family:bifurcation",
        seed=8,
        frame_every=0,
    )
    source = load.open_source(path)
    results = actions.replay_actions(source, [0, 1])
    assert [r.verdict for r in results] == ["identical", "identical"]
    names = reader.read_episodes(path).phantom.tolist()
    assert names == ["bifurcation-8", "bifurcation-9"]
