"""Seeing a phantom: what the camera shows of it, annotated, to check a file before using it.

:func:`draw_phantom` renders any loaded :class:`~cathlog.sim.phantom.Phantom` side by side as
the camera sees it (the saline-filled phantom, no catheter) and as its contrast roadmap (what
junctions are read from), and draws on both: each vessel's id (with its takeoff angle and, when
it leaves the image plane, which way), the true branch points of the file (blue crosses, named
``parent@arc``), the junctions the perception finds in the roadmap image (red circles: forks of
the lumens' skeleton; orange: daughters seen by their shading over the parent), each joined to
the nearest true branch point with the distance, the entry, the target and its tolerance, a
10 mm scale bar and a legend. :func:`describe_phantom` says the same in text, with warnings
(a branch point the image does not show, a junction found where the file has none, steep
branches that are entered by catching their ostium). ``cathlog phantom show`` is a thin layer
over both; a generator of phantoms can call them on each phantom it makes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment

from cathlog.sim.camera import Camera, CameraConfig
from cathlog.sim.catheter import CatheterConfig, find_ostia
from cathlog.sim.phantom import Phantom
from cathlog.vision.roadmap import roadmap_junctions

# BGR colours
_TRUE = (200, 90, 20)  # blue
_FORK = (40, 40, 220)  # red
_SHADING = (0, 150, 255)  # orange
_ENTRY = (40, 160, 40)  # green
_TARGET = (200, 40, 200)  # magenta
_TEXT = (20, 20, 20)
_FONT = cv2.FONT_HERSHEY_SIMPLEX
MATCH_MM = 6.0  # a found junction this close to a true branch point is that branch point


@dataclass(frozen=True)
class JunctionCheck:
    """A true branch point of the file and the junction found nearest to it in the image."""

    key: str  # "parent@arc mm", the simulator's spelling
    children: tuple[str, ...]  # the daughters leaving there
    true_px: tuple[float, float]  # (col, row)
    found_px: tuple[float, float] | None  # nearest junction found in the roadmap image
    kind: str  # "fork" or "shading" ("" when none was found)
    distance_mm: float  # between the two, mm (inf when none was found)

    @property
    def seen(self) -> bool:
        return self.distance_mm <= MATCH_MM


@dataclass(frozen=True, eq=False)
class PhantomView:
    """What :func:`inspect_phantom` computed: the camera, the images and the junction checks."""

    phantom: Phantom
    camera: Camera
    found_px: np.ndarray  # (M, 2) junctions found in the roadmap image
    kinds: tuple[str, ...]
    checks: tuple[JunctionCheck, ...]
    unmatched_px: np.ndarray  # (U, 2) found junctions with no true branch point near them


def inspect_phantom(phantom: Phantom, camera: CameraConfig | None = None) -> PhantomView:
    """Render ``phantom``'s camera and roadmap and match the junctions found in the roadmap
    image to the file's branch points."""
    cam = Camera(phantom, camera)
    found = roadmap_junctions(cam.roadmap())
    mm = cam.spec.mm_per_px
    true = []  # (key, daughters, px)
    for vid, branch_list in phantom.branches.items():
        for b in sorted({round(b, 6) for b, _ in branch_list}):
            children = tuple(ch for bb, ch in branch_list if abs(bb - b) < 1e-6)
            true.append((f"{vid}@{b:.1f}mm", children, cam.to_px(phantom.vessels[vid].point(b))))
    # one found junction per branch point at most: the assignment of least total distance
    pairs: dict[int, int] = {}
    if true and len(found.points_px):
        cost = np.array([np.hypot(*(found.points_px - t).T) for _, _, t in true]) * mm
        rows, cols = linear_sum_assignment(cost)
        pairs = {int(r): int(c) for r, c in zip(rows, cols, strict=True)}
    checks, used = [], set()
    for i, (key, children, t) in enumerate(true):
        k = pairs.get(i)
        if k is None:
            checks.append(
                JunctionCheck(key, children, (float(t[0]), float(t[1])), None, "", math.inf)
            )
            continue
        distance = float(np.hypot(*(found.points_px[k] - t)) * mm)
        if distance <= MATCH_MM:
            used.add(k)
        checks.append(
            JunctionCheck(
                key,
                children,
                (float(t[0]), float(t[1])),
                (float(found.points_px[k, 0]), float(found.points_px[k, 1])),
                found.kinds[k],
                distance,
            )
        )
    unmatched = np.array(
        [p for i, p in enumerate(found.points_px) if i not in used], dtype=float
    ).reshape(-1, 2)
    return PhantomView(phantom, cam, found.points_px, found.kinds, tuple(checks), unmatched)


def _direction_note(phantom: Phantom, vid: str) -> str:
    """'towards the camera' / 'away from the camera' for a vessel leaving the image plane."""
    v = phantom.vessels[vid]
    d = v.direction(0.0, span_mm=min(10.0, v.length))
    if abs(d[2]) < math.sin(math.radians(20.0)):
        return ""
    return "towards camera" if d[2] > 0 else "away from camera"


def describe_phantom(view: PhantomView, catheter: CatheterConfig | None = None) -> list[str]:
    """Lines of text: the vessels, the junctions true and found, and warnings."""
    p, cam = view.phantom, view.camera
    c = catheter or CatheterConfig()
    ostia = find_ostia(p, c.ostium_takeoff_deg)
    lines = [
        f"{p.name} ({p.path}): {len(p.vessels)} vessels, {len(view.checks)} branch points, "
        f"route {' -> '.join(p.route())} ({p.route_length():.1f} mm); target "
        f"{p.target.vessel} at {p.target.arc_mm:g} mm (tolerance {p.target.tolerance_mm:g} mm)",
        f"camera {cam.spec.width_px}x{cam.spec.height_px} px at {cam.spec.mm_per_px:g} mm/px",
        "vessels:",
    ]
    for vid, v in p.vessels.items():
        where = "root (entry)" if v.parent is None else f"from {v.parent} at {v.branch_arc:.1f} mm"
        extra = []
        if v.parent is not None:
            axis = p.vessels[v.parent].tangent(v.branch_arc)
            takeoff = math.degrees(math.acos(float(np.clip(axis @ v.direction(0.0), -1, 1))))
            extra.append(f"takeoff {takeoff:.0f} deg")
        if vid in ostia:
            extra.append("steep: entered by catching its ostium")
        note = _direction_note(p, vid)
        if note:
            extra.append(note)
        lines.append(
            f"  {vid:16} {where:28} length {v.length:5.1f} mm, radius {v.rad.min():.1f}-"
            f"{v.rad.max():.1f} mm" + (f"; {', '.join(extra)}" if extra else "")
        )
    lines.append("junctions (true branch point -> nearest found in the roadmap image):")
    for ch in view.checks:
        found = (
            f"{ch.kind} {ch.distance_mm:.1f} mm away"
            if ch.found_px is not None
            else "nothing found"
        )
        flag = "" if ch.seen else "   <- NOT SEEN in the image"
        lines.append(f"  {ch.key:16} -> {', '.join(ch.children):24} {found}{flag}")
    for q in view.unmatched_px:
        lines.append(
            f"  warning: a junction found at ({q[0]:.0f}, {q[1]:.0f}) px has no branch "
            "point of the file near it"
        )
    missed = [ch.key for ch in view.checks if not ch.seen]
    if missed:
        lines.append(
            f"  warning: {', '.join(missed)} not seen in the roadmap image: in image mode the "
            "expert loop is not told it reaches them"
        )
    return lines


def draw_phantom(view_or_phantom: PhantomView | Phantom) -> np.ndarray:
    """(H + legend, 2 W, 3) uint8 BGR: the camera's view and the roadmap, annotated (module
    docstring). Takes a :class:`PhantomView` or a phantom (then inspects it)."""
    view = (
        view_or_phantom
        if isinstance(view_or_phantom, PhantomView)
        else inspect_phantom(view_or_phantom)
    )
    p, cam = view.phantom, view.camera
    scale = max(0.5, cam.spec.width_px / 960.0)
    panels = []
    for image, title in ((cam.background, "camera"), (cam.roadmap(), "contrast roadmap")):
        panel = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_GRAY2BGR)
        _annotate(panel, view, scale)
        _label(panel, f"{p.name}: {title}", (10, int(28 * scale)), scale * 0.8, _TEXT, 2)
        panels.append(panel)
    top = np.hstack(panels)
    return np.vstack([top, _legend(top.shape[1], view, scale)])


def _label(img, text, org, size, colour, thick=1) -> None:
    org = (int(org[0]), int(org[1]))
    cv2.putText(img, text, org, _FONT, size, (255, 255, 255), thick + 3, cv2.LINE_AA)
    cv2.putText(img, text, org, _FONT, size, colour, thick, cv2.LINE_AA)


def _fit_label(img, text, org, size, colour, placed: list | None = None) -> None:
    """A label moved inside the image if it would run off its edges, and down past the
    labels already ``placed`` (boxes, updated) that it would cover."""
    (w, h), _ = cv2.getTextSize(text, _FONT, size, 1)
    x = min(max(2.0, float(org[0])), img.shape[1] - w - 4.0)
    y = min(max(h + 2.0, float(org[1])), img.shape[0] - 4.0)
    if placed is not None:
        for _ in range(8):
            box = (x, y - h - 2, x + w + 2, y + 4)
            if not any(_overlap(box, b) for b in placed):
                break
            y += h + 8
        placed.append((x, y - h - 2, x + w + 2, y + 4))
    _label(img, text, (x, y), size, colour)


def _overlap(a, b) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _pt(xy) -> tuple[int, int]:
    return round(float(xy[0])), round(float(xy[1]))


def _annotate(img: np.ndarray, view: PhantomView, scale: float) -> None:
    p, cam = view.phantom, view.camera
    s = scale
    font = 0.5 * s
    placed: list = []  # label boxes, so that labels do not cover each other
    for vid, v in p.vessels.items():  # vessel ids beside the centerline, outside the lumen
        at = 0.45 * v.length
        mid = cam.to_px(v.point(at))
        t = v.tangent(at)
        side = np.array([t[1], t[0]])  # across the vessel in the image (rows grow downwards)
        side = side / max(1e-9, float(np.hypot(*side)))
        if side[0] < 0:
            side = -side  # labels to the right of the vessel
        where = mid + side * (v.radius(at) / cam.spec.mm_per_px + 6 * s)
        note = _direction_note(p, vid)
        _fit_label(img, vid + (f" ({note})" if note else ""), where, font, _TEXT, placed)
    for ch in view.checks:
        t = _pt(ch.true_px)
        cv2.drawMarker(img, t, _TRUE, cv2.MARKER_CROSS, int(18 * s), max(1, int(2 * s)))
        if ch.found_px is not None and ch.seen:
            cv2.line(img, t, _pt(ch.found_px), _TRUE, 1, cv2.LINE_AA)
            _label(
                img,
                f"{ch.distance_mm:.1f} mm",
                ch.true_px + np.array([8, 16]) * s,
                font * 0.9,
                _TRUE,
            )
        _label(img, ch.key, ch.true_px + np.array([8, -8]) * s, font * 0.9, _TRUE)
    for q, kind in zip(view.found_px, view.kinds, strict=True):
        colour = _FORK if kind == "fork" else _SHADING
        cv2.circle(img, _pt(q), int(10 * s), colour, max(1, int(2 * s)), cv2.LINE_AA)
    entry = cam.to_px(p.entry_point)
    cv2.drawMarker(img, _pt(entry), _ENTRY, cv2.MARKER_TRIANGLE_UP, int(22 * s), max(1, int(3 * s)))
    _fit_label(img, "entry", entry + np.array([10, 20]) * s, font, _ENTRY)
    target = cam.to_px(p.target_point)
    radius = p.target.tolerance_mm / cam.spec.mm_per_px
    cv2.circle(img, _pt(target), max(2, int(radius)), _TARGET, max(1, int(2 * s)), cv2.LINE_AA)
    _fit_label(img, "target", target + np.array([-20 * s, radius + 18 * s]), font, _TARGET)
    bar = 10.0 / cam.spec.mm_per_px  # 10 mm
    h = img.shape[0]
    x0, y0 = int(20 * s), h - int(20 * s)
    cv2.line(img, (x0, y0), (x0 + int(bar), y0), _TEXT, max(1, int(3 * s)))
    _label(img, "10 mm", (x0, y0 - 8 * s), font, _TEXT)


def _legend(width: int, view: PhantomView, scale: float) -> np.ndarray:
    s = scale
    band = np.full((int(70 * s), width, 3), 255, np.uint8)
    y = int(28 * s)
    items = [
        ("x true branch point (file)", _TRUE),
        ("o junction found: fork", _FORK),
        ("o found: shading (daughter over its parent)", _SHADING),
        ("^ entry", _ENTRY),
        ("o target (tolerance)", _TARGET),
    ]
    x = int(10 * s)
    for text, colour in items:
        cv2.putText(band, text, (x, y), _FONT, 0.55 * s, colour, max(1, int(2 * s)), cv2.LINE_AA)
        x += int((len(text) * 11 + 30) * s)
    seen = sum(ch.seen for ch in view.checks)
    summary = (
        f"{seen}/{len(view.checks)} branch points seen in the roadmap image (within {MATCH_MM:g} "
        f"mm), {len(view.unmatched_px)} junctions found where the file has none"
    )
    cv2.putText(band, summary, (int(10 * s), int(58 * s)), _FONT, 0.55 * s, _TEXT, 1, cv2.LINE_AA)
    return band
