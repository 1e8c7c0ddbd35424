"""Skeleton, longest path (no spurs) and Savitzky-Golay centerline on drawn masks."""

from __future__ import annotations

import cv2
import numpy as np

from cathlog.vision import extract_centerline, longest_skeleton_path, smooth_path


def _skeleton_with_spur() -> np.ndarray:
    """A 1-px line from (5, 20) to (95, 20) with a 15 px spur up from (50, 20)."""
    img = np.zeros((40, 100), np.uint8)
    cv2.line(img, (5, 20), (95, 20), 1, 1)
    cv2.line(img, (50, 19), (50, 5), 1, 1)
    return img.astype(bool)


def test_longest_path_follows_the_line_not_the_spur():
    skel = _skeleton_with_spur()
    path = longest_skeleton_path(skel)
    ends = {tuple(path[0]), tuple(path[-1])}
    assert ends == {(5, 20), (95, 20)}
    assert not np.any(path[:, 1] < 20)  # no pixel of the spur
    assert len(path) == 91


def test_longest_path_ignores_the_spur_even_when_q1_is_on_it():
    skel = _skeleton_with_spur()
    distance = np.zeros(skel.shape)
    distance[5, 50] = 10.0  # the spur's tip is the most "central" pixel
    path = longest_skeleton_path(skel, distance)
    assert {tuple(path[0]), tuple(path[-1])} == {(5, 20), (95, 20)}


def test_longest_path_of_an_empty_skeleton_is_empty():
    assert longest_skeleton_path(np.zeros((10, 10), bool)).shape == (0, 2)


def test_centerline_of_a_bar_is_its_axis_at_subpixel_precision():
    mask = np.zeros((60, 200), bool)
    mask[25:36, 20:181] = True  # an 11 px wide bar, axis at row 30
    c = extract_centerline(mask)
    assert c.dtype == float and c.shape[1] == 2
    # thinning hooks a square end towards a corner by about a pixel; the body is exact
    assert np.allclose(c[:, 1], 30.0, atol=1.0)
    assert np.allclose(c[10:-10, 1], 30.0, atol=0.25)
    assert abs(c[:, 0].min() - 20) < 8 and abs(c[:, 0].max() - 180) < 8


def test_centerline_of_a_diagonal_is_smooth():
    img = np.zeros((200, 200), np.uint8)
    cv2.line(img, (20, 30), (180, 150), 1, 11)
    c = extract_centerline(img.astype(bool))
    # distance of each point from the drawn axis y = 30 + 0.75 (x - 20)
    dist = np.abs(0.75 * (c[:, 0] - 20) - (c[:, 1] - 30)) / 1.25
    assert np.median(dist) < 0.5


def test_smooth_path_keeps_short_paths_and_reduces_staircase():
    assert np.array_equal(smooth_path(np.array([[0, 0], [1, 1]])), [[0.0, 0.0], [1.0, 1.0]])
    steps = np.array([[i, i // 2] for i in range(40)])  # a 1:2 staircase
    smooth = smooth_path(steps, window_px=9)
    resid_raw = np.abs(steps[:, 1] - steps[:, 0] / 2.0)
    resid = np.abs(smooth[5:-5, 1] - smooth[5:-5, 0] / 2.0)
    assert resid.max() < resid_raw.max()


def test_savgol_is_scipys_bit_for_bit():
    """smooth_path's Savitzky-Golay (its window's parts computed once, issue 21) gives scipy's
    savgol_filter(mode="interp") to the bit, on pixel paths and on noisy float ones."""
    from scipy.signal import savgol_coeffs, savgol_filter

    from cathlog.vision.skeleton import _savgol_coeffs, _savgol_interp

    for window in range(3, 32):
        for order in range(min(window, 5)):
            assert np.array_equal(_savgol_coeffs(window, order), savgol_coeffs(window, order))

    rng = np.random.default_rng(2)
    paths = [np.cumsum(rng.integers(-1, 2, size=(int(n), 2)), 0) for n in rng.integers(15, 400, 40)]
    paths += [rng.normal(size=(int(n), 2)) * 300 for n in rng.integers(15, 50, 20)]
    for path in paths:
        pts = np.asarray(path, dtype=float)
        for window, order in ((15, 2), (7, 3), (5, 2), (15, 1)):
            expected = savgol_filter(pts, window, order, axis=0, mode="interp")
            assert np.array_equal(_savgol_interp(pts, window, order), expected)
        assert np.array_equal(smooth_path(path), savgol_filter(pts, 15, 2, axis=0, mode="interp"))


def test_skeleton_graph_is_the_canonical_csr_of_its_8_neighbours():
    from cathlog.vision.skeleton import skeleton_graph

    rng = np.random.default_rng(3)
    for _ in range(30):
        skeleton = rng.random((int(rng.integers(1, 40)), int(rng.integers(1, 40)))) < 0.5
        rc, adj = skeleton_graph(skeleton)
        assert np.array_equal(rc, np.argwhere(skeleton))
        dense = np.zeros((len(rc), len(rc)))
        for i, (r, c) in enumerate(rc):
            for j, (r2, c2) in enumerate(rc):
                if i != j and max(abs(r - r2), abs(c - c2)) == 1:
                    dense[i, j] = np.hypot(r - r2, c - c2)
        assert np.array_equal(adj.toarray(), dense)
        # what coo_matrix(...).tocsr() gave before: sorted columns, no duplicates, int32
        assert adj.has_canonical_format and adj.indices.dtype == np.int32
        canonical = adj.tocoo().tocsr()
        assert np.array_equal(adj.indices, canonical.indices)
        assert np.array_equal(adj.data, canonical.data)


def test_the_directed_search_of_the_symmetric_graph_is_the_undirected_one():
    """_farthest searches skeleton_graph's matrix as directed (half scipy's undirected cost):
    the distances and the predecessors, ties included, are the undirected search's."""
    from scipy.sparse.csgraph import dijkstra

    from cathlog.vision.skeleton import _farthest, skeleton_graph

    rng = np.random.default_rng(4)
    for _ in range(60):
        skeleton = rng.random((int(rng.integers(2, 50)), int(rng.integers(2, 50)))) < 0.6
        _rc, adj = skeleton_graph(skeleton)
        if adj.shape[0] == 0:
            continue
        for start in {0, adj.shape[0] // 2, adj.shape[0] - 1}:
            dist, pred = dijkstra(adj, directed=False, indices=start, return_predecessors=True)
            dist[~np.isfinite(dist)] = -1.0
            far, pred_far = _farthest(adj, start)
            assert far == int(np.argmax(dist)) and np.array_equal(pred_far, pred)
