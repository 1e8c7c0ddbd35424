"""Catheter segmentation: camera frame in, boolean catheter mask out.

Every segmenter is a callable ``segmenter(frame, roi=None) -> mask`` (see :class:`Segmenter`):

- ``frame``: (H, W) uint8 grayscale camera frame (bright background, dark catheter);
- ``roi``: an optional :class:`Roi`; only pixels inside it are looked at (the rest of the
  mask is False), which is what makes tracking around the last tip cheap;
- ``mask``: (H, W) bool, True on the catheter's pixels.

:class:`ThresholdSegmenter` is the fast classical default; ``cathlog.vision.unet`` provides a
U-Net with the same signature.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np

from cathlog.errors import ConfigError, PerceptionError

# Failure reasons reported by perception (PoseEstimate.failure); "" means no failure.
FAIL_BAD_FRAME = "bad_frame"  # empty, too small, saturated, black or featureless frame
FAIL_NO_CATHETER = "no_catheter"  # the frame is fine but no catheter-like object was found
FAIL_NO_TIP = "no_tip"  # a catheter was found but too short to give a centerline and tip

# Frames smaller than this (px, either side) cannot hold a catheter 11 px wide and its bend.
MIN_FRAME_SIDE_PX = 16


@dataclass(frozen=True)
class Roi:
    """A rectangular region of interest, half-open pixel ranges ``[row0, row1) x [col0, col1)``."""

    row0: int
    row1: int
    col0: int
    col1: int

    @property
    def slices(self) -> tuple[slice, slice]:
        """``(rows, cols)`` slices, to index an (H, W) array."""
        return slice(self.row0, self.row1), slice(self.col0, self.col1)

    @property
    def offset_px(self) -> np.ndarray:
        """(2,) px ``(col, row)`` of the ROI's top-left pixel in the frame."""
        return np.array([self.col0, self.row0], dtype=float)

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the ROI, px."""
        return self.row1 - self.row0, self.col1 - self.col0


def roi_around(center_px: np.ndarray, half_size_px: int, shape: tuple[int, int]) -> Roi:
    """A square ROI of side ``2 * half_size_px`` centred on ``center_px``, clipped to the frame.

    Args:
        center_px: (2,) px ``(col, row)``, e.g. the last tip.
        half_size_px: half the side of the square, px.
        shape: (H, W) of the frame, px.
    """
    h, w = shape
    c, r = (round(float(v)) for v in np.asarray(center_px, dtype=float)[:2])
    return Roi(
        row0=min(max(r - half_size_px, 0), h),
        row1=max(min(r + half_size_px, h), 0),
        col0=min(max(c - half_size_px, 0), w),
        col1=max(min(c + half_size_px, w), 0),
    )


def full_roi(shape: tuple[int, int]) -> Roi:
    """The ROI covering the whole (H, W) frame."""
    return Roi(0, shape[0], 0, shape[1])


class Segmenter(Protocol):
    """What ``estimate_pose`` calls: ``(H, W) uint8 frame [, Roi] -> (H, W) bool mask``."""

    def __call__(self, frame: np.ndarray, roi: Roi | None = None) -> np.ndarray: ...


def check_frame(frame: object) -> str:
    """Check a camera frame: raise for what can never be one, name what cannot be used.

    Args:
        frame: the candidate, expected an (H, W) uint8 numpy array.

    Returns:
        ``""`` when the frame can be processed, else :data:`FAIL_BAD_FRAME` for an empty, tiny,
        saturated, black or featureless frame (a camera can deliver those; they are detection
        failures, not bugs).

    Raises:
        PerceptionError: not a numpy array, not 2-D, or not uint8.
    """
    if not isinstance(frame, np.ndarray):
        raise PerceptionError(
            f"camera frame must be a numpy array of shape (H, W) and dtype uint8, "
            f"got {type(frame).__name__}"
        )
    if frame.ndim != 2:
        hint = " (convert colour with cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY))" * (frame.ndim == 3)
        raise PerceptionError(
            f"camera frame must be grayscale of shape (H, W), got shape {frame.shape}{hint}"
        )
    if frame.dtype != np.uint8:
        raise PerceptionError(
            f"camera frame must have dtype uint8 (gray levels 0-255), got {frame.dtype}; "
            f"convert with np.clip(frame, 0, 255).astype(np.uint8)"
        )
    if min(frame.shape) < MIN_FRAME_SIDE_PX:
        return FAIL_BAD_FRAME
    # A coarse subsample is enough to see a saturated, black or dead frame, at ~µs cost.
    sub = frame[::8, ::8]
    if np.count_nonzero(sub >= 250) > 0.5 * sub.size or np.count_nonzero(sub <= 5) > 0.5 * sub.size:
        return FAIL_BAD_FRAME
    if int(sub.max()) - int(sub.min()) < 2:
        return FAIL_BAD_FRAME
    return ""


def keep_catheter_component(
    mask_u8: np.ndarray, *, min_area_px: int = 80, min_elongation: float = 4.0
) -> np.ndarray:
    """Keep the largest elongated connected component of a binary mask.

    Elongation is ``diagonal**2 / area`` of the component's bounding box: a thin object of
    length L and width w, straight or curved, spans a box whose diagonal is about L, so the
    ratio is about L / w; a disc gives 2.5 and a square 2. Compact dark blobs (dust, bubbles,
    the edge of a black border) are thereby not taken for the catheter.

    Args:
        mask_u8: (H, W) uint8, non-zero on candidate pixels.
        min_area_px: smallest component kept, px.
        min_elongation: smallest ``diagonal**2 / area`` kept (4: an 11 px wide catheter is
            kept from ~45 px length on).

    Returns:
        (H, W) bool, the chosen component (all False when none qualifies).
    """
    n, labels = cv2.connectedComponents(mask_u8, connectivity=8)
    if n <= 1:
        return np.zeros(mask_u8.shape, bool)
    area, w, h = (v.astype(float) for v in component_stats(mask_u8, labels))
    elongated = (w * w + h * h) >= min_elongation * area
    score = np.where(elongated & (area >= min_area_px), area, -1.0)
    best = int(np.argmax(score))
    if score[best] < 0:
        return np.zeros(mask_u8.shape, bool)
    return labels == best + 1


def component_stats(
    mask_u8: np.ndarray, labels: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Area, bounding-box width and height (px) of components 1..n-1 of ``labels``.

    OpenCV's ``connectedComponentsWithStats`` values (the same labels, the same integers), at
    a fraction of its cost: it visits every pixel of the region, where the catheter's few
    thousand are found with ``findNonZero`` (``tests/vision/test_segment.py`` compares them).

    Args:
        mask_u8: (H, W) uint8, non-zero on the labelled pixels (with at least one).
        labels: (H, W) int32, ``cv2.connectedComponents(mask_u8)``'s labels.
    """
    pts = cv2.findNonZero(np.ascontiguousarray(mask_u8))[:, 0]
    cols, rows = pts[:, 0], pts[:, 1]  # in raster order
    lab = labels[rows, cols]
    order = np.argsort(lab, kind="stable")  # rows stay sorted within each label
    lab = lab[order]
    starts = np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]])
    ends = np.r_[starts[1:], len(lab)] - 1
    cols, rows = cols[order], rows[order]
    area = np.diff(np.r_[starts, len(lab)])
    width = np.maximum.reduceat(cols, starts) - np.minimum.reduceat(cols, starts) + 1
    return area, width, rows[ends] - rows[starts] + 1


def segment_in(
    frame: np.ndarray,
    roi: Roi | None,
    segment_crop: Callable[[np.ndarray], np.ndarray],
    *,
    min_side_px: int,
) -> np.ndarray:
    """The (H, W) bool mask of ``segment_crop`` applied inside ``roi`` (the whole frame when
    None), False elsewhere; an unusable frame or a crop thinner than ``min_side_px`` gives an
    empty mask. What every segmenter shares around its own per-crop work."""
    if check_frame(frame):
        return np.zeros(getattr(frame, "shape", (0, 0)), bool)
    roi = roi or full_roi(frame.shape)
    out = np.zeros(frame.shape, bool)
    crop = frame[roi.slices]
    if min(crop.shape) >= min_side_px:
        out[roi.slices] = segment_crop(crop)
    return out


@dataclass(frozen=True)
class ThresholdSegmenter:
    """Classical segmenter: dark-object threshold relative to the local background.

    The local darkness of a pixel is the black-hat transform (morphological closing minus the
    frame) with a square window wider than the catheter: it is the depth of a dark thin object
    below its bright surroundings, whatever the background or lumen gray level, so brightness
    drift across the frame does not matter. Pixels darker than
    ``max(min_contrast, relative * strongest darkness)`` are kept, cleaned by an opening and a
    closing, and the largest elongated component is returned.

    Attributes:
        window_px: side of the closing window, px; must exceed the catheter width (~11 px)
            diagonally, i.e. > 1.5 x width.
        min_contrast: smallest darkness below the local background, gray levels; above the
            vessel walls' contrast, below the catheter's.
        relative: fraction of the strongest darkness in the region used as threshold when
            that is higher, so a faint catheter's antialiased rim is cut at half depth.
        method: ``"local"`` (the rule above) or ``"otsu"`` (Otsu's threshold on the darkness
            image, floored at ``min_contrast``).
        open_px: side of the opening that removes isolated noise pixels, px (0: none).
        close_px: side of the closing that fills pinholes, px (0: none).
        min_area_px, min_elongation: see :func:`keep_catheter_component`.
    """

    window_px: int = 23
    min_contrast: float = 50.0
    relative: float = 0.5
    method: str = "local"
    open_px: int = 3
    close_px: int = 5
    min_area_px: int = 80
    min_elongation: float = 4.0

    def __post_init__(self) -> None:
        if self.method not in ("local", "otsu"):
            raise ConfigError(
                f"ThresholdSegmenter.method must be 'local' or 'otsu', got {self.method!r}"
            )
        if self.window_px < 3:
            raise ConfigError(f"ThresholdSegmenter.window_px must be >= 3 px, got {self.window_px}")

    def __call__(self, frame: np.ndarray, roi: Roi | None = None) -> np.ndarray:
        """Segment ``frame`` (H, W) uint8 (inside ``roi`` if given) into an (H, W) bool mask."""
        return segment_in(frame, roi, self.segment_crop, min_side_px=3)

    def segment_crop(self, crop: np.ndarray) -> np.ndarray:
        """The mask of an (h, w) uint8 image region, (h, w) bool."""
        # a 3x3 box blur first: it cuts pixel noise ~3x so the closing's local maximum is not
        # set by one bright noise pixel
        smooth = cv2.blur(crop, (3, 3))
        kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (self.window_px, self.window_px))
        dark = cv2.morphologyEx(smooth, cv2.MORPH_BLACKHAT, kernel)
        if self.method == "otsu":
            otsu, _ = cv2.threshold(dark, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
            thr = max(self.min_contrast, otsu)
        else:
            thr = max(self.min_contrast, self.relative * float(dark.max()))
        binary = (dark > thr).astype(np.uint8)
        if self.open_px > 1:
            binary = cv2.morphologyEx(
                binary, cv2.MORPH_OPEN, np.ones((self.open_px,) * 2, np.uint8)
            )
        if self.close_px > 1:
            binary = cv2.morphologyEx(
                binary, cv2.MORPH_CLOSE, np.ones((self.close_px,) * 2, np.uint8)
            )
        return keep_catheter_component(
            binary, min_area_px=self.min_area_px, min_elongation=self.min_elongation
        )


def segment_threshold(frame: np.ndarray, roi: Roi | None = None) -> np.ndarray:
    """The default :class:`ThresholdSegmenter` as a plain function; (H, W) uint8 -> (H, W) bool."""
    return _DEFAULT_THRESHOLD(frame, roi)


_DEFAULT_THRESHOLD = ThresholdSegmenter()


def mask_iou(pred: np.ndarray, truth: np.ndarray) -> float:
    """Intersection over union of two (H, W) bool masks; 1.0 when both are empty."""
    union = np.count_nonzero(pred | truth)
    return 1.0 if union == 0 else np.count_nonzero(pred & truth) / union
