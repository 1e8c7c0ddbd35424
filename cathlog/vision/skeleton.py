"""Skeleton and sub-pixel centerline of a catheter mask (paper, "Skeleton Extraction").

The mask is thinned to a one-pixel skeleton (scikit-image's Zhang-Suen thinning, the
conditions the paper lists), the longest path through the skeleton is found by breadth-first
search, and a Savitzky-Golay filter turns that pixel path into a smooth sub-pixel centerline.

All point arrays are pixels ``(col, row)``; masks and skeletons are (H, W) bool.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np
from scipy.linalg import lstsq
from scipy.ndimage import convolve1d
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from skimage.morphology import skeletonize

# The 8 neighbour offsets (drow, dcol) in raster order, and the step length to each, px.
_ALL = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))
_STEP = np.array([np.hypot(dr, dc) for dr, dc in _ALL])


def distance_transform(mask: np.ndarray) -> np.ndarray:
    """Exact Euclidean distance of each non-zero pixel to the nearest zero pixel, px.

    Args:
        mask: (H, W) uint8, non-zero inside.

    Returns:
        (H, W) float32.

    OpenCV's precise transform (Felzenszwalb's algorithm, ``DIST_MASK_PRECISE``), snapped to
    the exact value: on the pixel grid every distance is sqrt(k) for an integer k, and
    OpenCV's float32 result varies from call to call in its last bit (its SIMD path depends
    on where the buffers lie in memory), which made the skeleton's Q1, and with it the
    centerline, differ between two runs on the same frame. Rounding d² to k and taking
    sqrt(k) gives the exact value, the same on every call (and scipy's exact EDT's).
    """
    d = cv2.distanceTransform(mask, cv2.DIST_L2, cv2.DIST_MASK_PRECISE).astype(np.float64)
    return np.sqrt(np.rint(d * d)).astype(np.float32)


def skeletonize_mask(mask: np.ndarray) -> np.ndarray:
    """One-pixel-wide 8-connected skeleton of an (H, W) bool mask, (H, W) bool."""
    return skeletonize(np.asarray(mask, bool))


def skeleton_graph(skeleton: np.ndarray) -> tuple[np.ndarray, object]:
    """The skeleton's pixels as a graph, each pixel linked to its 8-neighbours.

    Args:
        skeleton: (H, W) bool.

    Returns:
        ``(rc, adjacency)``: (n, 2) int ``(row, col)`` of the n skeleton pixels and an (n, n)
        scipy sparse CSR adjacency matrix, symmetric, weighted by the step length in px
        (1 for a side neighbour, sqrt 2 for a diagonal one), in canonical form (each row's
        columns sorted, no duplicates): built row by row, the neighbours in raster order.
    """
    rc = np.argwhere(skeleton)
    n = len(rc)
    h, w = skeleton.shape
    # node index per pixel, -1 elsewhere, with a border of -1 so every neighbour is inside
    index = np.full((h + 2, w + 2), -1, dtype=np.int64)
    index[rc[:, 0] + 1, rc[:, 1] + 1] = np.arange(n)
    neighbours = np.stack([index[rc[:, 0] + 1 + dr, rc[:, 1] + 1 + dc] for dr, dc in _ALL], 1)
    linked = neighbours >= 0
    indptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(np.count_nonzero(linked, axis=1), out=indptr[1:])
    adj = csr_matrix(
        (
            np.broadcast_to(_STEP, (n, len(_ALL)))[linked],
            neighbours[linked].astype(np.int32),
            indptr,
        ),
        shape=(n, n),
    )
    return rc, adj


def _farthest(adj: object, start: int) -> tuple[int, np.ndarray]:
    """Search from ``start``: the farthest node along the skeleton and the predecessors."""
    # the graph is symmetric, so its directed search is the undirected one (scipy's undirected
    # mode also scans the transpose, which relaxes the same edges again; half the cost)
    dist, pred = dijkstra(adj, directed=True, indices=start, return_predecessors=True)
    dist[~np.isfinite(dist)] = -1.0  # other components are not reachable
    return int(np.argmax(dist)), pred


def _trace(pred: np.ndarray, start: int, end: int) -> list[int]:
    """Node indices from ``start`` to ``end`` along a BFS predecessor array rooted at start."""
    path = [end]
    while path[-1] != start:
        path.append(int(pred[path[-1]]))
    return path[::-1]


def longest_skeleton_path(skeleton: np.ndarray, distance: np.ndarray | None = None) -> np.ndarray:
    """The paper's Q1/Q2 longest path through a skeleton, as pixels.

    Paper: Q1 is the skeleton pixel with the largest Euclidean distance-transform value (the
    most central point of the thickest part, i.e. certainly on the catheter body rather than a
    spur), Q2 the skeleton endpoint farthest from Q1 along the skeleton, and the centerline the
    longest path to Q2 found by breadth-first search. Taken literally, the path Q1 -> Q2 covers
    only the part of the catheter beyond Q1; so the path is extended the way the longest path
    in a tree is found: a second BFS from Q2 gives the farthest pixel Q3, and Q2 -> Q3 is the
    skeleton's diameter through Q1's component. A spur (a short side branch from mask noise)
    is never on it unless it is longer than the stretch of catheter it branches off towards
    the nearer end, which thinning of an 11 px catheter does not produce.

    The search is the paper's breadth-first search with each step weighted by its length
    (1 px sideways, sqrt 2 px diagonally; Dijkstra): with unit steps a shortest path may cut
    a corner through the root pixel of a spur, and "farthest" would count pixels, not px.

    Args:
        skeleton: (H, W) bool, one pixel wide.
        distance: (H, W) float, the mask's distance transform, px; None ranks Q1 candidates by
            the skeleton itself (first pixel).

    Returns:
        (N, 2) int px ``(col, row)`` from Q2 to Q3 (which end is proximal is decided later);
        (0, 2) for an empty skeleton.
    """
    rc, adj = skeleton_graph(skeleton)
    if len(rc) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    q1 = int(np.argmax(distance[rc[:, 0], rc[:, 1]])) if distance is not None else 0
    q2, _ = _farthest(adj, q1)
    q3, pred = _farthest(adj, q2)
    path = _trace(pred, q2, q3)
    return rc[path][:, ::-1].copy()


def smooth_path(path_px: np.ndarray, window_px: int = 15, polyorder: int = 2) -> np.ndarray:
    """Savitzky-Golay smoothing of a pixel path into a sub-pixel centerline.

    Args:
        path_px: (N, 2) px ``(col, row)``, consecutive 8-neighbours.
        window_px: filter window in path samples (~px); shrunk to the path length when longer.
        polyorder: polynomial order of the filter.

    Returns:
        (N, 2) float px ``(col, row)``; the path unchanged (as float) when N <= polyorder + 1.
    """
    pts = np.asarray(path_px, dtype=float)
    n = len(pts)
    win = min(window_px, n if n % 2 else n - 1)
    if win <= polyorder:
        return pts
    # mode="interp" fits the end windows with the same polynomial rather than padding, so the
    # ends (the tip) are not pulled inwards
    return _savgol_interp(pts, win, polyorder)


@lru_cache(maxsize=64)
def _savgol_parts(window: int, polyorder: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """What scipy's ``savgol_filter(mode="interp")`` computes afresh per call and which depends
    on the window only: the filter's coefficients (``savgol_coeffs``) and the edge fits' scaled
    Vandermonde matrix
    (``scipy.signal._polyutils.polyfit``'s ``lhs``, ``scale`` and ``rcond``). Read-only."""
    coeffs = _savgol_coeffs(window, polyorder)
    x = np.arange(0, window, dtype=np.float64)
    powers = np.flip(np.arange(polyorder + 1, dtype=np.float64))
    lhs = x[:, None] ** powers[None, :]
    scale = np.sqrt(np.sum(lhs * lhs, axis=0))
    lhs /= scale
    for a in (coeffs, lhs, scale):
        a.flags.writeable = False
    return coeffs, lhs, scale, x.shape[0] * np.finfo(np.float64).eps


def _savgol_coeffs(window: int, polyorder: int) -> np.ndarray:
    """``scipy.signal.savgol_coeffs(window, polyorder)`` (smoothing, no derivative), its steps:
    without importing ``scipy.signal``, which takes ~0.4 s (``scipy.stats`` with it) at the
    start of every run that perceives."""
    half, odd = divmod(window, 2)
    pos = half if odd else half - 0.5
    x = np.flip(np.arange(-pos, window - pos, dtype=np.float64))  # use="conv"
    a = x ** np.arange(polyorder + 1, dtype=np.float64).reshape(-1, 1)
    y = np.zeros(polyorder + 1, dtype=np.float64)
    y[0] = 1.0
    return lstsq(a, y, cond=np.finfo(np.float64).eps)[0]


def _savgol_interp(pts: np.ndarray, window: int, polyorder: int) -> np.ndarray:
    """``scipy.signal.savgol_filter(pts, window, polyorder, axis=0, mode="interp")`` of an
    (N, 2) float64 path, N >= window, bit for bit: scipy 1.18's steps (a convolution, then each
    end's ``window`` samples fitted by least squares and the polynomial evaluated on its
    ``window // 2`` outer samples), the per-window parts computed once (a third of its cost
    was recomputing them and its array-API dispatch). ``tests/vision/test_skeleton.py``
    compares it with scipy's."""
    coeffs, lhs, scale, rcond = _savgol_parts(window, polyorder)
    y = convolve1d(pts, coeffs, axis=0, mode="constant")
    n, half = len(pts), window // 2
    for start, first, stop in ((0, 0, half), (n - window, n - half, n)):
        c = lstsq(lhs, pts[start : start + window], cond=rcond)[0]
        c = (c.T / scale).T
        at = np.arange(first - start, stop - start, dtype=c.dtype).reshape(-1, 1)
        values = np.zeros_like(at)
        for j in range(c.shape[0]):  # polyval, Horner's rule as scipy's
            values = values * at + c[j, ...]
        y[first:stop] = values / 1.0
    return y


def extract_centerline(mask: np.ndarray, *, window_px: int = 15, polyorder: int = 2) -> np.ndarray:
    """Sub-pixel centerline of a catheter mask: thinning, longest path, Savitzky-Golay.

    Args:
        mask: (H, W) bool catheter mask (one component is expected; others are ignored unless
            they hold the thickest point).
        window_px, polyorder: see :func:`smooth_path`.

    Returns:
        (N, 2) float px ``(col, row)`` in the mask's own pixel frame, from one end to the other
        (orientation unspecified); (0, 2) when the mask is empty.
    """
    mask_u8 = np.asarray(mask, bool).astype(np.uint8)
    if not mask_u8.any():
        return np.zeros((0, 2))
    # 1-px zero border: thinning and the distance transform treat the image edge as background
    padded = np.pad(mask_u8, 1)
    dist = distance_transform(padded)
    path = longest_skeleton_path(skeletonize_mask(padded), dist)
    return smooth_path(path - 1, window_px, polyorder)
