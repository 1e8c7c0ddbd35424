"""foxglove messages: camera frames (raw, compressed, video), the tip pose, the skeleton, logs.

``image_bytes`` serialises a RawImage with its pixels copied once: the fields before ``data``
by protobuf, then ``data``'s tag, length (``_varint``) and the pixels, then ``frame_id``."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.CompressedVideo_pb2 import CompressedVideo
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.Point2_pb2 import Point2
from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

from cathlog.errors import RecordingError
from cathlog.record.schema.constants import FRAME_CAMERA, FRAME_IMAGE
from cathlog.record.schema.proto import VIDEO_FORMAT


def _timestamp(msg: Any, log_time_ns: int) -> None:
    msg.timestamp.FromNanoseconds(log_time_ns)


def check_image(image: np.ndarray) -> np.ndarray:
    """A camera frame as recorded: C-contiguous uint8, (H, W) (mono8) or (H, W, 3) (rgb8)."""
    image = np.asarray(image)
    if (
        image.dtype != np.uint8
        or image.ndim not in (2, 3)
        or (image.ndim == 3 and image.shape[2] != 3)
    ):
        raise RecordingError(
            f"camera frame of dtype {image.dtype} and shape {image.shape} cannot be recorded; "
            "expected uint8 of shape (H, W) (mono8) or (H, W, 3) (rgb8)"
        )
    return np.ascontiguousarray(image)


def _image_header(image: np.ndarray, log_time_ns: int) -> RawImage:
    """The RawImage of a checked frame without its pixels and frame id."""
    height, width = image.shape[:2]
    channels = 1 if image.ndim == 2 else 3
    msg = RawImage(
        width=width,
        height=height,
        encoding="mono8" if channels == 1 else "rgb8",
        step=width * channels,
    )
    _timestamp(msg, log_time_ns)
    return msg


def image_message(image: np.ndarray, log_time_ns: int) -> RawImage:
    """A foxglove.RawImage of a uint8 frame: (H, W) as mono8, (H, W, 3) as rgb8."""
    image = check_image(image)
    msg = _image_header(image, log_time_ns)
    msg.frame_id, msg.data = FRAME_CAMERA, image.tobytes()
    return msg


_DATA_TAG = bytes([RawImage.DESCRIPTOR.fields_by_name["data"].number << 3 | 2])  # length-delimited
_FRAME_ID = RawImage(frame_id=FRAME_CAMERA).SerializeToString()


def _varint(n: int) -> bytes:
    out = bytearray()
    while n > 0x7F:
        out.append(n & 0x7F | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def image_bytes(image: np.ndarray, log_time_ns: int) -> bytes:
    """``image_message(image, log_time_ns).SerializeToString()``, the pixels copied once.

    Building the message and serialising it copies the pixels (691 KB a frame) more than
    once. Protobuf writes fields in number order and only ``frame_id`` (7) comes after
    ``data`` (6), so the same bytes are: the other fields, ``data`` (tag, length, pixels), then
    ``frame_id``.
    """
    image = check_image(image)
    if not image.size:  # proto3 writes no empty field
        return image_message(image, log_time_ns).SerializeToString()
    head = _image_header(image, log_time_ns).SerializeToString()
    pixels = memoryview(image).cast("B")
    return b"".join((head, _DATA_TAG, _varint(pixels.nbytes), pixels, _FRAME_ID))


def image_from_message(msg: RawImage) -> np.ndarray:
    """The frame of a mono8 / rgb8 foxglove.RawImage: uint8, (H, W) or (H, W, 3)."""
    channels = {"mono8": 1, "8UC1": 1, "rgb8": 3}.get(msg.encoding)
    if channels is None:
        raise RecordingError(
            f"camera frame encoding {msg.encoding!r} is not supported; expected mono8 or rgb8"
        )
    rows = np.frombuffer(msg.data, dtype=np.uint8).reshape(msg.height, msg.step)
    image = rows[:, : msg.width * channels]
    return image if channels == 1 else image.reshape(msg.height, msg.width, 3)


def compressed_image_bytes(data: bytes, image_format: str, log_time_ns: int) -> bytes:
    """A serialised foxglove.CompressedImage of encoded ``data`` ("jpeg" or "png")."""
    msg = CompressedImage(frame_id=FRAME_CAMERA, data=data, format=image_format)
    _timestamp(msg, log_time_ns)
    return msg.SerializeToString()


def compressed_video_bytes(data: bytes, log_time_ns: int) -> bytes:
    """A serialised foxglove.CompressedVideo of one H.264 access unit (Annex B)."""
    msg = CompressedVideo(frame_id=FRAME_CAMERA, data=data, format=VIDEO_FORMAT)
    _timestamp(msg, log_time_ns)
    return msg.SerializeToString()


def tip_message(tip_px: Sequence[float], heading_deg: float, log_time_ns: int) -> PoseInFrame:
    """A foxglove.PoseInFrame of the tip in frame ``image`` (px; x right, y down, z in).

    A heading θ measured with y up is a rotation of -θ about the frame's z (into the image).
    """
    msg = PoseInFrame(frame_id=FRAME_IMAGE)
    _timestamp(msg, log_time_ns)
    msg.pose.position.x, msg.pose.position.y = float(tip_px[0]), float(tip_px[1])
    half = -math.radians(heading_deg) / 2.0
    msg.pose.orientation.z, msg.pose.orientation.w = math.sin(half), math.cos(half)
    return msg


def skeleton_message(points_px: np.ndarray, log_time_ns: int) -> ImageAnnotations:
    """A foxglove.ImageAnnotations holding the skeleton as one LINE_STRIP ((N, 2) px)."""
    points = np.asarray(points_px, dtype=np.float64).reshape(-1, 2)
    line = PointsAnnotation(
        type=PointsAnnotation.LINE_STRIP,
        points=[Point2(x=float(x), y=float(y)) for x, y in points],
        outline_color=Color(r=1.0, g=0.6, b=0.0, a=1.0),
        thickness=2.0,
    )
    _timestamp(line, log_time_ns)
    msg = ImageAnnotations(points=[line])
    _timestamp(msg, log_time_ns)
    return msg


LOG_LEVELS: dict[str, int] = {
    "debug": Log.DEBUG,
    "info": Log.INFO,
    "warning": Log.WARNING,
    "error": Log.ERROR,
    "fatal": Log.FATAL,
}


def log_message(text: str, level: str, log_time_ns: int, name: str = "cathlog") -> Log:
    """A foxglove.Log; ``level`` is one of ``LOG_LEVELS``."""
    if level not in LOG_LEVELS:
        raise RecordingError(f"log level {level!r} is not one of {tuple(LOG_LEVELS)}")
    msg = Log(level=LOG_LEVELS[level], message=text, name=name)
    _timestamp(msg, log_time_ns)
    return msg
