"""The route observation's fields (``EnvConfig.observation = "route"``).

The route runs from the entry to the marked target in the image. In image mode it is planned
once per anatomy on the roadmap's centerline graph (:meth:`~cathlog.vision.roadmap.
JunctionMap.route_to`) and the perceived tip is located on it; the simulator's state is never
read. In privileged mode (ground truth, like the other fields there) it is the phantom's route
projected into the image (:func:`phantom_route`) and the tip's vessel and arc locate it
(:func:`locate_in_phantom`). Both give a :class:`~cathlog.vision.roadmap.RouteAt`, which
:func:`route_fields` turns into the fields of :data:`cathlog.constants.ROUTE_FIELDS`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cathlog.sim.phantom import Phantom
from cathlog.vision.roadmap import ROUTE_CHORD_PX, Route, RouteAt

ROUTE_DISTANCE_SCALE_PX = 400.0  # route_junction, _off, _remaining: px / this, in [0, 1]


@dataclass(frozen=True, eq=False)
class PhantomRoute:
    """A phantom's route projected into the image, and how to find a vessel arc on it."""

    route: Route
    vessels: tuple[str, ...]  # the route's vessels, entry to target
    exits_mm: tuple[float, ...]  # per route vessel: the arc where the route leaves it (mm)
    arcs_mm: tuple[np.ndarray, ...]  # per route vessel: vessel arcs of its polyline samples
    route_px: tuple[np.ndarray, ...]  # per route vessel: route arcs of those samples, px
    mm_per_px: float


def phantom_route(phantom: Phantom, to_px, mm_per_px: float) -> PhantomRoute:
    """The route of ``phantom`` as the camera sees it: its vessels' centerlines from the entry
    to the target, projected (``to_px``: (3,) mm -> (2,) px), with every branch point on it."""
    names = phantom.route()
    exits = [phantom.vessels[child].branch_arc for child in names[1:]] + [phantom.target.arc_mm]
    points, arcs, junction_mm, others, reaches = [], [], [], [], []
    for i, (vid, exit_mm) in enumerate(zip(names, exits, strict=True)):
        v = phantom.vessels[vid]
        s = np.append(np.arange(0.0, exit_mm, 1.0), exit_mm)
        points.append(np.array([to_px(v.point(float(a))) for a in s]))
        arcs.append(s)
        nxt = names[i + 1] if i + 1 < len(names) else None
        # every branch point before the route leaves (or, in the target vessel, ends)
        bs = sorted({b for b, _ in phantom.branches.get(vid, ()) if 0 < b <= exit_mm})
        bs = [b for b in bs if b < exit_mm or nxt is not None]
        junction_mm.append(bs)
        for b in bs:
            route_way = nxt if (nxt is not None and b == exit_mm) else None
            # the ways out are chords beyond the parent's lumen, as on the roadmap
            reach = ROUTE_CHORD_PX + v.radius(b) / mm_per_px
            reaches.append(reach)
            others.append(_other_way(phantom, vid, b, route_way, to_px, reach * mm_per_px))
    polyline = np.concatenate(points)
    steps = np.hypot(*np.diff(polyline, axis=0).T)
    arc_px = np.concatenate([[0.0], np.cumsum(steps)])
    starts = np.cumsum([0] + [len(p) for p in points[:-1]])
    route_px = tuple(arc_px[i : i + len(p)] for i, p in zip(starts, points, strict=True))
    j_px = [
        float(np.interp(b, a, r))
        for bs, a, r in zip(junction_mm, arcs, route_px, strict=True)
        for b in bs
    ]
    order = np.argsort(j_px, kind="stable")
    route = Route(
        polyline,
        arc_px,
        np.array(j_px, float)[order],
        np.zeros(len(j_px)),
        np.array(others, float).reshape(-1, 2)[order],
        np.array(reaches, float)[order],
    )
    return PhantomRoute(route, tuple(names), tuple(exits), tuple(arcs), route_px, mm_per_px)


def locate_in_phantom(
    pr: PhantomRoute, phantom: Phantom, vessel: str, arc_mm: float
) -> tuple[float, float]:
    """(route arc px, off-route distance px) of the point ``arc_mm`` along ``vessel``: on a
    route vessel before the route leaves it, its place on the route; elsewhere, the way back
    to the route along the vessels (mm / mm_per_px) and where it meets it."""
    off_mm = 0.0
    while vessel not in pr.vessels:
        v = phantom.vessels[vessel]
        off_mm += arc_mm
        vessel, arc_mm = v.parent, v.branch_arc
    i = pr.vessels.index(vessel)
    exit_mm = pr.exits_mm[i]
    if arc_mm > exit_mm and i < len(pr.vessels) - 1:  # went on past where the route leaves
        off_mm += arc_mm - exit_mm
        arc_mm = exit_mm
    arc_px = float(np.interp(arc_mm, pr.arcs_mm[i], pr.route_px[i]))
    return arc_px, off_mm / pr.mm_per_px


def route_fields(at: RouteAt | None, heading: np.ndarray) -> tuple[float, ...]:
    """The fields of ROUTE_FIELDS (all but ``bend_side``) for the tip at ``at``
    (None: no route, e.g. the target is off the roadmap: straight on, nothing ahead) with the
    tip's ``heading`` (unit, x right / y up)."""
    if at is None:
        return (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0)
    w_in, w_out = at.way_in, at.way_out
    h = np.asarray(heading, float)
    return (
        float(w_in @ w_out),
        float(w_in[0] * w_out[1] - w_in[1] * w_out[0]),
        float(w_in @ at.other_out),
        float(w_in[0] * at.other_out[1] - w_in[1] * at.other_out[0]),
        float(h @ w_out),
        float(h[0] * w_out[1] - h[1] * w_out[0]),
        min(1.0, at.junction_px / ROUTE_DISTANCE_SCALE_PX)
        if math.isfinite(at.junction_px)
        else 1.0,
        min(1.0, at.off_px / ROUTE_DISTANCE_SCALE_PX),
        min(1.0, at.remaining_px / ROUTE_DISTANCE_SCALE_PX),
    )


def _way_px(to_px, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Unit direction (x right, y up) from ``a`` to ``b`` (mm) in the image."""
    d = np.asarray(to_px(b), float) - np.asarray(to_px(a), float)
    d = np.array([d[0], -d[1]])  # rows grow downwards
    n = float(np.hypot(*d))
    return np.zeros(2) if n < 1e-9 else d / n


def _other_way(
    phantom: Phantom, vid: str, b: float, route_way: str | None, to_px, chord_mm: float
) -> np.ndarray:
    """The other way out at branch arc ``b`` of ``vid`` (the route takes ``route_way``; None:
    straight on) nearest in angle to the route's, in the image, each the chord over
    ``chord_mm`` (mm) along its vessel; (0, 0) when there is none."""
    v = phantom.vessels[vid]
    start = v.point(b)
    ways = {
        ch: phantom.vessels[ch].point(min(chord_mm, phantom.vessels[ch].length))
        for bb, ch in phantom.branches.get(vid, ())
        if bb == b
    }
    if v.length - b > 2.0:
        ways[None] = v.point(min(v.length, b + chord_mm))
    if route_way not in ways:
        return np.zeros(2)
    route_dir = _way_px(to_px, start, ways.pop(route_way))
    dirs = [_way_px(to_px, start, end) for end in ways.values()]
    return max(dirs, key=lambda d: float(d @ route_dir)) if dirs else np.zeros(2)
