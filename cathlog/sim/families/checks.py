"""The geometric checks every generated phantom passes before it is kept (cheap, pure).

A drawn candidate that fails one is redrawn (the next attempt of the same seed). These make
the anatomy usable: it fits the camera's view, its vessels do not overlap in the image except
where they meet, its junctions are far enough apart to be told apart, and the catheter has
room at the entry and at the target. Whether the expert can actually steer it is a second,
slower check (:mod:`cathlog.control.solvable`).
"""

from __future__ import annotations

import itertools

import numpy as np

from cathlog.sim.families.ranges import HALF_H_MM, HALF_W_MM, VIEW_X_MM
from cathlog.sim.phantom import Phantom

FRAME_MARGIN_MM = 0.5  # every centerline point this far inside the image
VIEW_MARGIN_MM = 3.0  # the route this far inside the env's field (x in [10, 900] px)
MIN_ENTRY_ARC_MM = 22.0  # the first junction beyond the catheter's start (15 mm in) + room
MIN_JUNCTION_GAP_MM = 4.0  # distinct branch points on one vessel at least this far apart
FORK_END_MM = 2.0  # a branch this close to its parent's end is a fork (as the simulator's)
MIN_LUMEN_GAP_MM = 1.0  # projected lumens of two vessels at least this far apart ...
JUNCTION_REACH = 2.5  # ... except within this many radii (+ 2 mm) of a junction
# a side branch on the route leaving more steeply than this (from the way in) is beyond what
# a fixed 35-deg bend can be aimed into
MAX_ROUTE_TAKEOFF_DEG = 95.0


def check_phantom(phantom: Phantom) -> str:
    """The first check ``phantom`` fails, in words; "" when it passes every one."""
    for check in (_frame, _route_in_view, _entry, _junctions, _target, _takeoff, _overlap):
        reason = check(phantom)
        if reason:
            return reason
    return ""


def _frame(p: Phantom) -> str:
    lim = np.array([HALF_W_MM - FRAME_MARGIN_MM, HALF_H_MM - FRAME_MARGIN_MM])
    for v in p.vessels.values():
        if np.any(np.abs(v.pos[:, :2]) > lim):
            return f"frame: vessel {v.id!r} leaves the image"
    return ""


def _route_points(p: Phantom) -> np.ndarray:
    route = p.route()
    pts = []
    for vid, nxt in zip(route, [*route[1:], None], strict=True):
        v = p.vessels[vid]
        end = v.length if nxt is None else p.vessels[nxt].branch_arc
        if nxt is None:
            end = min(v.length, p.target.arc_mm + p.target.tolerance_mm)
        pts.append(v.pos[: v.index(end) + 1])
    return np.vstack(pts)


def _route_in_view(p: Phantom) -> str:
    x = _route_points(p)[:, 0]
    lo, hi = VIEW_X_MM[0] + VIEW_MARGIN_MM, VIEW_X_MM[1] - VIEW_MARGIN_MM
    if x.min() < lo or x.max() > hi:
        return f"view: the route spans x = {x.min():.1f}..{x.max():.1f} mm, beyond the env's field"
    return ""


def _entry(p: Phantom) -> str:
    first = p.branches.get(p.root, ())
    arc = first[0][0] if first else p.vessels[p.root].length
    if arc < MIN_ENTRY_ARC_MM:
        return f"entry: the first junction is {arc:.1f} mm from the entry"
    return ""


def _junctions(p: Phantom) -> str:
    for vid, branch_list in p.branches.items():
        arcs = sorted({round(b, 3) for b, _ in branch_list})
        for a, b in itertools.pairwise(arcs):
            if b - a < MIN_JUNCTION_GAP_MM:
                return f"junctions: two on {vid!r} {b - a:.1f} mm apart"
        end = p.vessels[vid].length
        for a in arcs:
            if FORK_END_MM < end - a < MIN_JUNCTION_GAP_MM:
                return f"junctions: one {end - a:.1f} mm before the end of {vid!r}"
    return ""


def _target(p: Phantom) -> str:
    t = p.target
    v = p.vessels[t.vessel]
    if not (6.0 <= t.arc_mm <= v.length - 4.0):
        return f"target: arc {t.arc_mm:.1f} mm in a vessel {v.length:.1f} mm long"
    return ""


def _takeoff(p: Phantom) -> str:
    route = p.route()
    for parent_id, child_id in itertools.pairwise(route):
        parent, child = p.vessels[parent_id], p.vessels[child_id]
        b = child.branch_arc
        if parent.length - b <= FORK_END_MM:
            continue  # a fork at the parent's end: the daughters' directions decide
        cos = float(parent.tangent(b) @ child.direction(0.0))
        takeoff = float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
        if takeoff > MAX_ROUTE_TAKEOFF_DEG:
            return f"takeoff: {child_id!r} leaves {parent_id!r} at {takeoff:.0f} deg"
    return ""


def _samples(v) -> tuple[np.ndarray, np.ndarray]:
    k = 4  # every 1 mm of the 0.25 mm tables
    return v.pos[::k, :2], v.rad[::k]


def _overlap(p: Phantom) -> str:
    junctions = []  # (point xy, reach mm)
    for vid, branch_list in p.branches.items():
        for b, child in branch_list:
            r = max(p.vessels[vid].radius(b), p.vessels[child].radius(0.0))
            junctions.append((p.vessels[vid].point(b)[:2], JUNCTION_REACH * r + 2.0))
    ids = list(p.vessels)
    samples = {vid: _samples(p.vessels[vid]) for vid in ids}
    for i, a in enumerate(ids):
        pa, ra = samples[a]
        for b in ids[i + 1 :]:
            pb, rb = samples[b]
            gap = np.linalg.norm(pa[:, None] - pb[None], axis=2) - ra[:, None] - rb[None]
            bad = gap < MIN_LUMEN_GAP_MM
            if not bad.any():
                continue
            for j, reach in junctions:
                near_a = np.linalg.norm(pa - j, axis=1) < reach
                near_b = np.linalg.norm(pb - j, axis=1) < reach
                bad &= ~(near_a[:, None] & near_b[None])
            if bad.any():
                return f"overlap: {a!r} and {b!r} overlap in the image away from a junction"
    return ""
