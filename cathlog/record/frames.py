"""How camera frames are recorded: the format, how often, which frames are kept whole.

A :class:`FrameConfig` says it; the recorder stores it as the ``frames`` metadata record, the
writer process encodes every frame by it (the env process only hands raw pixels over), and
:class:`FrameDecoder` turns any ``/camera/image`` message back into pixels.

Formats (``/camera/image`` schema):

* ``raw``: foxglove.RawImage mono8 (rgb8), lossless, 691 kB a 960x720 frame;
* ``jpeg``: foxglove.CompressedImage "jpeg" (OpenCV's libjpeg-turbo), lossy;
* ``png``: foxglove.CompressedImage "png", lossless; the camera's sensor noise leaves it
  ~450 kB a frame at ~16 ms, slower than an env step: for stills, not for every step;
* ``video``: foxglove.CompressedVideo "h264" (libx264 through PyAV), one Annex B access unit
  a message, no B-frames (``tune=zerolatency``: every frame comes out as it goes in, as
  Foxglove requires). Each episode is a stream of its own that starts with an IDR frame
  carrying SPS and PPS, so any episode (and any split file) decodes alone;
* ``none``: no frames (the channel is registered and stays empty).

Key frames. With ``key_frames`` (the default), the frame of the state an expert correction
starts from and the frame of every episode's last state are recorded whatever ``every``
says, whole: full resolution, JPEG at ``key_quality`` instead of ``quality``, in video an IDR
frame that decodes without the frames before it. Expert pose images (attachments) are stills
in the same codec (PNG for lossless formats, JPEG at ``key_quality`` for lossy ones).

Colour. cathlog's camera is mono8. An rgb8 frame (an env without ``frame()``) is JPEG/PNG
colour, and H.264 4:4:4 in video (mono8 is 4:2:0 with flat chroma and the full 0-255 luma
range); some browser decoders do not play 4:4:4: record colour envs as jpeg for Foxglove.

Determinism: OpenCV's JPEG/PNG and single-threaded x264 write the same bytes for the same
pixels, so the same seed and config give the same recording in every format.
"""

from __future__ import annotations

import fractions
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from cathlog.errors import ConfigError, RecordingError
from cathlog.record import schema as s

VIDEO_PRESETS = (
    "ultrafast",
    "superfast",
    "veryfast",
    "faster",
    "fast",
    "medium",
    "slow",
    "slower",
    "veryslow",
)
CAMERA_FPS = 10  # the simulated camera's rate: the video stream's nominal frame rate


@dataclass(frozen=True)
class FrameConfig:
    """How the recorder stores camera frames (see the module docstring).

    Presets: ``FrameConfig.RAW`` (the default: every frame raw, as ``cathlog record``) and
    ``FrameConfig.TRAINING`` (what training runs record; see :data:`TRAINING_FRAMES`).
    """

    format: str = "raw"  # raw | jpeg | png | video | none (--frames)
    every: int = 1  # a frame every N-th state of an episode, the first included; 0: none
    key_frames: bool = True  # keep the frames at corrections and episode ends whole
    quality: int = 75  # JPEG quality of the other frames, 1-100 (--jpeg-quality)
    key_quality: int = 90  # JPEG quality of key frames and expert pose images (--key-quality)
    png_level: int = 1  # PNG compression, 0-9: level 6 saves ~2% on noisy frames at 2x time
    video_crf: int = 23  # H.264 constant rate factor, 0-51 (lower: better, larger)
    video_preset: str = "ultrafast"  # x264 preset (--video-preset)

    RAW: ClassVar[FrameConfig]
    TRAINING: ClassVar[FrameConfig]

    def __post_init__(self) -> None:
        if self.format not in s.FRAME_FORMATS:
            raise ConfigError(
                f"--frames must be one of {', '.join(s.FRAME_FORMATS)}, got {self.format!r}"
            )
        if self.every < 0:
            raise ConfigError(f"--frame-every must be >= 0 (0: no frames), got {self.every}")
        for flag, value in (("--jpeg-quality", self.quality), ("--key-quality", self.key_quality)):
            if not 1 <= value <= 100:
                raise ConfigError(f"{flag} must be 1-100, got {value}")
        if not 0 <= self.png_level <= 9:
            raise ConfigError(f"--png-level must be 0-9, got {self.png_level}")
        if not 0 <= self.video_crf <= 51:
            raise ConfigError(f"--video-crf must be 0-51, got {self.video_crf}")
        if self.video_preset not in VIDEO_PRESETS:
            raise ConfigError(
                f"--video-preset must be one of {', '.join(VIDEO_PRESETS)}, "
                f"got {self.video_preset!r}"
            )

    @property
    def recorded(self) -> bool:
        """Whether any frame is recorded."""
        return self.format != "none" and self.every > 0

    @property
    def still_format(self) -> str:
        """The codec of expert pose images: "png" for lossless formats, "jpeg" for lossy."""
        return "jpeg" if self.format in ("jpeg", "video") else "png"

    def metadata(self) -> dict[str, str]:
        """The ``frames`` metadata record (``schema.META_FRAMES``): every field as a string."""
        return {k: str(v) for k, v in asdict(self).items()}


FrameConfig.RAW = FrameConfig()

# What a training run records (the trainer passes it to its Recorder). A paper-profile study
# (6 configurations x 10 seeds x 300 episodes, ~270,000 steps) must fit in 10 GB, ~37 kB a
# step with everything. On the camera's noisy 960x720 frames, measured here: raw 691 kB, PNG
# 450 kB, JPEG q90 156 kB, q75 64 kB, q50 30 kB, q40 21 kB; H.264 CRF 28 ~26 kB a frame (and
# a viewer needs a video decoder). JPEG q40 at full resolution keeps the catheter and the
# vessel walls sharp (the noise goes) and its overlays (tip, skeleton, in full-resolution px)
# aligned, so every state is recorded; the frames of corrections and episode ends, and the
# expert pose images, are JPEG q75. `python benchmarks/bench_record.py` prints bytes per step
# and the projected size of a study.
TRAINING_FRAMES = FrameConfig(format="jpeg", every=1, key_frames=True, quality=40, key_quality=75)
FrameConfig.TRAINING = TRAINING_FRAMES


# --- stills (JPEG, PNG) -----------------------------------------------------------------------
def encode_still(image: np.ndarray, image_format: str, *, quality: int = 90, png_level: int = 1):
    """JPEG or PNG bytes of a uint8 (H, W) or (H, W, 3) RGB frame."""
    import cv2

    pixels = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    if image_format == "jpeg":
        ok, data = cv2.imencode(".jpg", pixels, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    else:
        ok, data = cv2.imencode(".png", pixels, [cv2.IMWRITE_PNG_COMPRESSION, int(png_level)])
    if not ok:
        raise RecordingError(f"a frame of shape {image.shape} cannot be encoded as {image_format}")
    return data.tobytes()


def decode_still(data: bytes, where: str) -> np.ndarray:
    """The frame of JPEG or PNG bytes: uint8 (H, W) or (H, W, 3) RGB."""
    import cv2

    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise RecordingError(f"{where}: the compressed image does not decode (corrupt data)")
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


# --- encoders (in the writer process) -----------------------------------------------------------
class FrameEncoder:
    """Frames in, serialised ``/camera/image`` messages out (one encoder per file).

    ``end_episode`` comes at every episode's end: a video stream ends there, so that the next
    episode starts with an IDR frame."""

    def encode(self, image: np.ndarray, log_time_ns: int, key: bool) -> bytes:
        raise NotImplementedError

    def end_episode(self) -> None:
        pass


class RawEncoder(FrameEncoder):
    def encode(self, image: np.ndarray, log_time_ns: int, key: bool) -> bytes:
        return s.image_bytes(image, log_time_ns)


class StillEncoder(FrameEncoder):
    """JPEG (``quality``, key frames ``key_quality``) or PNG (``png_level``) per frame."""

    def __init__(self, config: FrameConfig):
        self._config = config

    def encode(self, image: np.ndarray, log_time_ns: int, key: bool) -> bytes:
        c = self._config
        data = encode_still(
            image,
            c.format,
            quality=c.key_quality if key else c.quality,
            png_level=c.png_level,
        )
        return s.compressed_image_bytes(data, c.format, log_time_ns)


class VideoEncoder(FrameEncoder):
    """H.264 through PyAV's libx264: one stream per episode, an IDR frame at its start and at
    every key frame, one access unit per frame (zerolatency: no B-frames, no lookahead), one
    thread (x264's output then depends on the pixels alone)."""

    def __init__(self, config: FrameConfig):
        self._config = config
        self._codec: Any = None
        self._shape: tuple[int, ...] = ()
        self._index = 0  # frames in this episode's stream

    def _start(self, shape: tuple[int, ...]) -> None:
        import av

        height, width = shape[:2]
        if height % 2 or width % 2:
            raise RecordingError(
                f"video frames need an even width and height (H.264 4:2:0), got {width}x"
                f"{height}; record this camera with --frames jpeg or png"
            )
        codec = av.CodecContext.create("libx264", "w")
        codec.width, codec.height = width, height
        codec.pix_fmt = "yuv420p" if len(shape) == 2 else "yuv444p"
        codec.time_base = fractions.Fraction(1, CAMERA_FPS)
        codec.framerate = fractions.Fraction(CAMERA_FPS, 1)
        options = {
            "preset": self._config.video_preset,
            "tune": "zerolatency",
            "crf": str(self._config.video_crf),
            "threads": "1",
            "forced-idr": "1",  # a frame forced to I is an IDR (with SPS and PPS)
        }
        if len(shape) == 2:  # mono8 is the luma plane as it is: full range, not 16-235
            options["x264-params"] = "fullrange=on"
        codec.options = options
        self._codec, self._shape, self._index = codec, shape, 0

    def _frame(self, image: np.ndarray) -> Any:
        import av

        if image.ndim == 3:
            return av.VideoFrame.from_ndarray(image, format="rgb24").reformat(format="yuv444p")
        height, width = image.shape
        planes = np.full((height * 3 // 2, width), 128, np.uint8)  # flat chroma: gray
        planes[:height] = image
        return av.VideoFrame.from_ndarray(planes, format="yuv420p")

    def encode(self, image: np.ndarray, log_time_ns: int, key: bool) -> bytes:
        from av.video.frame import PictureType

        if self._codec is None:
            self._start(image.shape)
        elif image.shape != self._shape:
            raise RecordingError(
                f"video frames of one episode keep one shape: {self._shape} then {image.shape}"
            )
        frame = self._frame(image)
        frame.pts = self._index
        if key and self._index:
            frame.pict_type = PictureType.I
        packets = self._codec.encode(frame)
        self._index += 1
        assert len(packets) == 1, "zerolatency x264 returns one access unit per frame"
        return s.compressed_video_bytes(bytes(packets[0]), log_time_ns)

    def end_episode(self) -> None:
        if self._codec is not None:
            rest = self._codec.encode(None)  # drain; nothing is held back without lookahead
            assert not rest, "zerolatency x264 holds no frames back"
            self._codec = None


def make_encoder(config: FrameConfig) -> FrameEncoder:
    if config.format in ("jpeg", "png"):
        return StillEncoder(config)
    if config.format == "video":
        return VideoEncoder(config)
    return RawEncoder()


# --- decoding (in the reader) -----------------------------------------------------------------
class FrameDecoder:
    """Pixels of ``/camera/image`` messages of any format, fed in file order.

    A video frame needs the frames of its stream before it, from the last IDR frame: feed the
    messages of an episode from its first (``reader.iter_frames`` does)."""

    def __init__(self, path: Path):
        self._path = path
        self._video: Any = None

    def decode(self, msg: Any, log_time_ns: int) -> np.ndarray:
        """uint8 (H, W) or (H, W, 3) RGB."""
        where = f"recording {self._path}, camera frame at log time {log_time_ns} ns"
        if isinstance(msg, s.RawImage):
            return s.image_from_message(msg)
        if isinstance(msg, s.CompressedImage):
            if msg.format not in ("jpeg", "png"):
                raise RecordingError(f"{where}: image format {msg.format!r} is not jpeg or png")
            return decode_still(msg.data, where)
        if isinstance(msg, s.CompressedVideo):
            if msg.format != s.VIDEO_FORMAT:
                raise RecordingError(f"{where}: video format {msg.format!r} is not h264")
            return self._decode_video(msg.data, where)
        raise RecordingError(f"{where}: {type(msg).__name__} is not a camera frame")

    def _decode_video(self, data: bytes, where: str) -> np.ndarray:
        import av

        if self._video is None:
            self._video = av.CodecContext.create("h264", "r")
            self._video.thread_count = 1  # frame threads would hold frames back
        hint = (
            "a video frame decodes after the frames of its episode before it, from the first "
            "(an IDR frame): read whole episodes, e.g. reader.iter_frames(path, episode=N)"
        )
        try:
            frames = self._video.decode(av.Packet(data))
        except av.error.FFmpegError as err:
            raise RecordingError(
                f"{where}: the H.264 frame does not decode ({err}); {hint}"
            ) from err
        if len(frames) != 1:
            raise RecordingError(f"{where}: the H.264 frame does not decode alone; {hint}")
        frame = frames[0]
        if frame.format.name in ("yuv420p", "yuvj420p"):  # mono8: the luma plane
            plane = frame.planes[0]
            rows = np.frombuffer(plane, np.uint8).reshape(frame.height, plane.line_size)
            return rows[:, : frame.width].copy()
        return frame.to_ndarray(format="rgb24")
