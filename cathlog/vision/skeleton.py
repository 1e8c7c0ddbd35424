"""Skeleton and sub-pixel centerline of a catheter mask (paper, "Skeleton Extraction").

The mask is thinned to a one-pixel skeleton (scikit-image's Zhang-Suen thinning, the
conditions the paper lists), the longest path through the skeleton is found by breadth-first
search, and a Savitzky-Golay filter turns that pixel path into a smooth sub-pixel centerline.

All point arrays are pixels ``(col, row)``; masks and skeletons are (H, W) bool.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.signal import savgol_filter
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from skimage.morphology import skeletonize

# The 4 "forward" neighbour offsets (drow, dcol); with their opposites they are the 8-neighbours.
_FORWARD = ((0, 1), (1, -1), (1, 0), (1, 1))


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
        (1 for a side neighbour, sqrt 2 for a diagonal one).
    """
    rc = np.argwhere(skeleton)
    n = len(rc)
    index = np.full(skeleton.shape, -1, dtype=np.int64)
    index[rc[:, 0], rc[:, 1]] = np.arange(n)
    h, w = skeleton.shape
    src, dst, step = [], [], []
    for dr, dc in _FORWARD:
        r2, c2 = rc[:, 0] + dr, rc[:, 1] + dc
        inside = (r2 >= 0) & (r2 < h) & (c2 >= 0) & (c2 < w)
        j = np.full(n, -1, dtype=np.int64)
        j[inside] = index[r2[inside], c2[inside]]
        linked = j >= 0
        src.append(np.nonzero(linked)[0])
        dst.append(j[linked])
        step.append(np.full(np.count_nonzero(linked), np.hypot(dr, dc)))
    i, j, d = np.concatenate(src), np.concatenate(dst), np.concatenate(step)
    adj = coo_matrix(
        (np.concatenate([d, d]), (np.concatenate([i, j]), np.concatenate([j, i]))), shape=(n, n)
    )
    return rc, adj.tocsr()


def _farthest(adj: object, start: int) -> tuple[int, np.ndarray]:
    """Search from ``start``: the farthest node along the skeleton and the predecessors."""
    dist, pred = dijkstra(adj, directed=False, indices=start, return_predecessors=True)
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
    return savgol_filter(pts, win, polyorder, axis=0, mode="interp")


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
