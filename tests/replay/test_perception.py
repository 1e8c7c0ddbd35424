"""--mode perception: the pipeline on recorded frames, against the recorded estimate and truth."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from cathlog.errors import ConfigError, ReplayError
from cathlog.record import reader
from cathlog.record import schema as s
from cathlog.replay import load
from cathlog.replay import perception as P


def test_the_recorded_pipeline_gives_the_recorded_poses_again(expert_recording, tmp_path):
    source = load.open_source(expert_recording)
    results = P.replay_perception(source, [0, 1])
    frames = sum(1 for _ in reader.iter_frames(expert_recording))
    diffs = [d for r in results for d in r.diffs]
    assert len(diffs) == frames
    assert all(d.identical and d.has_truth for d in diffs)
    assert [r.verdict for r in results] == ["identical", "identical"]
    overall = P.table(results)[-1]
    assert overall["episode"] == "all" and overall["identical"] == frames
    assert overall["tip_error_px.max"] == 0.0
    # against the truth: the same errors as the recording's own estimate, and plausible ones
    assert overall["tip_error_truth_px.median"] == overall["recorded_tip_error_truth_px.median"]
    assert 0.0 < overall["tip_error_truth_px.median"] < 5.0
    assert 0.0 < overall["bend_offset_error_truth_px.median"] < 10.0
    png = P.figure(results, tmp_path / "perception.png", "test")
    image = cv2.imread(str(png))
    assert image is not None and image.shape[1] > 600 and image.std() > 10


def test_another_tracker_config_is_compared_with_the_recorded_one(expert_recording):
    source = load.open_source(expert_recording)
    config = P.resolve_config(source, None, {"shaft_window_px": 8.0})
    assert config.shaft_window_px == 8.0 and config.segmenter == "threshold"
    (result,) = P.replay_perception(source, [0], config=config)
    assert result.verdict == "differs"
    errors = [d.bend_offset_error_px for d in result.diffs if math.isfinite(d.bend_offset_error_px)]
    assert max(errors) > 0.0
    assert result.tally.reported.field.startswith("perception.perceived")


def test_frames_without_ground_truth_compare_with_the_recorded_estimate(truthless_recording):
    perception = reader.read_perception(truthless_recording)
    assert not perception.has_truth.any()
    source = load.open_source(truthless_recording)
    results = P.replay_perception(source, load.select_episodes(source))
    diffs = [d for r in results for d in r.diffs]
    assert diffs and not any(d.has_truth for d in diffs)
    assert all(math.isnan(d.tip_error_truth_px) for d in diffs)
    assert all(d.identical for d in diffs)
    assert P.table(results)[-1]["truth_frames"] == 0
    assert "tip vs truth" not in results[0].line()


def test_sparse_frames_are_perceived_where_they_were_recorded(heuristic_recording):
    source = load.open_source(heuristic_recording)
    (result,) = P.replay_perception(source, [0])
    steps = [d.step for d in result.diffs]
    # every 2nd state, and the last: the recorder keeps each episode's last frame (a key frame)
    length = int(reader.read_episodes(heuristic_recording).length[0])
    assert steps == sorted({*range(0, length + 1, 2), length})
    assert steps == [f.step for f in reader.iter_frames(heuristic_recording, episode=0)]
    assert all(d.has_recorded for d in result.diffs)


def test_a_recording_without_frames_is_refused(frameless_recording):
    with pytest.raises(ReplayError, match=r"holds no camera frames.*--frame-every"):
        P.replay_perception(load.open_source(frameless_recording), [0])


def test_frames_of_another_size_than_the_camera_config_are_refused(expert_recording, tmp_path):
    from tests.replay.edit import rewrite

    def smaller(name: str, values: dict) -> dict:
        if name == s.META_CONFIG:
            config = json.loads(values[s.KEY_CONFIG_JSON])
            config["env"]["camera"].update(width_px=480, height_px=360)
            return {s.KEY_CONFIG_JSON: json.dumps(config)}
        return values

    edited = rewrite(expert_recording, tmp_path / "small.mcap", metadata=smaller)
    with pytest.raises(ReplayError, match="960x720 px, its camera config 480x360"):
        P.replay_perception(load.open_source(edited), [0])


def test_recorded_frames_are_a_frame_source_that_cannot_reacquire(expert_recording):
    from cathlog.replay.recorded_frames import RecordedFrames
    from cathlog.vision.frame_source import FrameSource

    frames = RecordedFrames(expert_recording)
    assert isinstance(frames, FrameSource)
    with pytest.raises(ReplayError, match="iterate play"):
        frames.frame()
    played = list(frames.play(1))
    direct = list(reader.iter_frames(expert_recording, episode=1))
    assert [f.step for f in played] == [f.step for f in direct]
    assert np.array_equal(played[-1].image, direct[-1].image)
    assert frames.reacquire() is None


def test_a_bad_perception_config_names_the_flag(expert_recording):
    source = load.open_source(expert_recording)
    with pytest.raises(ConfigError, match=r"--perception-config: unknown fields \['roi'\]"):
        P.resolve_config(source, None, {"roi": 3})
    with pytest.raises(ConfigError, match="roi_half_px >= 16"):
        P.resolve_config(source, None, {"roi_half_px": 3})


def test_the_frame_encoding_is_read_from_the_channel(expert_recording):
    assert load.frame_schema(load.open_source(expert_recording)) == "foxglove.RawImage"
