"""Same seed and config, same recording, in every frame format; and the same non-frame
content whatever the format."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from cathlog.record import reader
from cathlog.record.frames import FrameConfig
from cathlog.record.wrapper import RecordEpisodes
from cathlog.record.writer import Recorder

BifurcationNavEnv = pytest.importorskip("cathlog.sim.env").BifurcationNavEnv

FORMATS = {
    "raw": FrameConfig(format="raw"),
    "png": FrameConfig(format="png"),
    "jpeg": FrameConfig(format="jpeg"),
    "video": FrameConfig(format="video"),
    "training": FrameConfig.TRAINING,
    "none": FrameConfig(format="none"),
}


def _record(path, frames: FrameConfig, seed: int = 5, episodes: int = 2):
    from cathlog.control.rollout import make_policy, run_episode

    with Recorder(path, seed=seed, frames=frames, config={"seed": seed}) as rec:
        env = BifurcationNavEnv()
        policy = make_policy("heuristic", env, seed)
        recorded = RecordEpisodes(env, rec)
        for i in range(episodes):
            run_episode(recorded, policy, i, seed + i)
    return path


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    root = tmp_path_factory.mktemp("determinism")
    return {
        name: (_record(root / f"{name}-a.mcap", c), _record(root / f"{name}-b.mcap", c))
        for name, c in FORMATS.items()
    }


def _tables(path):
    return {
        read.__name__: read(path).drop(columns="file")
        for read in (
            reader.read_steps,
            reader.read_episodes,
            reader.read_perception,
            reader.read_logs,
        )
    }


@pytest.mark.parametrize("name", list(FORMATS))
def test_same_seed_and_config_give_the_same_file_and_decoded_frames(recordings, name):
    a, b = recordings[name]
    assert a.read_bytes() == b.read_bytes()
    frames_a, frames_b = list(reader.iter_frames(a)), list(reader.iter_frames(b))
    episodes = reader.read_episodes(a)
    states = episodes.length.sum() + len(episodes)  # a frame every state
    assert len(frames_a) == len(frames_b) == (0 if name == "none" else states)
    for fa, fb in zip(frames_a, frames_b, strict=True):
        assert fa[:4] == fb[:4]
        np.testing.assert_array_equal(fa.image, fb.image)


def test_non_frame_content_is_the_same_in_every_format(recordings):
    want = _tables(recordings["raw"][0])
    raw_frames = list(reader.iter_frames(recordings["raw"][0]))
    assert raw_frames and len(want["read_steps"]) > 10
    for name, (path, _) in recordings.items():
        for table, frame in _tables(path).items():
            pd.testing.assert_frame_equal(frame, want[table], obj=f"{name} {table}")
        if name != "none":
            frames = list(reader.iter_frames(path))
            assert [f[:4] for f in frames] == [f[:4] for f in raw_frames], name
    lossless = list(reader.iter_frames(recordings["png"][0]))
    for f, g in zip(lossless, raw_frames, strict=True):
        np.testing.assert_array_equal(f.image, g.image)
