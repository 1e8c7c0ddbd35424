"""The recording session (cathlog.record.session): what a fixed seed records stays the same,
and the frames `cathlog record` stores by default are training-grade."""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import pytest
from mcap.reader import make_reader

from cathlog.errors import ConfigError
from cathlog.record.frames import FrameConfig
from cathlog.record.session import RecordConfig, run

# The decoded messages (topic, log time, bytes) of three tiny runs, as 9ce9983 recorded them.
# A change here is a change of what is recorded: explain it and version it (record/schema), then
# update the digest. Changed once since 9ce9983: expert-jpeg's /expert/correction records who
# designated the pose (designated_by, new optional fields of the correction record); every other
# topic is 9ce9983's.
GOLDEN = {
    "heuristic-raw": (dict(policy="heuristic", episodes=2, frames="raw", frame_every=2), 91),
    "expert-jpeg": (dict(policy="expert", episodes=1, frames="jpeg"), 68),
    "random-none": (dict(policy="random", episodes=2, frames="none", seed=7), 168),
}
DIGESTS = {
    "heuristic-raw": "44035c4d729a6eac",
    "expert-jpeg": "fb8cf7308a4ba40c",
    "random-none": "7f67726a10fe5905",
}


def _digest(path: Path) -> tuple[str, int]:
    digest, count = hashlib.sha256(), 0
    with open(path, "rb") as stream:
        for _schema, channel, message in make_reader(stream).iter_messages(log_time_order=True):
            digest.update(channel.topic.encode())
            digest.update(message.log_time.to_bytes(8, "little"))
            digest.update(message.data)
            count += 1
    return digest.hexdigest()[:16], count


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_a_fixed_seed_records_the_same_messages_as_before(name, tmp_path):
    kwargs, messages = GOLDEN[name]
    result = run(RecordConfig(out=str(tmp_path), **kwargs), progress=False)
    assert _digest(Path(str(result["path"]))) == (DIGESTS[name], messages)


def test_record_stores_training_grade_frames_by_default():
    config = RecordConfig()
    assert config.frames == "training"
    assert config.frame_config == dataclasses.replace(FrameConfig.TRAINING, every=1)
    assert RecordConfig(frame_every=3).frame_config.every == 3
    assert RecordConfig(frames="raw").frame_config.format == "raw"
    with pytest.raises(ConfigError, match="--frames training is JPEG q40"):
        RecordConfig(jpeg_quality=60)


def test_a_checkpoint_policy_needs_the_training_loader(tmp_path):
    with pytest.raises(ConfigError, match=r"cathlog\.train\.policy\.make_policy"):
        run(RecordConfig(policy=str(tmp_path / "a.zip"), out=str(tmp_path / "r")), False)
