"""The ``cathlog.phantom/1`` file format: a vessel tree in millimetres, and its geometry.

A phantom is a tree of vessels rooted at the catheter's entry. Each vessel is a centerline
(at least two points, x right, y up, z towards the camera, mm) with a radius (mm, one value or
one per point). A child vessel's first point lies on its parent's centerline (within the
parent's radius); that point is a bifurcation. ``load_phantom`` validates a file and returns a
:class:`Phantom` whose vessels carry dense arc-length tables, so the simulator's lookups are a
multiply and an index.

The centerline is interpolated with a spline through the given points (cubic where there are
four or more points, lower order otherwise) and resampled every ``TABLE_STEP_MM``; validation
uses the polyline exactly as written, so what the file says is what is checked.
"""

from __future__ import annotations

import math
import reprlib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.interpolate import make_interp_spline

from cathlog import untrusted
from cathlog.errors import PhantomError

FORMAT = "cathlog.phantom/1"
TABLE_STEP_MM = 0.25
BUILTIN_DIR = "phantoms"


@dataclass(frozen=True)
class CameraSpec:
    """The overhead camera: orthographic projection of x-y onto the image.

    ``mm_per_px`` is the pixel scale (mm/px); ``center_mm`` the x-y point (mm) at the image
    centre. Pixel coordinates are (col, row) with rows growing downwards.
    """

    width_px: int
    height_px: int
    mm_per_px: float
    center_mm: tuple[float, float]

    def to_px(self, xyz_mm: np.ndarray) -> np.ndarray:
        """(..., >=2) mm -> (..., 2) px (col, row), float."""
        xyz_mm = np.asarray(xyz_mm, dtype=float)
        col = (xyz_mm[..., 0] - self.center_mm[0]) / self.mm_per_px + self.width_px / 2.0
        row = self.height_px / 2.0 - (xyz_mm[..., 1] - self.center_mm[1]) / self.mm_per_px
        return np.stack([col, row], axis=-1)

    def to_mm(self, px: np.ndarray) -> np.ndarray:
        """(..., 2) px (col, row) -> (..., 2) mm (x, y) in the image plane."""
        px = np.asarray(px, dtype=float)
        x = (px[..., 0] - self.width_px / 2.0) * self.mm_per_px + self.center_mm[0]
        y = (self.height_px / 2.0 - px[..., 1]) * self.mm_per_px + self.center_mm[1]
        return np.stack([x, y], axis=-1)

    def scaled(self, width_px: int, height_px: int) -> CameraSpec:
        """The same field of view at another resolution (for tiny test cameras)."""
        scale = self.width_px / width_px
        return CameraSpec(width_px, height_px, self.mm_per_px * scale, self.center_mm)


@dataclass(frozen=True, eq=False)
class Vessel:
    """One vessel: its centerline tables and where it leaves its parent.

    ``pos`` (M, 3) mm, ``tan`` (M, 3) unit tangents and ``rad`` (M,) mm are sampled every
    ``TABLE_STEP_MM`` of arc length from 0 to ``length`` (mm). ``branch_arc`` is the arc
    length (mm) on the parent where this vessel starts (NaN for the root).
    """

    id: str
    parent: str | None
    points: np.ndarray
    radii: np.ndarray
    pos: np.ndarray
    tan: np.ndarray
    rad: np.ndarray
    length: float
    branch_arc: float = math.nan
    children: tuple[str, ...] = ()

    def index(self, s: float) -> int:
        """Table index of arc length ``s`` (mm), clamped to the vessel."""
        i = int(s / TABLE_STEP_MM + 0.5)
        return 0 if i < 0 else (len(self.pos) - 1 if i >= len(self.pos) else i)

    def point(self, s: float) -> np.ndarray:
        return self.pos[self.index(s)]

    def tangent(self, s: float) -> np.ndarray:
        return self.tan[self.index(s)]

    def radius(self, s: float) -> float:
        return float(self.rad[self.index(s)])

    def direction(self, s0: float, span_mm: float = 5.0) -> np.ndarray:
        """Mean direction (unit) of the centerline from ``s0`` over ``span_mm`` (mm)."""
        a = self.point(s0)
        b = self.point(min(self.length, s0 + span_mm))
        d = b - a
        n = float(np.linalg.norm(d))
        return self.tangent(s0) if n < 1e-9 else d / n


@dataclass(frozen=True)
class Target:
    vessel: str
    arc_mm: float
    tolerance_mm: float


@dataclass(frozen=True, eq=False)
class Phantom:
    """A validated phantom. ``vessels`` keeps the file's order; ``root`` is the entry vessel."""

    name: str
    description: str
    camera: CameraSpec
    vessels: dict[str, Vessel]
    root: str
    target: Target
    source: str  # the file's text, verbatim (recorded as an attachment)
    path: str  # where it was read from ("builtin:NAME" for built-in phantoms)
    # branch points per vessel: sorted (arc mm, child id) pairs
    branches: dict[str, tuple[tuple[float, str], ...]] = field(default_factory=dict)

    @property
    def entry_point(self) -> np.ndarray:
        return self.vessels[self.root].pos[0]

    @property
    def target_point(self) -> np.ndarray:
        return self.vessels[self.target.vessel].point(self.target.arc_mm)

    def route(self) -> list[str]:
        """Vessel ids from the entry to the target vessel."""
        chain = [self.target.vessel]
        while self.vessels[chain[-1]].parent is not None:
            chain.append(self.vessels[chain[-1]].parent)
        return chain[::-1]

    def route_length(self) -> float:
        """Arc length (mm) from the entry to the target along the vessels."""
        return self.tree_distance(self.root, 0.0, self.target.vessel, self.target.arc_mm)

    def ancestry(self, vessel: str, s: float) -> list[tuple[str, float]]:
        """[(vessel, arc on it), ...] from (vessel, s) up to the root."""
        out = [(vessel, s)]
        v = self.vessels[vessel]
        while v.parent is not None:
            out.append((v.parent, v.branch_arc))
            v = self.vessels[v.parent]
        return out

    def tree_distance(self, va: str, sa: float, vb: str, sb: float) -> float:
        """Distance (mm) between two centerline points, travelling along the vessel tree."""
        up_a = self.ancestry(va, sa)
        up_b = dict(self.ancestry(vb, sb))
        cost = 0.0
        for vessel, s in up_a:
            if vessel in up_b:
                # climb from b to the common vessel, then travel along it
                cost_b = 0.0
                for vessel_b, s_b in self.ancestry(vb, sb):
                    if vessel_b == vessel:
                        return cost + cost_b + abs(s - s_b)
                    cost_b += s_b
            cost += s
        raise AssertionError("a phantom tree always has a common root")

    def bifurcation_points(self) -> np.ndarray:
        """(K, 3) mm: the distinct points where children leave their parents."""
        pts: list[np.ndarray] = []
        for vid, branch_list in self.branches.items():
            for arc, _child in branch_list:
                p = self.vessels[vid].point(arc)
                if not any(np.linalg.norm(p - q) < 1.0 for q in pts):
                    pts.append(p)
        return np.array(pts).reshape(-1, 3)


# --- loading -------------------------------------------------------------------------------


def builtin_names() -> list[str]:
    folder = resources.files("cathlog.sim") / BUILTIN_DIR
    return sorted(p.name[: -len(".json")] for p in folder.iterdir() if p.name.endswith(".json"))


def load_phantom(name_or_path: str | Path) -> Phantom:
    """Load a built-in phantom by name (``renal``) or a ``cathlog.phantom/1`` file by path. A
    generated anatomy (``family:renal?pool=1&seed=5``) is loaded by
    :func:`cathlog.sim.catalog.load_phantom`, which also takes these."""
    text_path = str(name_or_path)
    if text_path.startswith("family:"):
        raise PhantomError(
            f"phantom {text_path!r} names a generated anatomy: load it with "
            "cathlog.sim.catalog.load_phantom (this loader reads built-ins and files)"
        )
    if text_path in builtin_names():
        folder = resources.files("cathlog.sim") / BUILTIN_DIR
        text = (folder / f"{text_path}.json").read_text()
        return parse_phantom(text, f"builtin:{text_path}")
    path = Path(text_path)
    if not path.exists():
        raise PhantomError(
            f"phantom {text_path!r}: no such file and not a built-in phantom "
            f"(built-in: {', '.join(builtin_names())}); pass --phantom NAME or a path to a "
            f"{FORMAT} JSON file"
        )
    data = untrusted.read_bytes(path, limit="phantom_bytes", error=PhantomError, what="phantom")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise PhantomError(
            f"phantom {path}: not UTF-8 text ({err.reason} at byte {err.start})"
        ) from None
    return parse_phantom(text, str(path))


def parse_phantom(text: str, origin: str = "<string>") -> Phantom:
    """Validate the JSON text of a phantom and build its geometry; ``origin`` names it in errors.

    The text is untrusted: its size, JSON depth, vessel and point counts, camera, scale, radii
    and coordinates are checked against :func:`cathlog.untrusted.limits` before any geometry
    is built, so a crafted file costs at most what the limits allow."""
    origin = untrusted.printable(origin, 300)
    doc = untrusted.loads(text, origin, error=PhantomError, limit="phantom_bytes")
    check = _Checker(origin)
    check.expect(isinstance(doc, dict), "(top level)", "a JSON object", type(doc).__name__)
    fmt = doc.get("format")
    check.expect(fmt == FORMAT, "format", f"{FORMAT!r}", _short(fmt))
    units = doc.get("units", "mm")
    check.expect(units == "mm", "units", "'mm'", _short(units))
    camera = _parse_camera(doc.get("camera"), check)
    raw = doc.get("vessels")
    check.expect(isinstance(raw, list) and raw, "vessels", "a non-empty list", _short(raw))
    check.within(len(raw), "vessels", "vessels", "vessels")
    vessels = _parse_vessels(raw, camera, check)
    root = _check_tree(vessels, doc.get("entry"), check)
    vessels = _attach_children(vessels, check)
    target = _parse_target(doc.get("target"), vessels, check)
    branches = {
        vid: tuple(sorted((vessels[c].branch_arc, c) for c in v.children))
        for vid, v in vessels.items()
        if v.children
    }
    return Phantom(
        name=check.text(doc.get("name", Path(origin).stem), "name"),
        description=check.text(doc.get("description", ""), "description"),
        camera=camera,
        vessels=vessels,
        root=root,
        target=target,
        source=text,
        path=origin,
        branches=branches,
    )


class _Checker:
    """Raises one PhantomError naming the file, the field, what was expected and what was found."""

    def __init__(self, origin: str):
        self.origin = origin

    def fail(self, where: str, expected: str, found: str) -> None:
        raise PhantomError(f"{self.origin}: {where}: expected {expected}, found {found}")

    def expect(self, ok: bool, where: str, expected: str, found: str) -> None:
        if not ok:
            self.fail(where, expected, found)

    def number(self, value: object, where: str, *, positive: bool = False) -> float:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        ok = ok and math.isfinite(value) and (value > 0 or not positive)
        if not ok:  # the message only on failure: this runs for every coordinate
            self.fail(where, "a positive number" if positive else "a number", _short(value))
        return float(value)

    def within(self, value: float, where: str, what: str, limit: str) -> None:
        """A PhantomError when ``value`` is above ``limits().<limit>`` (below, for *_min)."""
        bound = getattr(untrusted.limits(), limit)
        if (value < bound) if "_min" in limit else (value > bound):
            raise untrusted.over_limit(PhantomError, self.origin, where, f"{value:g} {what}", limit)

    def text(self, value: object, where: str) -> str:
        self.expect(isinstance(value, str), where, "a string", _short(value))
        return str(value)


_REPR = reprlib.Repr(maxlevel=2, maxlist=4, maxdict=4, maxstring=40, maxother=40)


def _short(value: object) -> str:
    """A bounded, terminal-safe repr of a value from the file (a vessel list may be MBs)."""
    return untrusted.printable(_REPR.repr(value), 80)


MIN_CAMERA_PX = 8  # the smallest image the renderer and perception work on


def _parse_camera(raw: object, check: _Checker) -> CameraSpec:
    check.expect(isinstance(raw, dict), "camera", "an object", _short(raw))
    width, height = (_pixels(raw.get(key), f"camera.{key}", check) for key in _SIDES)
    scale = check.number(raw.get("mm_per_px"), "camera.mm_per_px", positive=True)
    check.within(scale, "camera.mm_per_px", "mm/px", "mm_per_px_min")
    check.within(scale, "camera.mm_per_px", "mm/px", "mm_per_px_max")
    center = raw.get("center_mm", [0.0, 0.0])
    check.expect(
        isinstance(center, list) and len(center) == 2, "camera.center_mm", "[x, y]", _short(center)
    )
    cx, cy = (check.number(c, "camera.center_mm") for c in center)
    return CameraSpec(int(width), int(height), scale, (cx, cy))


_SIDES = ("width_px", "height_px")


def _pixels(value: object, where: str, check: _Checker) -> int:
    """A camera side (px): a whole number, at least MIN_CAMERA_PX, within the camera_px limit."""
    n = check.number(value, where, positive=True)
    check.expect(
        n.is_integer() and n >= MIN_CAMERA_PX, where, f"a whole number >= {MIN_CAMERA_PX}", f"{n:g}"
    )
    check.within(n, where, "px", "camera_px")
    return int(n)


def _view_box(camera: CameraSpec) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) (3,) mm: where centerline points may lie, the camera's view widened by the
    view_margin limit on each side (x, y; z within the span of the larger side)."""
    grow = 1.0 + 2.0 * untrusted.limits().view_margin
    half = np.array([camera.width_px, camera.height_px], float) * camera.mm_per_px / 2.0 * grow
    centre = np.array([*camera.center_mm, 0.0])
    half = np.array([half[0], half[1], half.max()])
    return centre - half, centre + half


def _parse_vessels(raw: list, camera: CameraSpec, check: _Checker) -> dict[str, Vessel]:
    vessels: dict[str, Vessel] = {}
    box = _view_box(camera)
    points_total, length_total = 0, 0.0
    for i, item in enumerate(raw):
        where = f"vessels[{i}]"
        if not isinstance(item, dict):
            check.fail(where, "an object", _short(item))
        vid = item.get("id")
        if not (isinstance(vid, str) and vid != ""):
            check.fail(f"{where}.id", "a string", _short(vid))
        where = f"vessels[{i}] ({untrusted.printable(repr(vid), 60)})"
        check.expect(vid not in vessels, f"{where}.id", "a unique id", f"a duplicate of {vid!r}")
        parent = item.get("parent")
        if not (parent is None or isinstance(parent, str)):
            check.fail(f"{where}.parent", "null or an id", _short(parent))
        points = _parse_points(item.get("centerline"), f"{where}.centerline", box, check)
        points_total += len(points)
        check.within(points_total, "vessels (all centerlines)", "points", "phantom_points")
        length_total += float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))
        check.within(length_total, "vessels (all centerlines)", "mm long", "centerline_mm")
        radii = _parse_radii(item.get("radius"), len(points), f"{where}.radius", check)
        vessels[vid] = _build_vessel(vid, parent, points, radii)
    return vessels


def _parse_points(
    raw: object, where: str, box: tuple[np.ndarray, np.ndarray], check: _Checker
) -> np.ndarray:
    if not isinstance(raw, list):
        check.fail(where, "a list of [x, y, z] points", _short(raw))
    check.expect(len(raw) >= 2, where, "at least 2 points", f"{len(raw)}")
    check.within(len(raw), where, "points", "points")
    for j, p in enumerate(raw):
        if not (isinstance(p, list) and len(p) == 3):
            check.fail(f"{where}[{j}]", "[x, y, z]", _short(p))
        for c in p:
            check.number(c, f"{where}[{j}]")
    points = np.array(raw, dtype=float)
    outside = np.flatnonzero(np.any((points < box[0]) | (points > box[1]), axis=1))
    if len(outside):
        j = int(outside[0])
        raise untrusted.over_limit(
            PhantomError,
            check.origin,
            f"{where}[{j}]",
            f"the point {points[j].tolist()} mm, outside the camera's view "
            f"(x {box[0][0]:g} to {box[1][0]:g}, y {box[0][1]:g} to {box[1][1]:g}, "
            f"z {box[0][2]:g} to {box[1][2]:g} mm),",
            "view_margin",
        )
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    check.expect(bool(np.all(steps > 1e-6)), where, "distinct consecutive points", "a repeat")
    return points


def _parse_radii(raw: object, n: int, where: str, check: _Checker) -> np.ndarray:
    if isinstance(raw, list):
        check.expect(len(raw) == n, where, f"one radius per point ({n})", f"{len(raw)}")
        radii = np.array([check.number(r, where, positive=True) for r in raw])
    else:
        radii = np.full(n, check.number(raw, where, positive=True))
    check.within(float(radii.min()), where, "mm", "radius_min_mm")
    check.within(float(radii.max()), where, "mm", "radius_max_mm")
    return radii


def _build_vessel(vid: str, parent: str | None, points: np.ndarray, radii: np.ndarray) -> Vessel:
    chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    if len(points) == 2:  # a straight segment: its tables exactly, without a spline (~20x faster)
        length = float(chord[-1])
        s = np.arange(0.0, length + 1e-9, TABLE_STEP_MM)
        direction = (points[1] - points[0]) / length
        pos = points[0] + s[:, None] * direction
        tan = np.repeat(direction[None, :], len(s), axis=0)
        rad = np.interp(s, chord, radii)
        return Vessel(vid, parent, points, radii, pos, tan, rad, length)
    k = min(3, len(points) - 1)
    spline = make_interp_spline(chord, points, k=k)
    # arc length of the spline, sampled finely enough that the table step is exact to ~1%
    u = np.linspace(0.0, chord[-1], max(64, int(chord[-1] / 0.05)))
    dense = spline(u)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
    length = float(arc[-1])
    s = np.arange(0.0, length + 1e-9, TABLE_STEP_MM)
    u_of_s = np.interp(s, arc, u)
    pos = spline(u_of_s)
    tan = spline.derivative()(u_of_s)
    tan /= np.linalg.norm(tan, axis=1, keepdims=True)
    rad = np.interp(u_of_s, chord, radii)
    return Vessel(vid, parent, points, radii, pos, tan, rad, length)


def _check_tree(vessels: dict[str, Vessel], entry: object, check: _Checker) -> str:
    for vid, v in vessels.items():
        if v.parent is not None and v.parent not in vessels:
            check.fail(f"vessel {_short(vid)}.parent", "the id of another vessel", _short(v.parent))
    roots = [vid for vid, v in vessels.items() if v.parent is None]
    _check_acyclic(vessels, check)
    check.expect(len(roots) == 1, "vessels", "exactly one root (parent: null)", _short(roots))
    check.expect(isinstance(entry, dict), "entry", '{"vessel": ID}', _short(entry))
    entry_vessel = entry.get("vessel")
    check.expect(
        isinstance(entry_vessel, str) and entry_vessel in vessels,
        "entry.vessel",
        "a vessel id",
        _short(entry_vessel),
    )
    check.expect(
        entry_vessel == roots[0],
        "entry.vessel",
        f"the root vessel {_short(roots[0])}",
        _short(entry_vessel),
    )
    return roots[0]


def _check_acyclic(vessels: dict[str, Vessel], check: _Checker) -> None:
    """Walking up from every vessel reaches the root: linear time, as each vessel is walked
    over once (a walk stops at the first vessel already known to reach the root)."""
    reaches_root: set[str] = set()
    for vid in vessels:
        path: list[str] = []
        on_path: set[str] = set()
        cur: str | None = vid
        while cur is not None and cur not in reaches_root:
            if cur in on_path:
                cycle = [*path[path.index(cur) :], cur]
                shown = " -> ".join(untrusted.printable(c, 40) for c in cycle[:8])
                check.fail(
                    f"vessel {_short(cur)}.parent",
                    "a tree (no cycles)",
                    shown + (" -> ..." if len(cycle) > 8 else ""),
                )
            path.append(cur)
            on_path.add(cur)
            cur = vessels[cur].parent
        reaches_root.update(path)


def _polyline_closest(points: np.ndarray, q: np.ndarray) -> tuple[float, float, float]:
    """(distance mm, arc mm along the polyline, segment fraction) of the closest point to q
    (the first segment of the closest, as a loop over them would find)."""
    a, ab = points[:-1], np.diff(points, axis=0)
    seg = np.linalg.norm(ab, axis=1)
    t = np.clip(np.einsum("ij,ij->i", q - a, ab) / (seg * seg), 0.0, 1.0)
    d = np.linalg.norm(a + t[:, None] * ab - q, axis=1)
    i = int(np.argmin(d))
    arc0 = float(np.sum(seg[:i]))
    return float(d[i]), arc0 + float(t[i] * seg[i]), float(t[i])


def _attach_children(vessels: dict[str, Vessel], check: _Checker) -> dict[str, Vessel]:
    out: dict[str, Vessel] = {}
    children: dict[str, list[str]] = {vid: [] for vid in vessels}
    branch_arc: dict[str, float] = {}
    for vid, v in vessels.items():
        if v.parent is None:
            continue
        parent = vessels[v.parent]
        dist, _arc, _t = _polyline_closest(parent.points, v.points[0])
        # the closest point on the interpolated centerline gives the arc used by the simulator
        i = int(np.argmin(np.linalg.norm(parent.pos - v.points[0], axis=1)))
        radius = float(parent.rad[i])
        if dist > radius:
            check.fail(
                f"vessel {vid!r}.centerline[0]",
                f"a point on the centerline of its parent {v.parent!r} (within its radius "
                f"{radius:.2f} mm)",
                f"a point {dist:.2f} mm away",
            )
        branch_arc[vid] = i * TABLE_STEP_MM
        children[v.parent].append(vid)
    for vid, v in vessels.items():
        out[vid] = Vessel(
            v.id,
            v.parent,
            v.points,
            v.radii,
            v.pos,
            v.tan,
            v.rad,
            v.length,
            branch_arc.get(vid, math.nan),
            tuple(children[vid]),
        )
    return out


def _parse_target(raw: object, vessels: dict[str, Vessel], check: _Checker) -> Target:
    check.expect(isinstance(raw, dict), "target", "an object", _short(raw))
    vid = raw.get("vessel")
    check.expect(
        isinstance(vid, str) and vid in vessels, "target.vessel", "a vessel id", _short(vid)
    )
    arc = check.number(raw.get("arc_mm"), "target.arc_mm")
    tol = check.number(raw.get("tolerance_mm"), "target.tolerance_mm", positive=True)
    written = float(np.sum(np.linalg.norm(np.diff(vessels[vid].points, axis=0), axis=1)))
    check.expect(
        0.0 <= arc <= written,
        "target.arc_mm",
        f"an arc length within vessel {vid!r} (0 to {written:.1f} mm)",
        f"{arc}",
    )
    return Target(vid, arc, tol)
