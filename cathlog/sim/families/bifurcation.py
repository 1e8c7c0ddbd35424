"""The ``bifurcation`` family: a tortuous trunk and one or two Y bifurcations in a row.

After the built-in ``tortuous``: the trunk enters at the image's left edge (the right edge,
mirrored, for a right access) and ends in a Y; on the way to the target a second Y may follow
in the target's daughter, and a side branch may leave just before the target's junction (the
nearby decoy). Daughter radii follow Murray's law; each daughter leans out of the image plane.
Daughters are named by the side they turn to, seen along the way in: ``branch_l`` (counter-
clockwise in the image), ``branch_r``; a second Y in ``branch_l`` makes ``branch_l_l`` and
``branch_l_r``.
"""

from __future__ import annotations

import math

import numpy as np

from cathlog.sim.families.geometry import (
    PhantomSpec,
    VesselSpec,
    Wiggle,
    angle_deg,
    at_arc,
    centerline,
    direction,
    rotate,
    unit,
)
from cathlog.sim.families.ranges import MIN_RADIUS_MM, BifurcationRanges

Z = np.array([0.0, 0.0, 1.0])


def _stop(p) -> bool:
    return not (-52.0 <= p[0] <= 52.0 and -40.0 <= p[1] <= 40.0)


def _murray(r0: float, ratio: float) -> tuple[float, float]:
    """Daughter radii (larger, smaller) with r0^3 = r1^3 + r2^3 and r_small / r_large = ratio."""
    large = r0 / (1.0 + ratio**3) ** (1.0 / 3.0)
    return large, ratio * large


def _daughter(axis: np.ndarray, turn_deg: float, tilt_deg: float) -> np.ndarray:
    """``axis`` turned ``turn_deg`` in the image plane (+: counter-clockwise), then tilted
    ``tilt_deg`` out of it towards the camera about the in-plane perpendicular."""
    flat = unit(np.array([axis[0], axis[1], 0.0]))
    d = rotate(flat, Z, math.radians(turn_deg))
    side = unit(np.cross(Z, d))
    return unit(rotate(d, side, -math.radians(tilt_deg)))


def draw(rng: np.random.Generator, ranges: BifurcationRanges | None = None) -> PhantomSpec:
    r = ranges or BifurcationRanges()

    def u(span):
        return float(rng.uniform(*span))

    r0 = u(r.trunk_radius)
    start = np.array([-45.0, float(rng.uniform(-18.0, 18.0)), 0.0])
    heading = u(r.trunk_heading_deg) - 0.6 * start[1]  # aim towards the middle of the image
    wiggle = Wiggle(u(r.trunk_wiggle_deg), u(r.trunk_wavelength_mm), u((0.0, 2 * math.pi)))
    trunk = centerline(start, direction(heading), u(r.trunk_length_mm), wiggle=wiggle, stop=_stop)
    vessels = [VesselSpec("trunk", None, trunk, r0, "route")]
    params: dict = {"trunk_radius_mm": r0, "trunk_wiggle_deg": wiggle.amplitude_deg, "splits": []}

    parent, parent_id, parent_r = trunk, "trunk", r0
    target_id = ""
    splits = 2 if rng.random() < r.second_probability else 1
    host_id = "trunk"  # the vessel whose end is the target's junction
    for k in range(splits):
        host_id = parent_id
        axis = at_arc(parent, 1e9)[1]
        total, share = u(r.bifurcation_angle_deg), u(r.asymmetry)
        target_left = bool(rng.random() < 0.5)
        big, small = _murray(parent_r, u(r.radius_ratio))
        r_target, r_other = (big, small) if rng.random() < 0.5 else (small, big)
        r_target, r_other = max(MIN_RADIUS_MM, r_target), max(MIN_RADIUS_MM, r_other)
        sign = 1.0 if target_left else -1.0
        turns = {"target": sign * share * total, "other": -sign * (1 - share) * total}
        tilts = {"target": u(r.daughter_tilt_deg), "other": u(r.daughter_tilt_deg)}
        last = k == splits - 1
        lengths = {
            "target": u(r.daughter_length_mm) if last else u(r.second_after_mm),
            "other": u(r.daughter_length_mm),
        }
        origin = parent[-1]
        made = {}
        for role in ("target", "other"):
            d0 = _daughter(axis, turns[role], tilts[role])
            # the daughters turn back half way towards the parent's heading, as real ones do
            d1 = _daughter(axis, turns[role] / 2, tilts[role] / 2)
            made[role] = centerline(
                origin, d0, lengths[role], d1=d1, turn_from_mm=6.0, turn_over_mm=14.0, stop=_stop
            )
        left = "target" if target_left else "other"
        names = {
            left: f"{'branch' if k == 0 else parent_id}_l",
            ("other" if left == "target" else "target"): f"{'branch' if k == 0 else parent_id}_r",
        }
        radius = {"target": r_target, "other": r_other}
        for role in ("target", "other"):
            vessels.append(VesselSpec(names[role], parent_id, made[role], radius[role]))
        params["splits"].append(
            {
                "angle_deg": total,
                "share": share,
                "radii_mm": [r_target, r_other],
                "tilts_deg": [tilts["target"], tilts["other"]],
                "target_turn_deg": turns["target"],
            }
        )
        parent, parent_id, parent_r = made["target"], names["target"], r_target
        target_id = names["target"]

    # the decoy: a side branch just before the target's junction
    decoy = None
    if rng.random() < r.decoy_probability:
        host = next(v for v in vessels if v.id == host_id)
        s = max(4.0, host.length - u(r.decoy_before_mm))
        o, t = at_arc(host.dense, s)
        takeoff = u(r.decoy_takeoff_deg) * (1 if rng.random() < 0.5 else -1)
        d0 = _daughter(t, takeoff, float(rng.uniform(-20, 20)))
        rd = max(2.2, (host.radius_at(s)) * u(r.decoy_ratio))
        dense = centerline(o, d0, float(rng.uniform(12.0, 20.0)), stop=_stop)
        vessels.append(VesselSpec(f"{host.id}_side", host.id, dense, rd, "decoy"))
        decoy = {"on": host.id, "arc_mm": s, "takeoff_deg": takeoff, "radius_mm": rd}
    target = next(v for v in vessels if v.id == target_id)
    arc = min(u(r.target_arc_mm), target.length - 5.0)
    right_access = bool(rng.random() < r.left_access_probability)
    params.update(
        {
            "access": "right" if right_access else "left",
            "bifurcations": splits,
            "decoy": decoy,
            "target": target_id,
            "target_arc_mm": arc,
            "target_turn_deg": angle_deg(at_arc(vessels[0].dense, 1e9)[1], target.tangent(0.0)),
        }
    )
    spec = PhantomSpec(
        name="bifurcation",
        description=(
            f"Generated bifurcation anatomy: a tortuous trunk entering from the "
            f"{'right' if right_access else 'left'}, {splits} Y bifurcation(s) on the way to "
            f"{target_id}" + (", a side branch just before its junction." if decoy else ".")
        ),
        vessels=vessels,
        target=(target_id, arc, r.target_tolerance_mm),
        generator={"params": params},
    )
    return spec.mirrored(swap_sides=True) if right_access else spec
