"""Frame formats: raw, JPEG, PNG, H.264 video and none, written and decoded back."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from mcap.reader import make_reader

from cathlog.errors import ConfigError, RecordingError
from cathlog.record import reader
from cathlog.record import schema as s
from cathlog.record.frames import TRAINING_FRAMES, FrameConfig, FrameDecoder
from cathlog.record.writer import Recorder
from tests.record.conftest import STEPS, summary, write_episode

SHAPE = (64, 96)


def smooth(episode: int, step: int, shape: tuple[int, ...] = SHAPE) -> np.ndarray:
    """A camera-like frame: a gradient, a dark bar that moves, mild noise."""
    rng = np.random.default_rng(100 * episode + step)
    h, w = shape[:2]
    image = np.tile(np.linspace(80, 180, w), (h, 1))
    x = 10 + 6 * step + 3 * episode
    image[:, x : x + 5] = 40
    image = image + rng.normal(0, 2, (h, w))
    if len(shape) == 3:
        image = np.stack([image, image * 0.8, 255 - image], axis=-1)
    return np.clip(image, 0, 255).astype(np.uint8)


def write(path, frames: FrameConfig, episodes: int = 2, shape=SHAPE, **kwargs):
    """``episodes`` episodes of STEPS + 1 frames each; the last frame of each is a key frame."""
    with Recorder(path, frames=frames, **kwargs) as rec:
        for e in range(episodes):
            write_episode(rec, e, frames=False, end=False)
            for k in range(STEPS + 1):
                rec.write_frame(0.3 * k, smooth(e, k, shape), key=k == STEPS)
            rec.end_episode(summary(e))
    return path


def _messages(path, topic=s.TOPIC_IMAGE):
    with open(path, "rb") as f:
        r = make_reader(f)
        return [(schema.name, m) for schema, _, m in r.iter_messages(topics=[topic])]


def _error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a.astype(int) - b.astype(int)).mean())


@pytest.mark.parametrize(
    ("fmt", "schema", "exact"),
    [
        ("raw", "foxglove.RawImage", True),
        ("png", "foxglove.CompressedImage", True),
        ("jpeg", "foxglove.CompressedImage", False),
        ("video", "foxglove.CompressedVideo", False),
    ],
)
@pytest.mark.parametrize("shape", [SHAPE, (*SHAPE, 3)], ids=["mono8", "rgb8"])
def test_every_format_writes_its_schema_and_decodes_back(tmp_path, fmt, schema, exact, shape):
    path = write(tmp_path / f"{fmt}.mcap", FrameConfig(format=fmt), shape=shape)
    messages = _messages(path)
    assert {name for name, _ in messages} == {schema}
    frames = list(reader.iter_frames(path))
    assert [(f.episode, f.step) for f in frames] == [(e, k) for e in (0, 1) for k in range(7)]
    for f in frames:
        want = smooth(f.episode, f.step, shape)
        assert f.image.shape == want.shape and f.image.dtype == np.uint8
        if exact:
            np.testing.assert_array_equal(f.image, want)
        else:  # lossy, but the picture is there: the moving bar and the gradient
            assert _error(f.image, want) < 4.0
    assert reader.read_info(path).metadata[s.META_FRAMES][s.KEY_FRAMES_FORMAT] == fmt


def test_jpeg_key_frames_use_the_key_quality(tmp_path):
    path = write(tmp_path / "a.mcap", FrameConfig(format="jpeg", quality=20, key_quality=95))
    sizes = [len(m.data) for _, m in _messages(path)]
    frames = list(reader.iter_frames(path))
    keys = [i for i, f in enumerate(frames) if f.step == STEPS]
    assert min(sizes[i] for i in keys) > 2 * max(s for i, s in enumerate(sizes) if i not in keys)
    err = {i: _error(f.image, smooth(f.episode, f.step)) for i, f in enumerate(frames)}
    assert max(err[i] for i in keys) < min(e for i, e in err.items() if i not in keys)


def _nal_types(data: bytes) -> list[int]:
    out, i = [], data.find(b"\x00\x00\x01")
    while i >= 0:
        out.append(data[i + 3] & 0x1F)
        i = data.find(b"\x00\x00\x01", i + 3)
    return out


def test_video_episodes_start_with_an_idr_frame_and_decode_alone(tmp_path):
    path = write(tmp_path / "v.mcap", FrameConfig(format="video"), episodes=3)
    from foxglove_schemas_protobuf.CompressedVideo_pb2 import CompressedVideo

    videos = [CompressedVideo.FromString(m.data) for _, m in _messages(path)]
    assert {v.format for v in videos} == {"h264"}
    nals = [_nal_types(v.data) for v in videos]
    for e in range(3):
        first, *rest, last = nals[e * (STEPS + 1) : (e + 1) * (STEPS + 1)]
        # SPS (7), PPS (8) and an IDR slice (5) open each episode; the key frame is an IDR too
        assert {7, 8, 5} <= set(first) and {7, 8, 5} <= set(last)
        assert all(5 not in n and 1 in n for n in rest)  # the others are P slices
    everything = [f for f in reader.iter_frames(path) if f.episode == 2]
    alone = list(reader.iter_frames(path, episode=2))
    assert [f.step for f in alone] == list(range(STEPS + 1))
    for a, b in zip(alone, everything, strict=True):
        np.testing.assert_array_equal(a.image, b.image)
    third = list(reader.iter_frames(path, episode=1))[3]
    np.testing.assert_array_equal(reader.read_frame(path, 1, 3), third.image)


def test_a_video_frame_without_its_keyframe_is_one_clear_error(tmp_path):
    path = write(tmp_path / "v.mcap", FrameConfig(format="video"), episodes=1)
    from foxglove_schemas_protobuf.CompressedVideo_pb2 import CompressedVideo

    second = CompressedVideo.FromString(_messages(path)[1][1].data)
    with pytest.raises(RecordingError, match=r"does not decode.*iter_frames\(path, episode=N\)"):
        FrameDecoder(path).decode(second, 123)


def test_video_refuses_odd_frame_sizes_naming_the_file_and_the_fix(tmp_path):
    path = tmp_path / "odd.mcap"
    with pytest.raises(RecordingError, match=rf"recording {path}.*even.*97x63.*jpeg or png"):
        with Recorder(path, frames=FrameConfig(format="video"), background=False) as rec:
            rec.write_frame(0.0, np.zeros((63, 97), np.uint8))


def test_none_writes_no_frames_and_registers_the_channel(tmp_path):
    path = write(tmp_path / "none.mcap", FrameConfig(format="none"))
    assert _messages(path) == [] and list(reader.iter_frames(path)) == []
    assert s.TOPIC_IMAGE in reader.read_info(path).message_counts
    assert len(reader.read_steps(path)) == 2 * STEPS


@pytest.mark.parametrize(("fmt", "name", "media"), [("raw", "png", "png"), ("jpeg", "jpg", "jpeg")])
def test_expert_pose_images_follow_the_frame_codec(tmp_path, fmt, name, media):
    image = smooth(0, 0)
    with Recorder(tmp_path / "a.mcap", frames=FrameConfig(format=fmt)) as rec:
        rec.attach_image("renal_l", image)
    with open(tmp_path / "a.mcap", "rb") as f:
        (attachment,) = make_reader(f).iter_attachments()
    assert (attachment.name, attachment.media_type) == (f"expert/renal_l.{name}", f"image/{media}")
    from cathlog.record.frames import decode_still

    decoded = decode_still(attachment.data, "test")
    assert _error(decoded, image) < (0.01 if fmt == "raw" else 2.0)


@pytest.mark.parametrize(
    ("field", "value", "flag"),
    [
        ("format", "gif", "--frames"),
        ("every", -1, "--frame-every"),
        ("quality", 0, "--jpeg-quality"),
        ("key_quality", 101, "--key-quality"),
        ("png_level", 10, "--png-level"),
        ("video_crf", 52, "--video-crf"),
        ("video_preset", "warp", "--video-preset"),
    ],
)
def test_a_bad_frame_config_names_the_flag(field, value, flag):
    with pytest.raises(ConfigError, match=flag):
        FrameConfig(**{field: value})


def test_the_training_preset_is_full_resolution_jpeg_every_state_with_key_frames():
    assert FrameConfig.TRAINING is TRAINING_FRAMES
    t = dataclasses.asdict(TRAINING_FRAMES)
    assert (t["format"], t["every"], t["key_frames"]) == ("jpeg", 1, True)
    assert t["quality"] < t["key_quality"]
    assert FrameConfig.RAW == FrameConfig()
    with pytest.raises(RecordingError, match="FrameConfig"):
        Recorder("x.mcap", frames="jpeg")  # type: ignore[arg-type]


def test_record_verb_takes_the_frame_flags_and_saves_them(tmp_path, capsys):
    import json

    from cathlog.cli import main

    assert main(["record", "--frames", "jpeg", "--jpeg-quality", "0", "--out", str(tmp_path)]) == 2
    assert "--jpeg-quality must be 1-100, got 0" in capsys.readouterr().err
    argv = ["record", "--episodes", "1", "--out", str(tmp_path), "--frames", "video"]
    assert main([*argv, "--frame-every", "3", "--video-crf", "30", "--fast"]) == 0
    saved = json.loads((tmp_path / "record-config.json").read_text())["record"]
    assert (saved["frames"], saved["frame_every"], saved["video_crf"], saved["fast"]) == (
        "video",
        3,
        30,
        True,
    )
    meta = reader.read_info(tmp_path / "run.mcap").metadata[s.META_FRAMES]
    assert (meta["format"], meta["every"], meta["video_crf"]) == ("video", "3", "30")
    length = int(reader.read_episodes(tmp_path / "run.mcap").length[0])
    steps = [f.step for f in reader.iter_frames(tmp_path / "run.mcap")]
    assert steps == sorted({*range(0, length + 1, 3), length})
