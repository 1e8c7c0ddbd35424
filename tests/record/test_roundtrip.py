"""Write fake episodes, read them back: DataFrames, frames, metadata, the mcap library's view."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader

from cathlog.constants import ACTION_NAMES, OBS_NAMES, REWARD_TERMS
from cathlog.errors import RecordingError
from cathlog.record import reader
from cathlog.record import schema as s
from tests.record.conftest import (
    DT_S,
    STEPS,
    correction,
    frame,
    record,
    step_record,
    summary,
    write_episode,
)


def test_steps_read_back_as_written(recording):
    steps = reader.read_steps(recording)
    assert len(steps) == 3 * STEPS
    row = steps[(steps.episode == 1) & (steps.step == 3)].iloc[0]
    want = step_record(1, 3)
    for name, value in zip(OBS_NAMES, want.observation, strict=True):
        assert row[f"observation.{name}"] == pytest.approx(value)
    assert [row[f"action.{a}"] for a in ACTION_NAMES] == [0.5, -0.25]
    assert [row[f"policy_action.{a}"] for a in ACTION_NAMES] == [1.0, 0.0]
    for term in REWARD_TERMS:
        assert row[f"reward_{term}"] == want.reward_terms[term]
    assert (row.source, row.is_intervention, row.reward) == ("expert", True, want.reward)
    assert row.sim_time_s == pytest.approx(3 * DT_S)
    assert steps.terminated.sum() == 3 and not steps.truncated.any()


def test_episodes_corrections_fuzzy_perception_logs(recording):
    episodes = reader.read_episodes(recording)
    assert episodes.episode.tolist() == [0, 1, 2]
    assert episodes.success.tolist() == [True, False, True]
    assert episodes.episode_return[1] == pytest.approx(summary(1).episode_return)
    (error,) = episodes.bifurcation_errors[0]
    assert {k: error[k] for k in ("bifurcation", "e_trans_mm", "e_rot_deg")} == {
        "bifurcation": "renal_l",
        "e_trans_mm": 0.25,
        "e_rot_deg": 2.0,
    }
    assert error["kind"] == "" and error["target"]["tip_px"] == (0.0, 0.0)
    assert episodes.seed.tolist() == [100, 101, 102]

    corrections = reader.read_corrections(recording)
    assert len(corrections) == 3
    c = corrections.iloc[0]
    assert c["target.tip_x_px"] == 400.0 and c["target.bend_offset_px"] == 20.0
    assert c.e_rot_start_deg == correction(0).e_rot_start_deg and c.outcome == "converged"

    fz = reader.read_fuzzy(recording)
    assert len(fz) == 6 and fz.iteration.tolist()[:2] == [0, 1]
    assert fz["membership_rot.PS"][0] == 0.75 and fz["rule_activation.PL_PL"][0] == 0.96

    per = reader.read_perception(recording)
    assert len(per) == 3 * STEPS and per.ok.sum() == 3 * (STEPS - 1)
    assert per.centerline_px[0].shape == (3, 2)
    assert per["truth.heading_deg"][0] == 61.0

    logs = reader.read_logs(recording)
    assert logs.message.tolist() == ["episode 0 done", "episode 1 done", "episode 2 done"]
    assert (logs.level == "info").all()


def test_log_times_are_the_run_clock_and_never_go_back(recording):
    steps = reader.read_steps(recording)
    assert steps.log_time_ns.is_monotonic_increasing
    first = steps[steps.step == 0].log_time_ns.tolist()
    # each episode's reset comes 1 ns after the previous episode's summary
    assert first == [0, round(STEPS * DT_S * 1e9) + 1, 2 * (round(STEPS * DT_S * 1e9) + 1)]


def test_frames_decode_on_demand_with_their_step(recording):
    frames = list(reader.iter_frames(recording, episode=1))
    assert [f.step for f in frames] == list(range(STEPS + 1))  # the last is the final state
    assert all(f.episode == 1 for f in frames)
    for f in frames:
        np.testing.assert_array_equal(f.image, frame(1, f.step))
    assert frames[2].sim_time_s == pytest.approx(2 * DT_S)
    np.testing.assert_array_equal(reader.read_frame(recording, 2, 4), frame(2, 4))
    assert len(list(reader.iter_frames(recording))) == 3 * (STEPS + 1)


def test_missing_frame_names_the_flag(recording):
    with pytest.raises(reader.RecordingError, match=r"episode 1, step 99.*--frame-every"):
        reader.read_frame(recording, 1, 99)


def test_metadata_names_config_seed_versions_and_phantom(recording, phantom_file):
    info = reader.read_info(recording)
    meta = info.metadata[s.META_RECORDING]
    assert meta[s.KEY_SCHEMA_VERSION] == s.SCHEMA_VERSION
    assert meta[s.KEY_SEED] == "7"
    assert (meta[s.KEY_PHANTOM_NAME], meta[s.KEY_PHANTOM_FORMAT]) == (
        "example-y",
        "cathlog.phantom/1",
    )
    assert info.config == {"episodes": 3, "policy": "heuristic"}
    versions = info.metadata[s.META_VERSIONS]
    assert set(versions) == set(s.VERSIONED_DISTRIBUTIONS) and versions["mcap"].startswith("1.")
    assert info.names[s.KEY_OBS_NAMES] == OBS_NAMES
    assert info.attachments == ("example-y.json",)
    assert reader.read_attachment(recording, "example-y.json") == phantom_file.read_bytes()
    assert info.message_counts[s.TOPIC_STEP] == 3 * STEPS


def test_run_record_says_what_the_run_is(tmp_path, phantom_file):
    run = {s.KEY_RUN_KIND: "train", s.KEY_RUN_ALGORITHM: "sac-eil", "profile": "quick"}
    path = record(tmp_path / "train.mcap", phantom=phantom_file, run=run)
    meta = reader.read_info(path).metadata[s.META_RUN]
    assert meta[s.KEY_RUN_KIND] == "train" and meta[s.KEY_RUN_ALGORITHM] == "sac-eil"
    assert meta[s.KEY_RUN_SEED] == "7" and meta[s.KEY_RUN_POLICY] == ""
    assert meta["profile"] == "quick"  # extra keys are kept, as strings
    # a plain recording says it is one
    plain = reader.read_info(record(tmp_path / "plain.mcap")).metadata[s.META_RUN]
    assert plain[s.KEY_RUN_KIND] == "record"
    with pytest.raises(RecordingError, match="run kind 'bogus'"):
        record(tmp_path / "bad.mcap", run={s.KEY_RUN_KIND: "bogus"})


def test_mcap_library_finds_summary_statistics_and_every_channel(recording):
    with open(recording, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count > 3 * STEPS
    topics = {ch.topic: summary.schemas[ch.schema_id] for ch in summary.channels.values()}
    assert set(topics) == set(s.TOPICS)
    for topic, schema in topics.items():
        assert schema.encoding == "protobuf" and schema.data
        assert schema.name == s.TOPIC_TYPES[topic].DESCRIPTOR.full_name
    assert len(summary.chunk_indexes) >= 3  # at least one chunk per episode


def test_expert_pose_images_attach_as_png(tmp_path):
    import cv2

    from cathlog.record.writer import Recorder

    image = frame(0, 0)
    with Recorder(tmp_path / "a.mcap") as rec:
        rec.attach_image("renal_l", image)
    png = reader.read_attachment(tmp_path / "a.mcap", "expert/renal_l.png")
    decoded = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(decoded, image)


def test_two_writes_of_the_same_episodes_decode_the_same(tmp_path):
    a = record(tmp_path / "a.mcap", episodes=2)
    b = record(tmp_path / "b.mcap", episodes=2, background=False)
    assert a.read_bytes() == b.read_bytes()  # the writer process and this thread: same bytes
    for read in (reader.read_steps, reader.read_episodes, reader.read_perception):
        pd.testing.assert_frame_equal(read(a).drop(columns="file"), read(b).drop(columns="file"))
    for fa, fb in zip(reader.iter_frames(a), reader.iter_frames(b), strict=True):
        assert fa[:4] == fb[:4]
        np.testing.assert_array_equal(fa.image, fb.image)
    assert reader.read_info(a).metadata == reader.read_info(b).metadata


def test_split_files_each_read_on_their_own_and_together(tmp_path):
    out = tmp_path / "run"
    record(out, episodes=5, episodes_per_file=2)
    files = sorted(p.name for p in out.glob("*.mcap"))
    assert files == ["run-00000.mcap", "run-00001.mcap", "run-00002.mcap"]
    assert reader.read_episodes(out / files[1]).episode.tolist() == [2, 3]
    both = reader.read_episodes(out)
    assert both.episode.tolist() == [0, 1, 2, 3, 4]
    assert both.file.tolist()[-1] == "run-00002.mcap"
    meta = reader.read_info(out / files[2]).metadata[s.META_RECORDING]
    assert (meta[s.KEY_FILE_INDEX], meta[s.KEY_EPISODES_PER_FILE]) == ("2", "2")
    assert json.loads(reader.read_info(out / files[0]).metadata[s.META_CONFIG]["json"])


def test_empty_tables_have_their_columns(tmp_path):
    from cathlog.record.writer import Recorder

    with Recorder(tmp_path / "empty.mcap"):
        pass
    assert "episode_return" in reader.read_episodes(tmp_path / "empty.mcap").columns


def test_frames_through_a_small_ring_and_past_it(tmp_path, monkeypatch):
    from cathlog.record import process
    from cathlog.record.writer import Recorder

    # room for 2 frames: the ring wraps and fills; a 64x96 frame does not fit and goes by pipe
    monkeypatch.setattr(process, "FRAME_BYTES", 2 * frame(0, 0).nbytes + 100)
    big = np.arange(64 * 96 * 3, dtype=np.uint8).reshape(64, 96, 3)
    with Recorder(tmp_path / "ring.mcap") as rec:
        for e in range(3):
            write_episode(rec, e, end=False)
            rec.write_frame(STEPS * DT_S, big)
            rec.end_episode(summary(e))
    frames = list(reader.iter_frames(tmp_path / "ring.mcap"))
    assert len(frames) == 3 * (STEPS + 2)
    for f in frames:
        want = big if f.image.ndim == 3 else frame(f.episode, f.step)
        np.testing.assert_array_equal(f.image, want)
