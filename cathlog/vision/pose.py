"""Camera frame -> catheter pose: mask, centerline, tip, heading and bend offset D.

:func:`estimate_pose` chains the steps of the paper's perception: segmentation, skeleton and
Savitzky-Golay centerline, tip by fitting a line through 30 % of the proximal end and taking
the opposite end (paper III-A), and the signed bend offset D of eq. 5. Failures are values
(``PoseEstimate.ok = False`` with a reason), never exceptions, except for inputs that can never
be a camera frame (:class:`~cathlog.errors.PerceptionError`).

Frames: points px ``(col, row)``; directions unit vectors in x-right, y-up (see
``cathlog.vision.geometry``).
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field

import cv2
import numpy as np

from cathlog.errors import PerceptionError
from cathlog.vision.geometry import (
    ShaftLine,
    arc_length,
    bend_offset,
    fit_shaft_line,
    tip_heading,
)
from cathlog.vision.segment import (
    FAIL_NO_CATHETER,
    FAIL_NO_TIP,
    Roi,
    Segmenter,
    check_frame,
    full_roi,
    roi_around,
    segment_threshold,
)
from cathlog.vision.skeleton import extract_centerline

_NAN2 = np.full(2, np.nan)
# An end of the centerline this close to the searched region's outline is cut by it, px.
_EDGE_PX = 4.0

# How the proximal end was told from the tip (PoseEstimate.proximal_by).
BY_ENTRY = "entry"  # the end nearer the insertion point
BY_BORDER = "border"  # the only end where the catheter leaves the searched region
BY_STRAIGHTNESS = "straightness"  # the end whose 30 % is straighter (the paper's line fit)


@dataclass(frozen=True, eq=False)
class PoseEstimate:
    """What perception reports for one frame.

    Attributes:
        ok: True when a tip was found.
        failure: ``""`` when ok, else ``"bad_frame"``, ``"no_catheter"`` or ``"no_tip"``.
        tip_px: (2,) px ``(col, row)``, the distal end of the centerline; NaN when not ok.
        heading: (2,) unit vector (x right, y up), the distal direction at the tip.
        bend_offset_px: D = cross2(shaft_dir, tip - shaft_point), px; > 0: tip left of the
            shaft's direction of travel.
        centerline_px: (N, 2) float px ``(col, row)``, proximal to distal; (0, 2) when not ok.
        shaft_point_px: (2,) px, A: centroid of the proximal 30 % of the centerline.
        shaft_dir: (2,) unit vector (x right, y up), the fitted shaft line, proximal to distal.
        shaft_k, shaft_b: the shaft line ``k x - y + b = 0`` in x-right, y-up px (y = -row);
            NaN for a vertical shaft.
        mask_area_px: catheter pixels in the mask (inside the searched region), px.
        roi: the region searched (the whole frame when no ROI was used or it fell back).
        proximal_by: how the proximal end was chosen (``"entry"``, ``"border"``,
            ``"straightness"``); ``""`` when not ok.
    """

    ok: bool
    failure: str
    tip_px: np.ndarray = field(default_factory=lambda: _NAN2.copy())
    heading: np.ndarray = field(default_factory=lambda: _NAN2.copy())
    bend_offset_px: float = float("nan")
    centerline_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    shaft_point_px: np.ndarray = field(default_factory=lambda: _NAN2.copy())
    shaft_dir: np.ndarray = field(default_factory=lambda: _NAN2.copy())
    shaft_k: float = float("nan")
    shaft_b: float = float("nan")
    mask_area_px: int = 0
    roi: Roi | None = None
    proximal_by: str = ""

    @property
    def heading_deg(self) -> float:
        """Tip heading, deg counter-clockwise from +x (x right, y up), in (-180, 180]."""
        return float(np.degrees(np.arctan2(self.heading[1], self.heading[0])))

    @property
    def tip_distance_px(self) -> float:
        """|D|, the paper's d': distance from the tip to the shaft line, px."""
        return abs(self.bend_offset_px)


def failed(reason: str, *, mask_area_px: int = 0, roi: Roi | None = None) -> PoseEstimate:
    """A :class:`PoseEstimate` with ``ok=False`` and NaN geometry."""
    return PoseEstimate(ok=False, failure=reason, mask_area_px=mask_area_px, roi=roi)


def _proximal_part(centerline_px: np.ndarray, fraction: float) -> np.ndarray:
    """The first ``fraction`` of an (N, 2) centerline by arc length, at least 2 points."""
    s = arc_length(centerline_px)
    n = max(2, int(np.searchsorted(s, fraction * s[-1], side="right")))
    return centerline_px[:n]


def shaft_at_bend(
    centerline_px: np.ndarray, fraction: float, bend_px: float | None, window_px: float
) -> ShaftLine:
    """The proximal shaft line that D is measured from.

    With ``bend_px`` (the bend's length in the image, px) known: the line through the point
    where the bend starts, along the shaft's tangent there (a quadratic fitted to the
    ``window_px`` of shaft before it, differentiated at its end, as for the tip heading). That
    tangent is what the bend turns away from. A long catheter follows curved vessels, so a line
    through the proximal 30 % of the whole centerline (``bend_px=None``, the paper's rule,
    also the fallback when too little shaft is visible) points elsewhere.
    """
    if bend_px is not None:
        s = arc_length(centerline_px)
        end = s[-1] - bend_px
        shaft = centerline_px[s <= end]
        if end >= window_px and len(shaft) >= 3:
            line = fit_shaft_line(shaft[arc_length(shaft) >= end - window_px])
            direction = tip_heading(shaft, window_px)
            point = shaft[-1].copy()
            xy = np.array([point[0], -point[1]])
            k = float(direction[1] / direction[0]) if abs(direction[0]) > 1e-6 else float("nan")
            b = float(xy[1] - k * xy[0])
            return ShaftLine(point, direction, k, b, line.rms_px)
    return fit_shaft_line(_proximal_part(centerline_px, fraction))


def _near_edge(p: np.ndarray, region: Roi, border_px: float) -> bool:
    """Whether px ``(col, row)`` lies within ``border_px`` of the region's outline."""
    c, r = p
    return bool(
        c - region.col0 < border_px
        or region.col1 - 1 - c < border_px
        or r - region.row0 < border_px
        or region.row1 - 1 - r < border_px
    )


def orient_centerline(
    centerline_px: np.ndarray,
    region: Roi,
    *,
    entry_px: np.ndarray | None = None,
    frame_shape: tuple[int, int] | None = None,
    shaft_fraction: float = 0.3,
    border_px: float = _EDGE_PX,
) -> tuple[np.ndarray, str] | None:
    """Order a centerline proximal to distal.

    Rules, in order:

    1. the insertion point ``entry_px`` lies inside the searched region: the nearer end is
       proximal;
    2. exactly one end lies on the region's outline (the catheter continues beyond it towards
       the insertion point): that end is proximal;
    3. both ends on the outline of an ROI smaller than the frame: None (the tip may be outside
       the ROI; search the whole frame instead);
    4. otherwise the end nearer ``entry_px`` if given, else the paper's rule: the end whose
       ``shaft_fraction`` fits a line better (the straight shaft, not the bend) is proximal.

    Args:
        centerline_px: (N, 2) px ``(col, row)``, either orientation.
        region: the region that was searched (an ROI or the whole frame).
        entry_px: (2,) px, the insertion point (may lie outside the frame), or None.
        frame_shape: (H, W) of the frame, px; tells an ROI from the whole frame.
        shaft_fraction: fraction of the arc length per end for the straightness rule.
        border_px: distance to the outline that counts as touching it, px.

    Returns:
        ``(centerline proximal-first, rule)``, rule one of ``"entry"``, ``"border"``,
        ``"straightness"``; or None (rule 3).
    """
    c = np.asarray(centerline_px, dtype=float)
    ends = (c[0], c[-1])
    entry = None if entry_px is None else np.asarray(entry_px, dtype=float)[:2]

    def by_entry() -> tuple[np.ndarray, str]:
        d0, d1 = (float(np.hypot(*(e - entry))) for e in ends)
        return (c if d0 <= d1 else c[::-1], BY_ENTRY)

    if entry is not None and (
        region.col0 <= entry[0] < region.col1 and region.row0 <= entry[1] < region.row1
    ):
        return by_entry()
    cut = [_near_edge(e, region, border_px) for e in ends]
    if cut[0] != cut[1]:
        return (c if cut[0] else c[::-1], BY_BORDER)
    is_roi = frame_shape is not None and region.shape != tuple(frame_shape[:2])
    if cut[0] and is_roi:
        return None
    if entry is not None:
        return by_entry()
    rms_first = fit_shaft_line(_proximal_part(c, shaft_fraction)).rms_px
    rms_last = fit_shaft_line(_proximal_part(c[::-1], shaft_fraction)).rms_px
    return (c if rms_first <= rms_last else c[::-1], BY_STRAIGHTNESS)


def _accepts_roi(segmenter: Segmenter) -> bool:
    """Whether ``segmenter`` takes a second (roi) argument; asked once per segmenter
    (``inspect.signature`` costs more than thresholding a small ROI)."""
    known = _ACCEPTS_ROI.get(id(segmenter))
    if known is not None and known[0] is segmenter:
        return known[1]
    try:
        params = list(inspect.signature(segmenter).parameters.values())
    except (TypeError, ValueError):  # some builtins have no signature: assume the protocol
        return True
    if len(_ACCEPTS_ROI) >= 64:
        _ACCEPTS_ROI.clear()
    # the segmenter is held with its answer, so its id cannot be reused meanwhile
    _ACCEPTS_ROI[id(segmenter)] = (segmenter, _params_accept_roi(params))
    return _ACCEPTS_ROI[id(segmenter)][1]


_ACCEPTS_ROI: dict[int, tuple[object, bool]] = {}


def _params_accept_roi(params: list[inspect.Parameter]) -> bool:
    positional = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    return sum(p.kind in positional for p in params) >= 2 or any(
        p.kind == inspect.Parameter.VAR_POSITIONAL for p in params
    )


def _trim_cut_end(centerline_px: np.ndarray, area_px: int) -> np.ndarray:
    """Drop the first two catheter widths of a centerline whose proximal end is cut.

    Where the region's outline cuts the catheter obliquely, thinning bends the skeleton's end
    into the acute corner of the cut; that hook, about one width long, would tilt the shaft
    line. The width is estimated as mask area / centerline length, px.
    """
    s = arc_length(centerline_px)
    trim = 2.0 * area_px / max(s[-1], 1.0)
    keep = s >= trim
    return centerline_px[keep] if np.count_nonzero(keep) >= 3 else centerline_px


def _estimate_in(
    frame: np.ndarray,
    region: Roi,
    *,
    segmenter: Segmenter,
    entry_px: np.ndarray | None,
    shaft_fraction: float,
    bend_px: float | None,
    shaft_window_px: float,
    heading_arc_px: float,
    smooth_window_px: int,
    min_length_px: float,
    is_roi: bool,
) -> PoseEstimate | None:
    """One pose estimate within ``region``; None when an ROI search must be widened."""
    if not is_roi:
        mask = segmenter(frame)
    elif _accepts_roi(segmenter):
        mask = segmenter(frame, region)
    else:  # a plain ``f(frame)`` segmenter: correct, only without the ROI's speed-up
        mask = segmenter(frame)
    if not isinstance(mask, np.ndarray) or mask.shape != frame.shape:
        raise PerceptionError(
            f"segmenter {segmenter!r} must return a bool mask of the frame's shape "
            f"{frame.shape}, got {getattr(mask, 'shape', type(mask).__name__)}"
        )
    sub = np.ascontiguousarray(mask[region.slices], dtype=bool)
    area = int(np.count_nonzero(sub))
    if area == 0:
        return None if is_roi else failed(FAIL_NO_CATHETER, roi=region)
    x, y, w, h = cv2.boundingRect(sub.view(np.uint8))
    centerline = extract_centerline(sub[y : y + h, x : x + w], window_px=smooth_window_px)
    centerline = centerline + region.offset_px + np.array([x, y], dtype=float)
    if len(centerline) < 3 or arc_length(centerline)[-1] < min_length_px:
        return None if is_roi else failed(FAIL_NO_TIP, mask_area_px=area, roi=region)
    oriented = orient_centerline(
        centerline,
        region,
        entry_px=entry_px,
        frame_shape=frame.shape,
        shaft_fraction=shaft_fraction,
    )
    if oriented is None:
        return None
    centerline, rule = oriented
    if _near_edge(centerline[0], region, _EDGE_PX):
        centerline = _trim_cut_end(centerline, area)
    shaft = shaft_at_bend(centerline, shaft_fraction, bend_px, shaft_window_px)
    tip = centerline[-1].copy()
    return PoseEstimate(
        ok=True,
        failure="",
        tip_px=tip,
        heading=tip_heading(centerline, heading_arc_px),
        bend_offset_px=bend_offset(tip, shaft.point_px, shaft.direction),
        centerline_px=centerline,
        shaft_point_px=shaft.point_px,
        shaft_dir=shaft.direction,
        shaft_k=shaft.k,
        shaft_b=shaft.b,
        mask_area_px=area,
        roi=region,
        proximal_by=rule,
    )


def estimate_pose(
    frame: np.ndarray,
    *,
    segmenter: Segmenter = segment_threshold,
    entry_px: np.ndarray | tuple[float, float] | None = None,
    last_tip_px: np.ndarray | tuple[float, float] | None = None,
    roi_half_px: int = 160,
    shaft_fraction: float = 0.3,
    bend_px: float | None = None,
    shaft_window_px: float = 30.0,
    heading_arc_px: float = 40.0,
    smooth_window_px: int = 15,
    min_length_px: float = 30.0,
) -> PoseEstimate:
    """Estimate the catheter's tip pose and bend offset in one camera frame.

    Args:
        frame: (H, W) uint8 grayscale camera frame.
        segmenter: ``(frame, roi=None) -> (H, W) bool`` mask (see
            :class:`~cathlog.vision.segment.Segmenter`); the classical threshold by default. A
            one-argument ``f(frame)`` works too; with an ROI it then segments the whole frame.
        entry_px: (2,) px ``(col, row)``, the insertion point (the catheter's proximal end; it
            may lie outside the frame); None to rely on the image border and straightness.
        last_tip_px: (2,) px, the previous tip: when given, only a square of side
            ``2 * roi_half_px`` around it is searched, falling back to the whole frame when the
            catheter's tip is not found inside it.
        roi_half_px: half the ROI's side, px.
        shaft_fraction: fraction of the centerline's arc length, from the proximal end, that
            the shaft line is fitted to (paper: 30 %); of the visible part when an ROI is
            searched, which keeps the fit near the bend.
        bend_px: the catheter's bend length in the image, px (the robot knows its catheter):
            when given, the shaft line is fitted to the ``shaft_window_px`` of centerline just
            proximal to the bend (see :func:`shaft_at_bend`); None: the paper's 30 %.
        shaft_window_px: length of that shaft stretch, px.
        heading_arc_px: distal stretch used for the tip heading, px; 40 px stays within the
            ~100 px constant-curvature bend, where a quadratic fits exactly enough.
        smooth_window_px: Savitzky-Golay window, px (path samples).
        min_length_px: shortest centerline accepted as a catheter, px.

    Returns:
        A :class:`PoseEstimate`; ``ok=False`` with ``failure`` set for a frame that is empty,
        saturated, black or featureless (``"bad_frame"``), without a catheter
        (``"no_catheter"``) or with a fragment too short for a tip (``"no_tip"``).

    Raises:
        PerceptionError: ``frame`` is not an (H, W) uint8 array, or the segmenter returned a
            mask of another shape.
    """
    reason = check_frame(frame)
    if reason:
        return failed(reason)
    entry = None if entry_px is None else np.asarray(entry_px, dtype=float)
    kwargs = {
        "segmenter": segmenter,
        "entry_px": entry,
        "shaft_fraction": shaft_fraction,
        "bend_px": bend_px,
        "shaft_window_px": shaft_window_px,
        "heading_arc_px": heading_arc_px,
        "smooth_window_px": smooth_window_px,
        "min_length_px": min_length_px,
    }
    if last_tip_px is not None and np.all(np.isfinite(np.asarray(last_tip_px, dtype=float))):
        roi = roi_around(np.asarray(last_tip_px, dtype=float), roi_half_px, frame.shape)
        if min(roi.shape) >= 3 and roi.shape != frame.shape:
            estimate = _estimate_in(frame, roi, is_roi=True, **kwargs)
            if estimate is not None:
                return estimate
    estimate = _estimate_in(frame, full_roi(frame.shape), is_roi=False, **kwargs)
    assert estimate is not None  # a whole-frame search always decides
    return estimate
