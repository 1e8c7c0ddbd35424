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

import itertools
import json
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.interpolate import make_interp_spline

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
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise PhantomError(f"phantom {path}: cannot read the file ({err})") from err
    return parse_phantom(text, str(path))


def parse_phantom(text: str, origin: str = "<string>") -> Phantom:
    """Validate the JSON text of a phantom and build its geometry; ``origin`` names it in errors."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise PhantomError(
            f"{origin}: not valid JSON at line {err.lineno}, column {err.colno}: {err.msg}"
        ) from err
    check = _Checker(origin)
    check.expect(isinstance(doc, dict), "(top level)", "a JSON object", type(doc).__name__)
    fmt = doc.get("format")
    check.expect(fmt == FORMAT, "format", f"{FORMAT!r}", repr(fmt))
    units = doc.get("units", "mm")
    check.expect(units == "mm", "units", "'mm'", repr(units))
    camera = _parse_camera(doc.get("camera"), check)
    raw = doc.get("vessels")
    check.expect(isinstance(raw, list) and raw, "vessels", "a non-empty list", repr(raw)[:40])
    vessels = _parse_vessels(raw, check)
    root = _check_tree(vessels, doc.get("entry"), check)
    vessels = _attach_children(vessels, check)
    target = _parse_target(doc.get("target"), vessels, check)
    branches = {
        vid: tuple(sorted((vessels[c].branch_arc, c) for c in v.children))
        for vid, v in vessels.items()
        if v.children
    }
    return Phantom(
        name=str(doc.get("name", Path(origin).stem)),
        description=str(doc.get("description", "")),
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
        self.expect(ok, where, "a positive number" if positive else "a number", repr(value))
        return float(value)


def _parse_camera(raw: object, check: _Checker) -> CameraSpec:
    check.expect(isinstance(raw, dict), "camera", "an object", repr(raw))
    width = check.number(raw.get("width_px"), "camera.width_px", positive=True)
    height = check.number(raw.get("height_px"), "camera.height_px", positive=True)
    scale = check.number(raw.get("mm_per_px"), "camera.mm_per_px", positive=True)
    center = raw.get("center_mm", [0.0, 0.0])
    check.expect(
        isinstance(center, list) and len(center) == 2, "camera.center_mm", "[x, y]", repr(center)
    )
    cx, cy = (check.number(c, "camera.center_mm") for c in center)
    return CameraSpec(int(width), int(height), scale, (cx, cy))


def _parse_vessels(raw: list, check: _Checker) -> dict[str, Vessel]:
    vessels: dict[str, Vessel] = {}
    for i, item in enumerate(raw):
        where = f"vessels[{i}]"
        check.expect(isinstance(item, dict), where, "an object", repr(item)[:40])
        vid = item.get("id")
        check.expect(isinstance(vid, str) and vid != "", f"{where}.id", "a string", repr(vid))
        where = f"vessels[{i}] ({vid!r})"
        check.expect(vid not in vessels, f"{where}.id", "a unique id", f"a duplicate of {vid!r}")
        parent = item.get("parent")
        check.expect(
            parent is None or isinstance(parent, str), f"{where}.parent", "null or an id", parent
        )
        points = _parse_points(item.get("centerline"), f"{where}.centerline", check)
        radii = _parse_radii(item.get("radius"), len(points), f"{where}.radius", check)
        vessels[vid] = _build_vessel(vid, parent, points, radii)
    return vessels


def _parse_points(raw: object, where: str, check: _Checker) -> np.ndarray:
    check.expect(isinstance(raw, list), where, "a list of [x, y, z] points", repr(raw)[:40])
    check.expect(len(raw) >= 2, where, "at least 2 points", f"{len(raw)}")
    for j, p in enumerate(raw):
        check.expect(isinstance(p, list) and len(p) == 3, f"{where}[{j}]", "[x, y, z]", repr(p))
        for c in p:
            check.number(c, f"{where}[{j}]")
    points = np.array(raw, dtype=float)
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    check.expect(bool(np.all(steps > 1e-6)), where, "distinct consecutive points", "a repeat")
    return points


def _parse_radii(raw: object, n: int, where: str, check: _Checker) -> np.ndarray:
    if isinstance(raw, list):
        check.expect(len(raw) == n, where, f"one radius per point ({n})", f"{len(raw)}")
        return np.array([check.number(r, where, positive=True) for r in raw])
    return np.full(n, check.number(raw, where, positive=True))


def _build_vessel(vid: str, parent: str | None, points: np.ndarray, radii: np.ndarray) -> Vessel:
    chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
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
            check.fail(f"vessel {vid!r}.parent", "the id of another vessel", repr(v.parent))
    roots = [vid for vid, v in vessels.items() if v.parent is None]
    for vid in vessels:  # cycles: walking up must reach a root within len(vessels) steps
        seen, cur = [vid], vessels[vid].parent
        while cur is not None:
            if cur in seen:
                check.fail(
                    f"vessel {vid!r}.parent", "a tree (no cycles)", " -> ".join([*seen, cur])
                )
            seen.append(cur)
            cur = vessels[cur].parent
    check.expect(len(roots) == 1, "vessels", "exactly one root (parent: null)", f"{roots}")
    check.expect(isinstance(entry, dict), "entry", '{"vessel": ID}', repr(entry))
    entry_vessel = entry.get("vessel")
    check.expect(entry_vessel in vessels, "entry.vessel", "a vessel id", repr(entry_vessel))
    check.expect(
        entry_vessel == roots[0], "entry.vessel", f"the root vessel {roots[0]!r}", entry_vessel
    )
    return roots[0]


def _polyline_closest(points: np.ndarray, q: np.ndarray) -> tuple[float, float, float]:
    """(distance mm, arc mm along the polyline, segment fraction) of the closest point to q."""
    best = (math.inf, 0.0, 0.0)
    arc0 = 0.0
    for a, b in itertools.pairwise(points):
        ab = b - a
        seg = float(np.linalg.norm(ab))
        t = float(np.clip(np.dot(q - a, ab) / (seg * seg), 0.0, 1.0))
        d = float(np.linalg.norm(a + t * ab - q))
        if d < best[0]:
            best = (d, arc0 + t * seg, t)
        arc0 += seg
    return best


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
    check.expect(isinstance(raw, dict), "target", "an object", repr(raw))
    vid = raw.get("vessel")
    check.expect(vid in vessels, "target.vessel", "a vessel id", repr(vid))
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
