"""Building blocks of generated phantoms: smooth 3D centerlines, vessels, the phantom document.

Everything is in millimetres in the phantom frame (x right, y up, z towards the camera) and
pure: numbers in, numbers out, no randomness (the family modules draw the parameters).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

# Written coordinates are rounded to this many decimals (0.01 mm): well below a pixel
# (0.116 mm), and it makes the file the same bytes wherever it is generated.
DECIMALS = 2
FINE_STEP_MM = 0.25  # integration step of a centerline
POINT_STEP_MM = 4.0  # spacing of the points written to the file (the loader splines them)


def unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    n = float(np.linalg.norm(v))
    assert n > 1e-12, "a direction of zero length"
    return v / n


def direction(angle_deg: float, elevation_deg: float = 0.0) -> np.ndarray:
    """A unit vector at ``angle_deg`` in the image plane (0 = +x, 90 = +y, counter-clockwise)
    tilted ``elevation_deg`` out of it towards the camera (+z)."""
    a, e = math.radians(angle_deg), math.radians(elevation_deg)
    return np.array([math.cos(a) * math.cos(e), math.sin(a) * math.cos(e), math.sin(e)])


def rotate(v: np.ndarray, axis: np.ndarray, angle_rad: float) -> np.ndarray:
    """``v`` rotated by ``angle_rad`` about the unit ``axis`` (Rodrigues)."""
    k = unit(axis)
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return v * c + np.cross(k, v) * s + k * float(k @ v) * (1 - c)


def slerp(a: np.ndarray, b: np.ndarray, t: float) -> np.ndarray:
    """The unit vector a fraction ``t`` of the way from unit ``a`` to unit ``b``."""
    dot = max(-1.0, min(1.0, float(a @ b)))
    omega = math.acos(dot)
    if omega < 1e-9:
        return a.copy()
    return unit((math.sin((1 - t) * omega) * a + math.sin(t * omega) * b) / math.sin(omega))


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (deg) between two directions."""
    return math.degrees(math.acos(max(-1.0, min(1.0, float(unit(a) @ unit(b))))))


@dataclass(frozen=True)
class Wiggle:
    """Tortuosity: the heading swings ``amplitude_deg`` either way, sinusoidally, with period
    ``wavelength_mm`` of arc, about ``axis`` (default: the image normal)."""

    amplitude_deg: float = 0.0
    wavelength_mm: float = 40.0
    phase_rad: float = 0.0
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)


def centerline(
    start: np.ndarray,
    d0: np.ndarray,
    length_mm: float,
    *,
    d1: np.ndarray | None = None,
    turn_from_mm: float = 0.0,
    turn_over_mm: float = 1.0,
    wiggle: Wiggle | None = None,
    stop=None,
) -> np.ndarray:
    """(N, 3) dense points (every ``FINE_STEP_MM``) of a smooth path from ``start``.

    The heading starts along ``d0`` and turns to ``d1`` (smoothstep) between arc
    ``turn_from_mm`` and ``turn_from_mm + turn_over_mm``; a :class:`Wiggle` swings it on top.
    ``stop(point) -> bool`` ends the path early (e.g. at the image border).
    """
    d0 = unit(d0)
    d1 = d0 if d1 is None else unit(d1)
    pts = [np.asarray(start, float)]
    n = max(1, round(length_mm / FINE_STEP_MM))
    for i in range(n):
        s = (i + 0.5) * FINE_STEP_MM
        t = min(1.0, max(0.0, (s - turn_from_mm) / max(turn_over_mm, 1e-9)))
        heading = slerp(d0, d1, t * t * (3 - 2 * t))
        if wiggle is not None and wiggle.amplitude_deg:
            swing = math.radians(wiggle.amplitude_deg) * math.sin(
                2 * math.pi * s / wiggle.wavelength_mm + wiggle.phase_rad
            )
            heading = rotate(heading, np.array(wiggle.axis), swing)
        nxt = pts[-1] + FINE_STEP_MM * heading
        if stop is not None and stop(nxt):
            break
        pts.append(nxt)
    return np.array(pts)


def at_arc(dense: np.ndarray, arc_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """(point, unit tangent) of a dense centerline at ``arc_mm`` (clamped)."""
    i = round(arc_mm / FINE_STEP_MM)
    i = min(max(i, 0), len(dense) - 1)
    j0, j1 = max(0, i - 2), min(len(dense) - 1, i + 2)
    return dense[i].copy(), unit(dense[j1] - dense[j0])


def dense_length(dense: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(dense, axis=0), axis=1)))


def sample(dense: np.ndarray, step_mm: float = POINT_STEP_MM) -> np.ndarray:
    """The points written to the file: every ``step_mm`` of arc, the last point kept."""
    k = max(1, round(step_mm / FINE_STEP_MM))
    idx = list(range(0, len(dense), k))
    if idx[-1] != len(dense) - 1:
        if len(dense) - 1 - idx[-1] < k // 2 and len(idx) > 2:
            idx[-1] = len(dense) - 1  # a tiny last step would make a kink in the spline
        else:
            idx.append(len(dense) - 1)
    return dense[idx]


@dataclass
class VesselSpec:
    """One vessel of a generated phantom, before it is written."""

    id: str
    parent: str | None
    dense: np.ndarray  # (N, 3) mm, every FINE_STEP_MM
    radius: float | tuple[float, float]  # mm: constant, or (start, end) tapering linearly
    role: str = ""  # "route", "decoy", ... (documentation only)

    @property
    def length(self) -> float:
        return dense_length(self.dense)

    def point(self, arc_mm: float) -> np.ndarray:
        return at_arc(self.dense, arc_mm)[0]

    def tangent(self, arc_mm: float) -> np.ndarray:
        return at_arc(self.dense, arc_mm)[1]

    def radius_at(self, arc_mm: float) -> float:
        if isinstance(self.radius, tuple):
            t = min(1.0, max(0.0, arc_mm / max(self.length, 1e-9)))
            return self.radius[0] + t * (self.radius[1] - self.radius[0])
        return float(self.radius)


@dataclass
class PhantomSpec:
    """A generated phantom: vessels (the root first), target, description, parameters."""

    name: str
    description: str
    vessels: list[VesselSpec]
    target: tuple[str, float, float]  # vessel, arc mm, tolerance mm
    generator: dict = field(default_factory=dict)

    def mirrored(self, swap_sides: bool = False) -> PhantomSpec:
        """The same anatomy mirrored left-right in the image (x -> -x); ``swap_sides`` also
        swaps the ``_l`` / ``_r`` parts of the vessel ids, which name image sides."""
        flip = np.array([-1.0, 1.0, 1.0])
        name = _swap_side if swap_sides else (lambda vid: vid)
        vessels = [
            VesselSpec(name(v.id), name(v.parent), v.dense * flip, v.radius, v.role)
            for v in self.vessels
        ]
        target = (name(self.target[0]), self.target[1], self.target[2])
        return PhantomSpec(self.name, self.description, vessels, target, self.generator)


def _swap_side(vid: str | None) -> str | None:
    """``renal_l`` -> ``renal_r``, ``branch_l_r`` -> ``branch_r_l``: every ``_l``/``_r`` part."""
    if vid is None:
        return None
    parts = vid.split("_")
    return "_".join({"l": "r", "r": "l"}.get(p, p) for p in parts)


def _r(x: float) -> float:
    v = round(float(x), DECIMALS)
    return 0.0 if v == 0 else v  # no "-0.0" in the file


def _rounded(value):
    """Plain JSON values with every float rounded to ``DECIMALS``."""
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_rounded(v) for v in value]
    if isinstance(value, bool | str) or value is None:
        return value
    if isinstance(value, int | np.integer):
        return int(value)
    return _r(value)


def vessel_document(v: VesselSpec) -> dict:
    pts = sample(v.dense)
    # the child's first point is exactly the point of the parent it leaves from
    doc = {
        "id": v.id,
        "parent": v.parent,
        "centerline": [[_r(c) for c in p] for p in pts],
    }
    if isinstance(v.radius, tuple):
        arcs = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        doc["radius"] = [_r(v.radius_at(a * v.length / max(arcs[-1], 1e-9))) for a in arcs]
    else:
        doc["radius"] = _r(v.radius)
    return doc


def phantom_text(spec: PhantomSpec, camera: dict) -> str:
    """The ``cathlog.phantom/1`` JSON text: one vessel per line, floats at 0.01 mm, keys in a
    fixed order, so the same spec is always the same bytes."""
    root = spec.vessels[0]
    head = {
        "format": "cathlog.phantom/1",
        "name": spec.name,
        "description": spec.description,
        "units": "mm",
        "camera": camera,
        "generator": _rounded(spec.generator),
    }
    tail = {
        "entry": {"vessel": root.id},
        "target": {
            "vessel": spec.target[0],
            "arc_mm": _r(spec.target[1]),
            "tolerance_mm": _r(spec.target[2]),
        },
    }
    lines = ["{"]
    for k, v in head.items():
        lines.append(f"  {json.dumps(k)}: {json.dumps(v, sort_keys=False)},")
    lines.append('  "vessels": [')
    docs = [json.dumps(vessel_document(v), separators=(", ", ": ")) for v in spec.vessels]
    lines.append(",\n".join(f"    {d}" for d in docs))
    lines.append("  ],")
    items = list(tail.items())
    for i, (k, v) in enumerate(items):
        comma = "," if i < len(items) - 1 else ""
        lines.append(f"  {json.dumps(k)}: {json.dumps(v)}{comma}")
    lines.append("}")
    return "\n".join(lines) + "\n"
