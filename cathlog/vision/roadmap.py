"""Junctions from the vessel roadmap: the lumen mask's skeleton, and the roadmap image's shading.

**Forks.** The mask is thinned to its skeleton, short spurs (from bumps in the walls, or the
forks thinning leaves at a vessel's blunt or cut end) are pruned, and the skeleton's branch
points are clustered into one fork per junction region (clusters closer than the lumen's radius
are one region), kept only where at least three branches really leave it. In each region the
two most opposite branches are the parent's way through, and every other branch is a
daughter: its centerline, fitted as a line beyond the fork's distortion, is followed back to
the parent's skeleton, and where it meets it is that daughter's junction. So two daughters
leaving the parent close together (the renal arteries 5 mm apart) are two junctions, and a
junction sits on the parent's centerline where the catheter meets it, also on a curved parent
(the aortic arch).

**Shading** (:func:`roadmap_junctions`, from a contrast roadmap image: the vessels darkened by
the dye they hold, ``I = I0 exp(-mu T)``, see :mod:`cathlog.sim.camera`). A daughter running
towards (or away from) the camera over its parent leaves no mark on the mask, but its dye adds
to the parent's: the optical depth ``log(I0 / I)`` on the skeleton, divided by what a single
in-plane tube of the local width holds (calibrated on the image itself: the median over the
skeleton), exceeds 1 along the overlap. Each stretch of such excess ends, at the daughter's
origin, in a ramp (the daughter emerging from inside its parent), and elsewhere in a cut (its
end, or another vessel's); the ramp's end, extrapolated to zero excess, is the junction. The
detector sees only pixels: the image background is estimated from the image (a morphological
closing at low resolution), never from the phantom file.

Points are pixels ``(col, row)``; directions unit vectors in x-right, y-up.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.ndimage import median_filter
from scipy.sparse.csgraph import connected_components, dijkstra
from skimage.morphology import remove_small_holes, remove_small_objects

from cathlog.errors import ConfigError
from cathlog.vision.geometry import px_to_xy
from cathlog.vision.skeleton import distance_transform, skeleton_graph, skeletonize_mask

KIND_FORK = "fork"  # a junction seen in the mask's skeleton
KIND_SHADING = "shading"  # a junction seen in the roadmap's shading (a daughter over its parent)


def _degrees(adj: object) -> np.ndarray:
    return np.diff(adj.indptr)


def prune_spurs(
    skeleton: np.ndarray,
    min_length_px: float,
    *,
    distance: np.ndarray | None = None,
    relative: float = 0.0,
    passes: int = 2,
) -> np.ndarray:
    """Remove skeleton branches that end free and are shorter than a threshold.

    A branch is the run of pixels from an endpoint to the first branch point (>= 3
    neighbours). It is a spur, and removed, when shorter than
    ``max(min_length_px, relative * distance[branch point])``: a bump on a wall of local
    radius r makes a spur about r long, so scaling by the lumen's radius at the branch point
    separates spurs from real side branches in wide and narrow vessels alike. Isolated pieces
    shorter than ``min_length_px`` go too.

    Args:
        skeleton: (H, W) bool, one pixel wide.
        min_length_px: shortest branch kept, px.
        distance: (H, W) float distance transform of the mask, px; needed when relative > 0.
        relative: multiple of the local radius below which a branch is a spur.
        passes: pruning rounds (a spur of a spur needs two).

    Returns:
        (H, W) bool, the pruned skeleton (re-thinned).
    """
    skel = np.asarray(skeleton, bool).copy()
    for _ in range(passes):
        rc, adj = skeleton_graph(skel)
        if len(rc) == 0:
            break
        deg = _degrees(adj)
        indptr, indices = adj.indptr, adj.indices
        cap = min_length_px
        if distance is not None and relative > 0:
            cap = max(cap, relative * float(distance[rc[:, 0], rc[:, 1]].max()))
        remove: list[int] = []
        for end in np.nonzero(deg <= 1)[0]:
            path, prev, cur, junction = [], -1, int(end), -1
            while len(path) <= cap:
                if deg[cur] >= 3:
                    junction = cur
                    break
                path.append(cur)
                nxt = [int(n) for n in indices[indptr[cur] : indptr[cur + 1]] if n != prev]
                if not nxt:
                    break
                prev, cur = cur, nxt[0]
            if len(path) > cap:
                continue
            limit = min_length_px
            if junction >= 0 and distance is not None and relative > 0:
                limit = max(limit, relative * float(distance[rc[junction, 0], rc[junction, 1]]))
            if len(path) < limit:
                remove.extend(path)
        if not remove:
            break
        skel[rc[remove, 0], rc[remove, 1]] = False
        skel = skeletonize_mask(skel)
    return skel


def _branch_count(skeleton: np.ndarray, center_rc: np.ndarray, radius_px: float) -> int:
    """Number of skeleton branches crossing a ring of ``radius_px`` around ``center_rc``."""
    r0 = max(int(center_rc[0] - radius_px - 2), 0)
    c0 = max(int(center_rc[1] - radius_px - 2), 0)
    patch = skeleton[r0 : int(center_rc[0] + radius_px + 3), c0 : int(center_rc[1] + radius_px + 3)]
    rows, cols = np.mgrid[0 : patch.shape[0], 0 : patch.shape[1]]
    d = np.hypot(rows + r0 - center_rc[0], cols + c0 - center_rc[1])
    ring = (patch & (d >= radius_px - 1.0) & (d < radius_px + 1.0)).astype(np.uint8)
    n, _ = cv2.connectedComponents(ring, connectivity=8)
    return n - 1


def _branches(adj, degree: np.ndarray, members: set[int], max_steps: int) -> list[list[int]]:
    """Skeleton pixel paths leaving a junction cluster, each followed until the next junction,
    an end, or ``max_steps`` pixels."""
    out = []
    for m in members:
        for n in adj.indices[adj.indptr[m] : adj.indptr[m + 1]]:
            if n in members:
                continue
            path, prev, cur = [int(n)], m, int(n)
            while degree[cur] == 2 and len(path) < max_steps:
                nbrs = adj.indices[adj.indptr[cur] : adj.indptr[cur + 1]]
                nxt = int(nbrs[0] if nbrs[0] != prev else nbrs[1])
                prev, cur = cur, nxt
                path.append(cur)
            out.append(path)
    return out


def _line_fit(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mean, unit direction) of (N, 2) points by SVD."""
    mean = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - mean, full_matrices=False)
    return mean, vt[0]


def refine_junction(
    rc: np.ndarray,
    adj,
    members: np.ndarray,
    radius_px: float,
    *,
    near: float = 1.2,
    far: float = 3.5,
) -> np.ndarray | None:
    """Where the branches' centerlines cross, near a skeleton junction; (row, col) or None.

    The skeleton's junction is the centre of the largest disc inside the fork, up to a lumen
    radius or more (acute forks) from where the centerlines cross (the catheter's
    bifurcation). Each branch is traced along the skeleton from the junction and fitted by a
    line between ``near`` and ``far`` lumen radii from it, beyond the fork's distortion; the
    least-squares crossing of those lines is returned, or None when fewer than two branches
    are clean or the lines are (nearly) parallel.
    """
    degree = np.diff(adj.indptr)
    center = rc[members].mean(axis=0)
    r = max(radius_px, 2.0)
    normal_sum, rhs, lines = np.zeros((2, 2)), np.zeros(2), 0
    for path in _branches(adj, degree, set(members.tolist()), int(4 * far * r)):
        pts = rc[path].astype(float)
        d = np.hypot(*(pts - center).T)
        pts = pts[(d >= near * r) & (d <= far * r)]
        if len(pts) < 4:
            continue
        mean, direction = _line_fit(pts)
        proj = np.eye(2) - np.outer(direction, direction)
        normal_sum += proj
        rhs += proj @ mean
        lines += 1
    if lines < 2 or np.linalg.cond(normal_sum) > 1e4:
        return None
    crossing = np.linalg.solve(normal_sum, rhs)
    return crossing if np.hypot(*(crossing - center)) <= 2.5 * r else None


def daughter_junctions(
    rc: np.ndarray,
    adj,
    members: np.ndarray,
    radius_px: float,
    dist: np.ndarray,
    *,
    near: float = 1.2,
    far: float = 3.5,
) -> list[tuple[np.ndarray, float]]:
    """One (row, col) point per daughter of a fork region: where its fitted centerline meets
    the parent's skeleton (module docstring). ``members``: the region's skeleton node
    indices; ``radius_px``: the lumen's radius there; ``dist``: the mask's distance
    transform (the branches' widths tell the parent from its daughters). Falls back to the
    branches' crossing (:func:`refine_junction`) when the branches cannot be fitted. Each
    point comes with how far its daughter's ostium reaches along the parent from it (px: the
    daughter's radius in the image over the sine of its takeoff, at most twice the radius; 0
    when unknown)."""
    degree = np.diff(adj.indptr)
    member_set = set(members.tolist())
    center = rc[members].mean(axis=0)
    r = max(radius_px, 2.0)
    fitted = []  # (path, mean, outward direction)
    for path in _branches(adj, degree, member_set, int(4 * far * r)):
        pts = rc[path].astype(float)
        d = np.hypot(*(pts - center).T)
        sel = pts[(d >= near * r) & (d <= far * r)]
        if len(sel) < 4:
            sel = pts[d >= 0.5 * np.max(d)] if len(pts) >= 8 else sel
        if len(sel) < 4:
            continue
        mean, direction = _line_fit(sel)
        if direction @ (mean - center) < 0:
            direction = -direction
        width = float(np.median(dist[sel[:, 0].astype(int), sel[:, 1].astype(int)]))
        fitted.append((path, mean, direction, width))
    widest = max(f[3] for f in fitted) if fitted else 0.0
    narrow = [f[3] for f in fitted if f[3] < 0.85 * widest]
    if len(fitted) == 3 and len(narrow) != 1:
        # a Y (the parent ends in daughters of about its width, or in two narrower ones):
        # where the three centerlines cross
        crossing = refine_junction(rc, adj, members, radius_px, near=near, far=far)
        return [(center if crossing is None else crossing, min(f[3] for f in fitted))]
    if len(fitted) < 3:
        crossing = refine_junction(rc, adj, members, radius_px, near=near, far=far)
        return [(center if crossing is None else crossing, 0.0)]

    # the parent's way through: its two widest branches (daughters are narrower); between
    # branches of about the same width, the more opposite pair
    def parent_score(ij: tuple[int, int]) -> tuple[float, float]:
        a, b = fitted[ij[0]], fitted[ij[1]]
        widest = max(f[3] for f in fitted)
        narrow = sum(f[3] < 0.85 * widest for f in (a, b))
        return (narrow, float(a[2] @ b[2]))

    i, j = min(itertools.combinations(range(len(fitted)), 2), key=parent_score)
    parent = rc[[*fitted[i][0], *members.tolist(), *fitted[j][0]]].astype(float)
    parent = parent[np.hypot(*(parent - center).T) <= 3.0 * r]
    through = fitted[j][2] - fitted[i][2]
    through /= max(1e-9, float(np.hypot(*through)))
    out = []
    for k, (_path, mean, direction, width) in enumerate(fitted):
        if k in (i, j):
            continue
        # the ostium reaches r / sin(takeoff) along the parent either side of the axis
        sin_takeoff = abs(float(direction[0] * through[1] - direction[1] * through[0]))
        width = width / max(0.5, sin_takeoff)
        rel = parent - mean
        off = np.abs(rel[:, 0] * direction[1] - rel[:, 1] * direction[0])
        behind = rel @ direction < 0  # the parent lies back along the daughter's line
        off = np.where(behind, off, np.inf)
        best = np.argsort(off)[:3]
        if not np.isfinite(off[best[0]]) or off[best[0]] > r:
            crossing = refine_junction(rc, adj, members, radius_px, near=near, far=far)
            out.append((center if crossing is None else crossing, width))
        else:
            out.append((parent[best].mean(axis=0), width))
    return out


def _skeleton(
    mask: np.ndarray, min_branch_px: float, spur_relative: float, fill_holes_px: int
) -> tuple[np.ndarray, np.ndarray]:
    """(pruned skeleton, distance transform), both in the frame padded by one pixel."""
    if fill_holes_px > 0:
        mask = remove_small_holes(mask, max_size=fill_holes_px)
    padded = np.pad(mask, 1).astype(np.uint8)
    dist = distance_transform(padded)  # exact and reproducible (OpenCV's varies in the last bit)
    skel = prune_spurs(
        skeletonize_mask(padded), min_branch_px, distance=dist, relative=spur_relative
    )
    return skel, dist


def _fork_points(
    skel: np.ndarray, dist: np.ndarray, cluster_px: float, refine: bool
) -> list[tuple[np.ndarray, float]]:
    """((row, col) junction point in the padded frame, daughter radius px) of a pruned
    skeleton's forks (radius 0 without ``refine``)."""
    rc, adj = skeleton_graph(skel)
    junction_index = np.nonzero(_degrees(adj) >= 3)[0]
    junction = rc[junction_index]
    if len(junction) == 0:
        return []
    marks = np.zeros(skel.shape, np.uint8)
    marks[junction[:, 0], junction[:, 1]] = 1
    k = 2 * int(np.ceil(cluster_px / 2)) + 1
    grown = cv2.dilate(marks, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    _, labels = cv2.connectedComponents(grown, connectivity=8)
    lab = labels[junction[:, 0], junction[:, 1]]
    clusters = [np.nonzero(lab == label)[0] for label in np.unique(lab)]
    clusters = [c for c in clusters if _is_fork(skel, junction[c], cluster_px)]
    if not refine:
        return [(junction[c].mean(axis=0), 0.0) for c in clusters]
    # forks closer than the lumen's radius are one junction region (the branches between
    # them are too short to fit): merge them, and take in the skeleton between them
    centers = np.array([junction[c].mean(axis=0) for c in clusters]).reshape(-1, 2)
    radii = np.array([float(dist[round(p[0]), round(p[1])]) for p in centers])
    n = len(clusters)
    link = np.zeros((n, n), bool)
    for a, b in itertools.combinations(range(n), 2):
        link[a, b] = np.hypot(*(centers[a] - centers[b])) <= 1.2 * max(radii[a], radii[b])
    _, group = connected_components(link | link.T, directed=False)
    points = []
    for g in np.unique(group):
        parts = [clusters[a] for a in np.nonzero(group == g)[0]]
        members = junction_index[np.concatenate(parts)]
        center = rc[members].mean(axis=0)
        radius = float(max(radii[group == g]))
        if len(parts) > 1:  # the skeleton between merged forks belongs to the region
            extent = float(np.hypot(*(rc[members] - center).T).max())
            inside = np.hypot(*(rc - center).T) <= extent + 0.5
            members = np.nonzero(inside)[0]
        points.extend(daughter_junctions(rc, adj, members, radius, dist))
    return points


def _is_fork(skel: np.ndarray, members_rc: np.ndarray, cluster_px: float) -> bool:
    center = members_rc.mean(axis=0)
    extent = float(np.hypot(*(members_rc - center).T).max())
    return _branch_count(skel, center, extent + cluster_px / 2 + 2.0) >= 3


def _sorted_points(points: list[np.ndarray]) -> np.ndarray:
    if not points:
        return np.zeros((0, 2))
    pts = np.array(points, dtype=float).reshape(-1, 2)
    return pts[np.lexsort((pts[:, 0], pts[:, 1]))]


def find_bifurcations(
    vessel_mask: np.ndarray,
    *,
    cluster_px: float = 6.0,
    min_branch_px: float = 10.0,
    spur_relative: float = 2.0,
    fill_holes_px: int = 64,
    refine: bool = True,
) -> np.ndarray:
    """Junction points of a vessel mask, from its skeleton's forks (module docstring).

    Args:
        vessel_mask: (H, W) bool, True inside the lumen.
        cluster_px: branch points closer than this are one bifurcation, px.
        min_branch_px: shortest free branch kept when pruning spurs, px.
        spur_relative: a free branch shorter than this multiple of the lumen radius at its
            branch point is a spur (see :func:`prune_spurs`).
        fill_holes_px: holes in the mask up to this area are filled first, px (a hole would
            make a loop, and a loop two false branch points).
        refine: one junction per daughter, where its centerline meets the parent's
            (:func:`daughter_junctions`); False keeps the skeleton's junction (the centre of
            the largest disc in the fork), one per fork.

    Returns:
        (M, 2) float px ``(col, row)``, one row per junction, sorted by row then column;
        (0, 2) when there is none.
    """
    mask = np.asarray(vessel_mask, bool)
    if not mask.any():
        return np.zeros((0, 2))
    skel, dist = _skeleton(mask, min_branch_px, spur_relative, fill_holes_px)
    points = _fork_points(skel, dist, cluster_px, refine)
    # (row, col) in the padded frame -> (col, row)
    return _sorted_points([p[::-1] - 1.0 for p, _ in points])


@dataclass(frozen=True)
class RoadmapConfig:
    """How junctions are read from a contrast roadmap image (px at the default 960x720)."""

    background_scale: int = 8  # the background is estimated at 1/this resolution
    background_px: int = 200  # closing kernel, px at full resolution (wider than any vessel)
    min_depth: float = 0.05  # optical depth log(I0/I) that counts as vessel (about 1 mm of dye)
    smooth_px: int = 7  # box filter on the optical depth before reading it on the skeleton
    excess: float = 0.3  # optical depth this far above a single in-plane tube's: an overlap
    min_run_px: float = 25.0  # shortest stretch of excess kept, px (about 3 mm)
    ramp_px: float = 30.0  # the ramp at a daughter's origin is fitted over this length, px
    end_clearance: float = 0.5  # ignore skeleton within this many radii of a skeleton end
    merge_px: float = 30.0  # a shading junction this close to a fork is that fork, px
    # how uncertain a shading junction's place along its parent is (the ramp's extrapolation),
    # px (about 2 mm): JunctionMap counts it off the junction's distance, as a fork's radius
    shading_allowance_px: float = 17.0

    def __post_init__(self) -> None:
        if self.background_scale < 1 or self.background_px < 3 or self.smooth_px < 1:
            raise ConfigError(
                "roadmap.background_scale must be >= 1, background_px >= 3, smooth_px >= 1"
            )
        if not (self.min_depth > 0 and self.excess > 0 and self.min_run_px > 0):
            raise ConfigError("roadmap.min_depth, excess and min_run_px must be > 0")


@dataclass(frozen=True, eq=False)
class RoadmapJunctions:
    """What :func:`roadmap_junctions` read from a roadmap image."""

    points_px: np.ndarray  # (M, 2) px (col, row), sorted by row then column
    kinds: tuple[str, ...]  # KIND_FORK or KIND_SHADING, per point
    # (M,) px: how far before each point its junction may begin along the parent (a fork's
    # ostium half-length, r / sin(takeoff); a shading junction's shading_allowance_px)
    allowance_px: np.ndarray
    vessel_mask: np.ndarray  # (H, W) bool, the lumens segmented from the image
    excess: np.ndarray  # (H, W) float32, the shading excess on the skeleton (NaN elsewhere)
    # the lumens' pruned skeleton and distance transform (padded by one pixel), which
    # JunctionMap.build reuses instead of thinning the same mask again; None if none
    skeleton: tuple[np.ndarray, np.ndarray] | None = None


def optical_depth(image: np.ndarray, config: RoadmapConfig | None = None) -> np.ndarray:
    """(H, W) float32 ``log(I0 / I)`` of a roadmap image, with the unabsorbed brightness I0
    estimated from the image: a grayscale closing (which removes the dark vessels) at low
    resolution, then smoothed and upsampled."""
    c = config or RoadmapConfig()
    img = np.asarray(image, np.float32)
    h, w = img.shape
    small = cv2.resize(
        img,
        (max(1, w // c.background_scale), max(1, h // c.background_scale)),
        interpolation=cv2.INTER_AREA,
    )
    k = 2 * max(1, c.background_px // (2 * c.background_scale)) + 1
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
    background = cv2.morphologyEx(small, cv2.MORPH_CLOSE, kernel)
    background = cv2.GaussianBlur(background, (0, 0), k / 4)
    background = cv2.resize(background, (w, h), interpolation=cv2.INTER_LINEAR)
    smooth = cv2.blur(img, (c.smooth_px, c.smooth_px))
    return np.log(np.maximum(background, 1.0) / np.maximum(smooth, 1.0)).astype(np.float32)


def roadmap_junctions(
    image: np.ndarray,
    config: RoadmapConfig | None = None,
    *,
    cluster_px: float = 6.0,
    min_branch_px: float = 10.0,
    spur_relative: float = 2.0,
) -> RoadmapJunctions:
    """Junctions of a contrast roadmap image (module docstring): the forks of its lumens'
    skeleton, and the origins of daughters that overlap their parent in the image.

    Args:
        image: (H, W) uint8 roadmap, the vessels darker than the background.
        config: segmentation and shading thresholds.
        cluster_px, min_branch_px, spur_relative: as :func:`find_bifurcations`.
    """
    c = config or RoadmapConfig()
    depth = optical_depth(image, c)
    mask = depth > c.min_depth
    mask = remove_small_objects(mask, max_size=int(c.min_run_px**2))
    if not mask.any():
        empty = np.full(mask.shape, np.nan, np.float32)
        return RoadmapJunctions(np.zeros((0, 2)), (), np.zeros(0), mask, empty)
    skel, dist = _skeleton(mask, min_branch_px, spur_relative, 64)
    forks = [(p - 1.0, r) for p, r in _fork_points(skel, dist, cluster_px, True)]
    shading, excess = _shading_points(skel[1:-1, 1:-1], dist[1:-1, 1:-1], depth, c)
    kept = [p for p in shading if all(np.hypot(*(p - f)) > c.merge_px for f, _ in forks)]
    points = [*(f[::-1] for f, _ in forks), *(p[::-1] for p in kept)]
    kinds = [KIND_FORK] * len(forks) + [KIND_SHADING] * len(kept)
    radii = [r for _, r in forks] + [c.shading_allowance_px] * len(kept)
    if not points:
        return RoadmapJunctions(np.zeros((0, 2)), (), np.zeros(0), mask, excess, (skel, dist))
    pts = np.array(points, dtype=float)
    order = np.lexsort((pts[:, 0], pts[:, 1]))
    return RoadmapJunctions(
        pts[order],
        tuple(kinds[i] for i in order),
        np.array(radii)[order],
        mask,
        excess,
        (skel, dist),
    )


def _shading_points(
    skel: np.ndarray, dist: np.ndarray, depth: np.ndarray, c: RoadmapConfig
) -> tuple[list[np.ndarray], np.ndarray]:
    """(row, col) origins of overlapping daughters, and the excess map (module docstring)."""
    rc, adj = skeleton_graph(skel)
    excess_map = np.full(skel.shape, np.nan, np.float32)
    if len(rc) < 2:
        return [], excess_map
    radius = dist[rc[:, 0], rc[:, 1]].astype(float)
    per_width = depth[rc[:, 0], rc[:, 1]] / np.maximum(2.0 * radius, 1.0)
    degree = _degrees(adj)
    ends = rc[degree <= 1]
    # away from the skeleton's ends (a tube's cap shortens the width before the depth)
    clear = np.ones(len(rc), bool)
    for e in ends:
        clear &= np.hypot(*(rc - e).T) > c.end_clearance * np.maximum(radius, 2.0)
    if clear.sum() < 2:
        return [], excess_map
    scale = float(np.median(per_width[clear]))
    if scale <= 0:
        return [], excess_map
    excess = per_width / scale - 1.0
    excess_map[rc[:, 0], rc[:, 1]] = excess
    over = np.nonzero(clear & (excess > c.excess))[0]
    if len(over) == 0:
        return [], excess_map
    sub = adj[over][:, over]
    n_runs, run_of = connected_components(sub, directed=False)
    points = []
    for run in range(n_runs):
        nodes = over[run_of == run]
        if len(nodes) < c.min_run_px:
            continue
        point = _run_origin(rc, adj, nodes, excess, degree, radius, c)
        if point is not None:
            points.append(point)
    return points, excess_map


def _run_origin(rc, adj, nodes, excess, degree, radius, c: RoadmapConfig) -> np.ndarray | None:
    """The daughter's origin at the gentler (ramp) end of one stretch of excess, (row, col)."""
    sub = adj[nodes][:, nodes]
    first = int(np.argmax(dijkstra(sub, indices=0)))
    along = dijkstra(sub, indices=first)
    last = int(np.argmax(np.where(np.isfinite(along), along, -1)))
    candidates = []
    for end, from_end in ((first, along), (last, dijkstra(sub, indices=last))):
        node = nodes[end]
        # an end of the stretch where the skeleton itself ends is a vessel's end, not an origin
        reach = c.end_clearance * max(float(radius[node]), 2.0) + 5.0
        if degree[node] <= 1 or _skeleton_end_near(rc, degree, rc[node], reach):
            continue
        ramp = np.isfinite(from_end) & (from_end <= c.ramp_px)
        if ramp.sum() < 4:
            continue
        s, e = from_end[ramp], excess[nodes[ramp]]
        slope, intercept = np.polyfit(s, e, 1)
        candidates.append((slope, intercept, end, from_end))
    if not candidates:
        return None
    slope, intercept, end, from_end = min(candidates, key=lambda t: t[0])
    # extrapolate the ramp back to zero excess, beyond the stretch's end, along its direction
    back = float(np.clip(intercept / slope, 0.0, c.ramp_px)) if slope > 1e-6 else 0.0
    inner = (from_end > 0.5 * c.ramp_px) & (from_end <= c.ramp_px)
    tip = rc[nodes[end]].astype(float)
    if not inner.any():
        return tip
    direction = tip - rc[nodes[inner]].astype(float).mean(axis=0)
    norm = float(np.hypot(*direction))
    return tip if norm < 1e-9 else tip + back * direction / norm


def _skeleton_end_near(rc, degree, point, within: float) -> bool:
    ends = rc[degree <= 1]
    return bool(len(ends)) and float(np.min(np.hypot(*(ends - point).T))) <= within


@dataclass(frozen=True, eq=False)
class JunctionMap:
    """Along-vessel distances in the image, from the catheter's tip to the junctions ahead.

    Built once from a roadmap's vessel mask, its junctions and the insertion point: the lumens'
    skeleton is a tree rooted at the skeleton pixel nearest the entry. A junction is *ahead* of
    the tip when it lies beyond the tip's foot on the skeleton (the skeleton pixel nearest the
    tip), away from the entry; its distance is measured along the skeleton. Unlike the straight
    line from the tip, this is not lengthened by the bent tip's offset from the centerline,
    and a junction just crossed is behind at once. Build with :meth:`build`.

    Distances are measured to the near edge of each junction's ostium: where a fork's
    daughter leaves is known from the image only to within its ostium, which reaches about the
    daughter's radius along the parent either side of its axis (a daughter that curves inside
    its parent's lumen, as the arch's do, leaves a few mm before its visible axis meets the
    parent's); so a fork counts ``allowance_px`` (its daughter's radius in the image) nearer,
    and is passed that much earlier. Junctions seen by shading are placed on the skeleton where
    the daughter emerges, with no allowance.
    """

    points_px: np.ndarray  # (K, 2) px (col, row), the junctions
    allowance_px: np.ndarray  # (K,) px counted off each junction's distance (its ostium)
    nearest: np.ndarray  # (H, W) int32: the skeleton node nearest each pixel
    gap_px: np.ndarray  # (H, W) float32: the distance to that node, px
    entry_dist: np.ndarray  # (n,) px along the skeleton from the entry's node
    to_junction: np.ndarray  # (K, n) px along the skeleton from each junction's node
    max_gap_px: float  # a tip farther than this from the skeleton has no foot on it
    region_px: np.ndarray  # (K,) px: a tip this near a junction's node is at its fork
    # the skeleton graph itself, for route planning (:meth:`route_to`)
    nodes_rc: np.ndarray | None = None  # (n, 2) int (row, col) of the skeleton's nodes
    adjacency: object = None  # (n, n) sparse CSR, weighted by the step length, px
    radius_px: np.ndarray | None = None  # (n,) px: the lumen's radius at each node
    entry_node: int = -1
    routes: dict = field(default_factory=dict)  # target node -> RouteMap, planned once

    @classmethod
    def build(
        cls,
        vessel_mask: np.ndarray,
        points_px: np.ndarray,
        entry_px: np.ndarray,
        allowance_px: np.ndarray | None = None,
        *,
        min_branch_px: float = 10.0,
        spur_relative: float = 2.0,
        skeleton: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> JunctionMap | None:
        """None when the mask has no skeleton (then use :func:`nearest_bifurcation_ahead`).
        ``skeleton``: the mask's pruned skeleton and distance transform, padded by one pixel,
        as :func:`roadmap_junctions` made them with the same thresholds (RoadmapJunctions.
        skeleton): reused, not recomputed."""
        from scipy.ndimage import distance_transform_edt

        mask = np.asarray(vessel_mask, bool)
        if skeleton is None:
            skeleton = _skeleton(mask, min_branch_px, spur_relative, 64)
        skel, dist = skeleton
        skel, dist = skel[1:-1, 1:-1], dist[1:-1, 1:-1]
        rc, adj = skeleton_graph(skel)
        if len(rc) < 2:
            return None
        index = np.full(skel.shape, -1, np.int32)
        index[rc[:, 0], rc[:, 1]] = np.arange(len(rc), dtype=np.int32)
        gap, (rows, cols) = distance_transform_edt(~skel, return_indices=True)
        nearest = index[rows, cols]

        def node_of(p: np.ndarray) -> int:
            r = int(np.clip(round(float(p[1])), 0, skel.shape[0] - 1))
            c = int(np.clip(round(float(p[0])), 0, skel.shape[1] - 1))
            return int(nearest[r, c])

        entry_dist = dijkstra(adj, directed=False, indices=node_of(np.asarray(entry_px)))
        pts = np.asarray(points_px, float).reshape(-1, 2)
        nodes = [node_of(p) for p in pts]
        to_junction = (
            dijkstra(adj, directed=False, indices=nodes) if nodes else np.zeros((0, len(rc)))
        )
        allowance = np.zeros(len(pts)) if allowance_px is None else np.asarray(allowance_px, float)
        return cls(
            points_px=pts,
            allowance_px=allowance.reshape(-1),
            nearest=nearest,
            gap_px=gap.astype(np.float32),
            entry_dist=entry_dist,
            to_junction=np.atleast_2d(to_junction),
            max_gap_px=float(dist.max()) + 2.0,
            region_px=1.5 * dist[rc[nodes, 0], rc[nodes, 1]].astype(float)
            if nodes
            else np.zeros(0),
            nodes_rc=rc,
            adjacency=adj,
            radius_px=dist[rc[:, 0], rc[:, 1]].astype(float),
            entry_node=node_of(np.asarray(entry_px)),
        )

    def route_to(self, target_px: np.ndarray, near_px: float = math.inf) -> RouteMap | None:
        """The route from the entry to ``target_px`` on this map's skeleton (:func:`plan_route`;
        ``near_px`` as there), planned on the first call for a target and kept (an anatomy's
        route is planned once); None when the target is off the roadmap or not connected to
        the entry."""
        key = (self._node(np.asarray(target_px, float)), float(near_px))
        if key not in self.routes:
            self.routes[key] = plan_route(self, key[0], near_px)
        return self.routes[key]

    def ahead(
        self,
        tip_px: np.ndarray,
        centerline_px: np.ndarray | None = None,
        back_px: float = 0.0,
        tolerance_px: float = 3.0,
    ) -> tuple[int, float] | None:
        """``(index of the nearest junction ahead, its distance along the skeleton, px)``, or
        None when none is ahead (or the tip is off the roadmap).

        Near a fork a bent tip may lie nearer a daughter's skeleton than its own vessel's;
        given the catheter's centerline (proximal to distal, px), the foot is taken
        ``back_px`` behind the tip along it (where the shaft lies on its vessel's
        centerline) and that stretch is subtracted: a junction between that point and the
        tip has been crossed."""
        point, behind = np.asarray(tip_px, float), 0.0
        if centerline_px is not None and back_px > 0 and len(centerline_px) > 1:
            seg = np.hypot(*np.diff(centerline_px, axis=0).T)
            from_tip = np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])
            i = int(np.nonzero(from_tip >= back_px)[0][-1]) if from_tip[0] >= back_px else 0
            point, behind = np.asarray(centerline_px[i], float), float(from_tip[i])
        foot, tip = self._node(point), self._node(np.asarray(tip_px, float))
        if len(self.points_px) == 0 or foot < 0 or tip < 0:
            return None
        along = self.to_junction[:, foot] - behind - self.allowance_px
        ok = np.isfinite(along) & (along > 0) & self._beyond(foot, tolerance_px)
        # and on the tip's own way: the tip went down another branch than the one that leads
        # to the junction, unless it is only turning into a daughter at that very fork
        ok &= self._beyond(tip, tolerance_px) | (self.to_junction[:, tip] <= self.region_px)
        if not ok.any():
            return None
        k = int(np.nonzero(ok)[0][np.argmin(along[ok])])
        return k, float(along[k])

    def _node(self, point: np.ndarray) -> int:
        """The skeleton node nearest ``point`` (px), -1 when it is off the roadmap."""
        h, w = self.nearest.shape
        r = int(np.clip(round(float(point[1])), 0, h - 1))
        c = int(np.clip(round(float(point[0])), 0, w - 1))
        return -1 if self.gap_px[r, c] > self.max_gap_px else int(self.nearest[r, c])

    def _beyond(self, node: int, tolerance_px: float) -> np.ndarray:
        """Per junction: it lies beyond ``node``, away from the entry, on the way through it."""
        beyond = self.entry_dist[self._junction_nodes()] - self.entry_dist[node]
        return (beyond > 0) & (np.abs(beyond - self.to_junction[:, node]) <= tolerance_px)

    def _junction_nodes(self) -> np.ndarray:
        # each junction's node is where its distance map is zero
        return np.argmin(self.to_junction, axis=1)


def nearest_bifurcation_ahead(
    points_px: np.ndarray,
    tip_px: np.ndarray,
    heading: np.ndarray,
    *,
    max_angle_deg: float = 90.0,
) -> tuple[int, float] | None:
    """The nearest bifurcation in front of the tip.

    Args:
        points_px: (M, 2) px ``(col, row)``, e.g. from :func:`find_bifurcations`.
        tip_px: (2,) px ``(col, row)``.
        heading: (2,) unit vector (x right, y up), the tip's distal direction.
        max_angle_deg: a point is ahead when the angle between ``heading`` and the direction
            from the tip to it is below this, deg (90: anywhere in the half-plane in front).

    Returns:
        ``(index into points_px, distance from the tip in px)``, or None when none is ahead.
    """
    pts = np.asarray(points_px, dtype=float).reshape(-1, 2)
    if len(pts) == 0:
        return None
    h = np.asarray(heading, dtype=float)
    h = h / np.hypot(*h)
    rel = px_to_xy(pts) - px_to_xy(np.asarray(tip_px, dtype=float))
    dist = np.hypot(rel[:, 0], rel[:, 1])
    cos = (rel @ h) / np.maximum(dist, 1e-12)
    ahead = (cos > np.cos(np.deg2rad(max_angle_deg))) & (dist > 0)
    if not ahead.any():
        return None
    idx = np.nonzero(ahead)[0]
    best = int(idx[np.argmin(dist[idx])])
    return best, float(dist[best])


# --- routes: from the entry to the marked target, along the roadmap ---------------------------

ROUTE_CHORD_PX = 60.0  # a route's way into / out of a junction: the chord over this length, px


@dataclass(frozen=True, eq=False)
class Route:
    """A route in the image from the entry to the target: a polyline and the junctions on it.

    The same object whether it was planned on the roadmap's skeleton (:func:`plan_route`) or
    projected from a phantom's centerlines (ground truth); the route observation is made of it
    (:func:`route_at`)."""

    points_px: np.ndarray  # (M, 2) px (col, row), from the entry to the target
    arc_px: np.ndarray  # (M,) px along the polyline from the entry, increasing
    junction_arc_px: np.ndarray  # (J,) px: where each junction on the route lies, sorted
    allowance_px: np.ndarray  # (J,) px: how far before it its ostium begins
    # (J, 2) unit x right / y up: per junction, the other way out nearest in angle to the
    # route's (the way a tip aimed at the route would most likely take instead); (0, 0)
    # where there is none
    other_out: np.ndarray | None = None
    # (J,) px: the chord each junction's way out is measured over: ROUTE_CHORD_PX beyond the
    # parent's lumen (a daughter's first stretch inside a wide parent says little of where it
    # goes); None: ROUTE_CHORD_PX
    reach_px: np.ndarray | None = None

    @property
    def length_px(self) -> float:
        return float(self.arc_px[-1]) if len(self.arc_px) else 0.0

    def point_at(self, s: float) -> np.ndarray:
        """(col, row) px at arc ``s`` px (clamped to the route)."""
        return np.array(
            [
                np.interp(s, self.arc_px, self.points_px[:, 0]),
                np.interp(s, self.arc_px, self.points_px[:, 1]),
            ]
        )

    def way(self, s0: float, s1: float) -> np.ndarray:
        """Unit direction (x right, y up) of the chord from arc ``s0`` to ``s1`` px."""
        d = px_to_xy(self.point_at(s1)) - px_to_xy(self.point_at(s0))
        n = float(np.hypot(*d))
        return np.array([1.0, 0.0]) if n < 1e-9 else d / n


@dataclass(frozen=True)
class RouteAt:
    """Where the tip is relative to a route, and the next junction on it."""

    off_px: float  # along the vessels from the tip back to the route, px (0: on it)
    arc_px: float  # the tip's arc on the route, px (off it: where it left the route)
    junction: int  # index of the next junction on the route (-1: none before the target)
    junction_px: float  # along the vessels from the tip to that junction's ostium, px (inf)
    way_in: np.ndarray  # (2,) unit x right / y up: the route's way into that junction
    way_out: np.ndarray  # (2,) unit: the route's way out of it (the daughter, or straight on)
    other_out: np.ndarray  # (2,) unit: the other way out nearest the route's; (0, 0) if none
    remaining_px: float  # along the route from the tip to the target, px (+ off_px)


def route_at(
    route: Route, arc_px: float, off_px: float, chord_px: float = ROUTE_CHORD_PX
) -> RouteAt:
    """The tip at route arc ``arc_px`` (px; off the route: where it left it) and ``off_px`` off
    it (px along the vessels): the next junction on the route beyond ``arc_px`` (the one it
    left the route at, when off it) and the route's way into and out of it."""
    ahead = np.nonzero(route.junction_arc_px > arc_px)[0]
    if off_px > 0 and len(route.junction_arc_px):  # the junction nearest where it left
        ahead = np.argsort(np.abs(route.junction_arc_px - arc_px), kind="stable")
    remaining = max(0.0, route.length_px - arc_px) + off_px
    if len(ahead) == 0:
        straight = route.way(arc_px, arc_px + chord_px)
        return RouteAt(off_px, arc_px, -1, math.inf, straight, straight, np.zeros(2), remaining)
    j = int(ahead[0])
    s = float(route.junction_arc_px[j])
    to_ostium = max(0.0, s - float(route.allowance_px[j]) - arc_px) if off_px <= 0 else 0.0
    return RouteAt(
        off_px=off_px,
        arc_px=arc_px,
        junction=j,
        junction_px=off_px + to_ostium,
        way_in=route.way(s - chord_px, s),
        way_out=route.way(s, s + (chord_px if route.reach_px is None else route.reach_px[j])),
        other_out=np.zeros(2) if route.other_out is None else route.other_out[j],
        remaining_px=remaining,
    )


@dataclass(frozen=True, eq=False)
class RouteMap:
    """A route planned on a :class:`JunctionMap`'s skeleton, and, per skeleton node, the way
    back to it: the along-skeleton distance to the nearest route node and that node's arc on
    the route. Locating the tip is then a lookup (:meth:`locate`)."""

    route: Route
    to_route_px: np.ndarray  # (n,) px along the skeleton from each node to the route
    route_arc_px: np.ndarray  # (n,) px: the route arc of the route node nearest each node
    tolerance_px: np.ndarray  # (n,) px: off the route by less than this counts as on it
    junction_map: JunctionMap

    def locate(self, tip_px: np.ndarray) -> tuple[float, float] | None:
        """(the tip's route arc, px; how far off the route it is along the skeleton, px), or
        None when the tip is off the roadmap. A tip nearest a skeleton node within
        ``tolerance_px`` of the route (a bent tip beside its centerline, nearer a daughter's
        skeleton at a fork) is on the route."""
        node = self.junction_map._node(np.asarray(tip_px, float))
        if node < 0 or not np.isfinite(self.to_route_px[node]):
            return None
        off = float(self.to_route_px[node])
        return float(self.route_arc_px[node]), (0.0 if off <= self.tolerance_px[node] else off)


def plan_route(jmap: JunctionMap, target_node: int, near_px: float = math.inf) -> RouteMap | None:
    """Plan the route from ``jmap``'s entry node to ``target_node`` on its skeleton (the
    shortest path: the skeleton is a tree, so it is the only one), with the map's junctions
    that lie on it; None when the two are not connected. Built once per anatomy and target
    (:meth:`JunctionMap.route_to` keeps it). A tip counts as on the route within the route's
    lumen radius of it, and at most ``near_px`` (px; the catheter's largest bend offset: a
    wide parent's lumen would hide a tip gone past the junction where the route leaves it)."""
    if jmap.adjacency is None or jmap.entry_node < 0 or target_node < 0:
        return None
    dist, pred = dijkstra(
        jmap.adjacency, directed=False, indices=jmap.entry_node, return_predecessors=True
    )
    if not np.isfinite(dist[target_node]):
        return None
    path = [target_node]
    while path[-1] != jmap.entry_node:
        path.append(int(pred[path[-1]]))
    path = np.array(path[::-1])
    rc = jmap.nodes_rc
    points = rc[path][:, ::-1].astype(float)  # (col, row)
    arc = dist[path].astype(float)
    to_route, _pred, source = dijkstra(
        jmap.adjacency,
        directed=False,
        indices=path,
        min_only=True,
        return_predecessors=True,
    )
    route_arc = np.where(source >= 0, dist[np.maximum(source, 0)], np.nan)
    # the route's lumen radius: a running median along it, so that a fork's wide disc does not
    # count a daughter's first millimetres as on the route
    running = median_filter(jmap.radius_px[path], size=61, mode="nearest")
    on_path = np.full(len(rc), -1)
    on_path[path] = np.arange(len(path))
    tolerance = running[on_path[np.maximum(source, 0)]] + 2.0
    on_route = [
        (k, float(route_arc[node]))
        for k, node in enumerate(jmap._junction_nodes())
        # on the route: its node on the route's skeleton, or within the lumen's radius of it
        # (a daughter's junction sits on the parent's skeleton, a few px off a route that
        # turns into that daughter); not at or beyond the target
        if to_route[node] <= tolerance[node] and route_arc[node] < arc[-1] - 1.0
    ]
    junction_arc = [s for _, s in on_route]
    allowance = [float(jmap.allowance_px[k]) for k, _ in on_route]
    others = [
        _other_way(jmap, k, s, junction_arc, to_route, route_arc, tolerance, points, arc)
        for k, s in on_route
    ]
    order = np.argsort(junction_arc, kind="stable")
    reach = [ROUTE_CHORD_PX + float(tolerance[jmap._junction_nodes()[k]]) for k, _ in on_route]
    route = Route(
        points_px=points,
        arc_px=arc,
        junction_arc_px=np.array(junction_arc, float)[order],
        allowance_px=np.array(allowance, float)[order],
        other_out=np.array(others, float).reshape(-1, 2)[order],
        reach_px=np.array(reach, float)[order],
    )
    return RouteMap(route, to_route, route_arc, np.minimum(tolerance, near_px), jmap)


def _other_way(jmap, k, s, arcs, to_route, route_arc, tolerance, points, arc) -> np.ndarray:
    """Unit (x right, y up) direction, from junction ``k`` at route arc ``s``, of the skeleton
    leaving it off the route nearest in angle to the route's way out ((0, 0): none): the
    skeleton nodes a chord beyond the route's lumen from the junction, whose way back to
    the route meets it at this junction (nearer it than the other junctions ``arcs``)."""
    route = Route(points, arc, np.zeros(0), np.zeros(0))
    # a chord beyond the route's lumen (a wide parent holds a daughter's first chord)
    reach = ROUTE_CHORD_PX + float(tolerance[jmap._junction_nodes()[k]])
    out = route.way(s, s + reach)
    start = px_to_xy(route.point_at(s))
    d = jmap.to_junction[k]
    near = (np.abs(d - reach) <= 2.0) & (to_route > tolerance)
    # that meet the route nearer this junction than any other on it (``arcs``)
    gap = np.abs(route_arc - s)
    near &= gap <= tolerance
    for other in arcs:
        if other != s:
            near &= gap <= np.abs(route_arc - other)
    if not near.any():
        return np.zeros(2)
    rel = px_to_xy(jmap.nodes_rc[near][:, ::-1].astype(float)) - start
    rel /= np.maximum(np.hypot(*rel.T), 1e-9)[:, None]
    return rel[int(np.argmax(rel @ out))]
