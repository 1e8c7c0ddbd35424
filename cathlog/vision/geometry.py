"""Tip, shaft line, bend offset D and the D -> rotation mapping (paper, "Control Input Mapping").

Frames and units:

- points are pixels ``(col, row)`` (row down), as numpy indexes them;
- directions and cross products are in the x-right, y-up frame: x = col, y = -row;
- ``cross2(a, b) = a_x b_y - a_y b_x`` in that frame, so > 0 means b is counter-clockwise of
  a (to the left of the direction of travel a).

Bend offset: ``D = cross2(shaft_dir, P - A)`` (px), A a point on the proximal shaft line,
``shaft_dir`` its unit direction from proximal to distal, P the tip. ``|D|`` is the paper's
``d'``, the distance from the tip to the shaft line; D > 0 when the tip lies left of the
direction of travel.

Relation to the paper's eq. 5: it takes A(0, b) and B(1, k + b) on the line kx - y + b = 0
and signs d' by the cross product AB x AP. AB = (1, k) always points towards +x, so the
paper's D equals ours when the shaft runs towards +x (x-component of ``shaft_dir`` > 0) and
is its negative when the shaft runs towards -x; a vertical shaft has no (k, b) and eq. 5 is
undefined, ours is not. :func:`paper_bend_offset` evaluates eq. 5 literally.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cathlog.errors import ConfigError


def px_to_xy(points_px: np.ndarray) -> np.ndarray:
    """Pixels ``(col, row)`` to the x-right, y-up frame ``(x, y) = (col, -row)``; shape kept."""
    p = np.asarray(points_px, dtype=float)
    return np.stack([p[..., 0], -p[..., 1]], axis=-1)


def xy_to_px(vectors_xy: np.ndarray) -> np.ndarray:
    """The inverse of :func:`px_to_xy` (the map is its own inverse); shape kept."""
    return px_to_xy(vectors_xy)


def cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray | float:
    """2-D cross product ``a_x b_y - a_y b_x`` over the last axis (both in the same frame)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def arc_length(points_px: np.ndarray) -> np.ndarray:
    """(N,) cumulative arc length along an (N, 2) polyline, px, starting at 0."""
    p = np.asarray(points_px, dtype=float)
    if len(p) == 0:
        return np.zeros(0)
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])


@dataclass(frozen=True, eq=False)
class ShaftLine:
    """A total-least-squares line through the proximal shaft.

    Attributes:
        point_px: (2,) px ``(col, row)``, the centroid of the fitted points (A).
        direction: (2,) unit vector (x right, y up), oriented from proximal to distal.
        k, b: the paper's line ``k x - y + b = 0`` in the x-right, y-up frame (y = -row),
            px; NaN when the shaft is vertical in the image (|direction x| < 1e-6).
        rms_px: RMS distance of the fitted points from the line, px (straightness).
    """

    point_px: np.ndarray
    direction: np.ndarray
    k: float
    b: float
    rms_px: float


def fit_shaft_line(points_px: np.ndarray) -> ShaftLine:
    """Fit a line to ordered points by PCA (total least squares), so vertical shafts work.

    Args:
        points_px: (N, 2) px ``(col, row)``, N >= 2, ordered proximal to distal.

    Returns:
        The :class:`ShaftLine`, its direction pointing from the first towards the last point.
    """
    xy = px_to_xy(points_px)
    if len(xy) < 2:
        raise ValueError(f"a line needs >= 2 points, got {len(xy)}")
    centroid = xy.mean(axis=0)
    _, sv, vt = np.linalg.svd(xy - centroid, full_matrices=False)
    direction = vt[0]
    if np.dot(direction, xy[-1] - xy[0]) < 0:
        direction = -direction
    rms = float(sv[1] / np.sqrt(len(xy))) if len(sv) > 1 else 0.0
    if abs(direction[0]) < 1e-6:
        k = b = float("nan")
    else:
        k = float(direction[1] / direction[0])
        b = float(centroid[1] - k * centroid[0])
    return ShaftLine(xy_to_px(centroid), direction, k, b, rms)


def bend_offset(tip_px: np.ndarray, shaft_point_px: np.ndarray, shaft_dir: np.ndarray) -> float:
    """Signed bend offset ``D = cross2(shaft_dir, P - A)``, px.

    Args:
        tip_px: (2,) px ``(col, row)``, P.
        shaft_point_px: (2,) px ``(col, row)``, A, any point on the shaft line.
        shaft_dir: (2,) unit vector (x right, y up), proximal to distal.

    Returns:
        D, px: > 0 when the tip is left of the direction of travel; ``|D|`` = paper's d'.
    """
    return float(cross2(shaft_dir, px_to_xy(tip_px) - px_to_xy(shaft_point_px)))


def paper_bend_offset(tip_px: np.ndarray, k: float, b: float) -> float:
    """Eq. 5 literally: d' signed by AB x AP with A(0, b), B(1, k + b), in x-right, y-up.

    Equals :func:`bend_offset` when the shaft runs towards +x, its negative otherwise.

    Args:
        tip_px: (2,) px ``(col, row)``, P.
        k, b: slope and intercept of ``k x - y + b = 0`` (x right, y up), px.
    """
    p = px_to_xy(tip_px)
    a = np.array([0.0, b])
    ab = np.array([1.0, k + b]) - a
    ap = p - a
    d_unsigned = abs(k * p[0] - p[1] + b) / np.hypot(k, 1.0)
    return float(np.sign(cross2(ab, ap)) * d_unsigned)


def tip_heading(centerline_px: np.ndarray, arc_px: float = 20.0) -> np.ndarray:
    """Distal direction at the tip from the last ``arc_px`` of the centerline.

    A quadratic in arc length is fitted to the last stretch and differentiated at the tip: on a
    constant-curvature bend a chord over L px lags the tip tangent by half the turn over L,
    a quadratic does not.

    Args:
        centerline_px: (N, 2) px ``(col, row)``, proximal to distal, N >= 2.
        arc_px: length of the distal stretch used, px.

    Returns:
        (2,) unit vector (x right, y up).
    """
    s = arc_length(centerline_px)
    keep = s >= s[-1] - arc_px
    if np.count_nonzero(keep) < 2:
        keep[-2:] = True
    xy = px_to_xy(centerline_px[keep])
    t = s[keep] - s[-1]
    deg = 2 if len(t) >= 5 else 1
    d = np.array([np.polyfit(t, xy[:, i], deg)[deg - 1] for i in range(2)])
    norm = np.hypot(*d)
    if norm < 1e-9:
        d, norm = xy[-1] - xy[0], np.hypot(*(xy[-1] - xy[0]))
    return d / norm


def rotation_from_offset(d_px: float | np.ndarray, d_max_px: float) -> float | np.ndarray:
    """G(D): the bend's rotation angle about the shaft from the signed offset, deg in [0, 180].

    Physical model (paper): the tip P of a fixed bend rotated by θ about the shaft projects
    at ``d' = |y cos θ - z sin θ|`` from the shaft line; with the bend in the image plane at
    θ = 0 (z = 0, y = D_max) the signed offset is ``D = D_max cos θ``, so
    ``θ = arccos(clip(D / D_max, -1, 1))``: 0 deg = bend fully to the left of the direction of
    travel, 90 deg = bend towards or away from the camera (D = 0), 180 deg = fully right.

    The image is 2-D: θ and -θ (bend tilted towards or away from the camera) give the same D,
    so G returns the angle in [0, 180] and the sign of the out-of-plane tilt is unobservable
    from one view; the controller must resolve it by the direction in which D changes as it
    rotates.

    Args:
        d_px: signed bend offset D, px (scalar or array).
        d_max_px: the catheter's largest offset, px (the bend's D when it lies in the image
            plane), > 0.
    """
    if not d_max_px > 0:
        raise ConfigError(f"d_max_px must be > 0 px (the bend's largest offset), got {d_max_px}")
    ratio = np.clip(np.asarray(d_px, dtype=float) / d_max_px, -1.0, 1.0)
    out = np.degrees(np.arccos(ratio))
    return float(out) if out.ndim == 0 else out


def rotation_error_linear(
    e_px: float | np.ndarray, e_max_px: float = 80.0, deg_per_px: float = 1.125
) -> float | np.ndarray:
    """The paper's linear map of a pixel error to a rotation error, ``(E_max - E) x 1.125``, deg.

    Paper III-A: ``E in [0, 80] -> e in [0, 90 deg]``, ``e = (80 - E) x 1.125 deg/px``.

    Args:
        e_px: E, px (scalar or array).
        e_max_px: E_max, px.
        deg_per_px: slope, deg/px.
    """
    out = (e_max_px - np.asarray(e_px, dtype=float)) * deg_per_px
    return float(out) if out.ndim == 0 else out
