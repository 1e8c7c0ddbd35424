"""The ``arch`` family: up the descending aorta, over the arch, into a supra-aortic branch.

As the built-in ``arch``: the descending aorta enters at the bottom right, the ascending aorta
comes down on the left; the catheter meets the left subclavian first, then the left common
carotid, then the brachiocephalic trunk. The arch type (I/II/III) sets how far below the
arch's top the brachiocephalic trunk leaves; a bovine variant takes the left common carotid
off the trunk. Mirrored (the descending aorta on the left) for a left access.
"""

from __future__ import annotations

import math

import numpy as np

from cathlog.sim.families.geometry import (
    FINE_STEP_MM,
    PhantomSpec,
    VesselSpec,
    Wiggle,
    angle_deg,
    at_arc,
    centerline,
    dense_length,
    direction,
)
from cathlog.sim.families.ranges import MIN_RADIUS_MM, ArchRanges

ARCH_TYPES = ("I", "II", "III")
# where the brachiocephalic origin lies below the arch's top, in left-carotid diameters
TYPE_DEPTH = {"I": (0.2, 1.0), "II": (1.0, 2.0), "III": (2.0, 2.8)}
LCCA_TO_ARCH = 0.24  # left common carotid / arch diameter in CTA


def _arch_line(xd: float, a: float, top: float, h: float, wiggle: Wiggle) -> np.ndarray:
    """(N, 3) dense centerline in the image plane: the descending limb up from the bottom at
    x = ``xd``, a half ellipse (half-width ``a``, height ``h``, apex at y = ``top``), the
    ascending limb down on the other side."""
    y0 = top - h
    limb = centerline(np.array([xd, -40.0, 0.0]), direction(90.0), y0 + 40.0, wiggle=wiggle)
    start = limb[-1]
    cx = start[0] - a
    # the ellipse, sampled by arc length from its descending end
    phi = np.linspace(0.0, math.pi, 4000)
    ell = np.stack([cx + a * np.cos(phi), start[1] + h * np.sin(phi), np.zeros_like(phi)], 1)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ell, axis=0), axis=1))])
    s = np.arange(FINE_STEP_MM, arc[-1], FINE_STEP_MM)
    ell = np.stack([np.interp(s, arc, ell[:, k]) for k in range(3)], 1)
    down_len = max(10.0, ell[-1][1] - (-26.0))
    ascending = centerline(ell[-1], direction(-90.0), down_len)[1:]
    return np.vstack([limb, ell, ascending])


def _tilted(dense: np.ndarray, cx: float, tilt_deg: float) -> np.ndarray:
    """The arch's plane turned about the vertical through x = ``cx`` (foreshortened in x)."""
    t = math.radians(tilt_deg)
    out = dense.copy()
    dx = dense[:, 0] - cx
    out[:, 0] = cx + dx * math.cos(t)
    out[:, 2] = dx * math.sin(t)
    return out


def _arc_of_y(dense: np.ndarray, y: float, after_mm: float) -> float:
    """Arc (mm) of the first point past ``after_mm`` whose y falls to ``y`` (the ascending
    side of the arch, travelling from the descending limb)."""
    i0 = int(after_mm / FINE_STEP_MM)
    below = np.nonzero(dense[i0:, 1] <= y)[0]
    i = i0 + (int(below[0]) if len(below) else len(dense) - 1 - i0)
    return i * FINE_STEP_MM


def _stop(p) -> bool:
    return not (abs(p[0]) <= 52.0 and -40.5 <= p[1] <= 40.5)


def draw(rng: np.random.Generator, ranges: ArchRanges | None = None) -> PhantomSpec:
    r = ranges or ArchRanges()

    def u(span):
        return float(rng.uniform(*span))

    big_r = u(r.aorta_radius)
    xd, a, top = u(r.descending_x), u(r.arch_half_width_mm), u(r.arch_top_y)
    h = u(r.arch_height_mm)
    wiggle = Wiggle(u(r.descending_wiggle_deg), 50.0, u((0.0, 2 * math.pi)))
    flat = _arch_line(xd, a, top, h, wiggle)
    apex_arc = float(np.argmax(flat[:, 1])) * FINE_STEP_MM
    tilt = u(r.plane_tilt_deg)
    arch_type = ARCH_TYPES[int(rng.choice(3, p=r.type_probabilities))]
    r_bct = max(MIN_RADIUS_MM, big_r * u(r.bct_ratio))
    r_lcca = max(MIN_RADIUS_MM, big_r * u(r.lcca_ratio))
    r_lsa = max(MIN_RADIUS_MM, big_r * u(r.lsa_ratio))
    # in diameters of a left common carotid of the literature's size (0.24 of the arch's
    # diameter: 8.3 vs 34.6 mm in 217 CTAs), not of the enlarged branch the catheter needs
    depth = u(TYPE_DEPTH[arch_type]) * 2 * LCCA_TO_ARCH * big_r
    apex_y = float(flat[:, 1].max())
    s_bct = _arc_of_y(flat, apex_y - min(depth, 0.9 * h), apex_arc)
    gap1, gap2 = u(r.origin_gap_mm), u(r.origin_gap_mm)
    bovine = bool(rng.random() < r.bovine_probability)
    s_lcca = s_bct - gap1
    s_lsa = (s_bct if bovine else s_lcca) - gap2
    cx = xd - a
    aorta = _tilted(flat, cx, tilt)
    lean = {name: abs(u(r.branch_lean_deg)) for name in ("bct", "lcca", "lsa")}
    lean["lcca"] = u(r.branch_lean_deg) / 2
    btilt = {name: u(r.branch_tilt_deg) for name in ("bct", "lcca", "lsa")}
    lengths = {name: u(r.branch_length_mm) for name in ("bct", "lcca", "lsa")}

    def branch(name: str, parent: str, origin, dir0) -> VesselSpec:
        radius = {"bct": r_bct, "lcca": r_lcca, "lsa": r_lsa}[name]
        dense = centerline(origin, dir0, lengths[name], stop=_stop)
        vid = {"bct": "brachiocephalic", "lcca": "carotid_l", "lsa": "subclavian_l"}[name]
        return VesselSpec(vid, parent, dense, (radius, 0.9 * radius))

    vessels = [VesselSpec("aorta", None, aorta, big_r, "route")]
    o_lsa, _ = at_arc(aorta, s_lsa)
    vessels.append(branch("lsa", "aorta", o_lsa, direction(90 - lean["lsa"], btilt["lsa"])))
    o_bct, _ = at_arc(aorta, s_bct)
    bct = branch("bct", "aorta", o_bct, direction(90 + lean["bct"], btilt["bct"]))
    if bovine:
        s_on_bct = min(float(rng.uniform(4.0, 7.0)), bct.length - 8.0)
        o_lcca, _ = at_arc(bct.dense, s_on_bct)
        lcca = branch("lcca", "brachiocephalic", o_lcca, direction(90 - 15 - abs(lean["lcca"])))
    else:
        o_lcca, _ = at_arc(aorta, s_lcca)
        lcca = branch("lcca", "aorta", o_lcca, direction(90 + lean["lcca"], btilt["lcca"]))
    vessels += [lcca, bct] if not bovine else [bct, lcca]

    def takeoff(v: VesselSpec) -> float:
        parent = aorta if v.parent == "aorta" else bct.dense
        s = _closest_arc(parent, v.dense[0])
        return angle_deg(at_arc(parent, s)[1], v.tangent(0.0))

    takeoffs = {v.id: takeoff(v) for v in vessels[1:]}
    order = ("carotid_l", "brachiocephalic", "subclavian_l")
    wanted = order[int(rng.choice(3, p=r.target_probabilities))]
    eligible = [vid for vid in (wanted, *order) if takeoffs[vid] <= r.max_target_takeoff_deg]
    target_id = eligible[0] if eligible else wanted  # none reachable: the checks reject it
    target = next(v for v in vessels if v.id == target_id)
    arc = min(u(r.target_arc_mm), target.length - 5.0)
    left_access = bool(rng.random() < r.left_access_probability)
    params = {
        "access": "left" if left_access else "right",
        "arch_type": arch_type,
        "bovine": bovine,
        "aorta_radius_mm": big_r,
        "arch_half_width_mm": a,
        "arch_height_mm": h,
        "arch_top_y_mm": top,
        "plane_tilt_deg": tilt,
        "bct_depth_mm": depth,
        "origin_gaps_mm": [gap1, gap2],
        "radii_mm": {"bct": r_bct, "lcca": r_lcca, "lsa": r_lsa},
        "branch_lean_deg": lean,
        "branch_tilt_deg": btilt,
        "takeoff_deg": takeoffs,
        "target": target_id,
        "target_arc_mm": arc,
        "arch_length_mm": dense_length(aorta),
    }
    spec = PhantomSpec(
        name="arch",
        description=(
            f"Generated type {arch_type} aortic arch{' (bovine)' if bovine else ''}, access from "
            f"the {params['access']}: up the descending aorta and over the arch into the "
            f"{target_id} (take-off {takeoffs[target_id]:.0f} deg); the other supra-aortic "
            "branches are the wrong turns."
        ),
        vessels=vessels,
        target=(target_id, arc, r.target_tolerance_mm),
        generator={"params": params},
    )
    return spec.mirrored() if left_access else spec


def _closest_arc(dense: np.ndarray, p: np.ndarray) -> float:
    return float(np.argmin(np.linalg.norm(dense - p, axis=1))) * FINE_STEP_MM
