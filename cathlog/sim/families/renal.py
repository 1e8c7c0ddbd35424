"""The ``renal`` family: femoral access, up the iliac and the aorta, into one renal artery.

Built with the access on the image's right (x > 0, the built-in ``renal``'s side) and mirrored
for a left access. Vessel ids name the image side ``_r`` (x > 0) / ``_l`` as the built-in does.
Wrong turns: the contralateral iliac at the aortic bifurcation, the other renal artery, the
superior mesenteric artery (towards the camera) and, in a quarter of them, an accessory renal
artery a few mm from the target's ostium.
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
    unit,
)
from cathlog.sim.families.ranges import MIN_RADIUS_MM, RenalRanges

Z = np.array([0.0, 0.0, 1.0])


def _in_frame(limit_x: float = 50.0, low_y: float = -40.0, high_y: float = 39.0):
    return lambda p: not (abs(p[0]) <= limit_x and low_y <= p[1] <= high_y)


def _branch_direction(axis: np.ndarray, side: float, takeoff_deg: float, tilt_deg: float):
    """A branch leaving an (in-plane) ``axis`` by ``takeoff_deg`` towards image side ``side``
    (+1: +x), tilted ``tilt_deg`` out of the image plane towards the camera."""
    lateral = unit(np.cross(Z, axis)) * -side  # in-plane, perpendicular to the axis
    if float(lateral[0]) * side < 0:
        lateral = -lateral
    t = math.radians(tilt_deg)
    across = math.cos(t) * lateral + math.sin(t) * Z
    a = math.radians(takeoff_deg)
    return unit(math.cos(a) * axis + math.sin(a) * across)


def draw(rng: np.random.Generator, ranges: RenalRanges | None = None) -> PhantomSpec:
    r = ranges or RenalRanges()

    def u(span):
        return float(rng.uniform(*span))

    big_r = u(r.aorta_radius)
    tilt = u(r.aorta_tilt_deg)
    wiggle = Wiggle(u(r.aorta_wiggle_deg), u(r.aorta_wavelength_mm), u((0.0, 2 * math.pi)))
    bif = np.array([u(r.bifurcation_x), u(r.bifurcation_y), 0.0])
    aorta = centerline(bif, direction(90 + tilt), 120.0, wiggle=wiggle, stop=_in_frame(48.0))
    # the access iliac is built from the bifurcation down to the entry, then reversed
    alpha, alpha_c = u(r.iliac_angle_deg), u(r.iliac_angle_deg)
    bend = float(rng.uniform(-8.0, 8.0))
    down = centerline(
        bif,
        direction(-90 + alpha),
        80.0,
        d1=direction(-90 + alpha + bend),
        turn_from_mm=5.0,
        turn_over_mm=20.0,
        stop=_in_frame(44.0, -40.0),
    )
    iliac_access = down[::-1].copy()
    iliac_contra = centerline(
        bif,
        direction(-90 - alpha_c),
        60.0,
        d1=direction(-90 - alpha_c - float(rng.uniform(-8.0, 8.0))),
        turn_from_mm=5.0,
        turn_over_mm=20.0,
        stop=_in_frame(52.0, -40.5),
    )
    r_il, r_ilc = big_r * u(r.iliac_ratio), big_r * u(r.iliac_ratio)

    # the renal arteries: the target on one side, the other renal on the other
    target_side = -1.0 if rng.random() < r.contralateral_probability else 1.0
    s_target = u(r.renal_arc_mm)
    same_level = bool(rng.random() < r.same_level_probability)
    offset = u(r.renal_level_offset_mm) * (1 if rng.random() < 0.5 else -1)
    s_other = s_target + (0.0 if same_level else offset)
    renals = []
    for side, s in ((target_side, s_target), (-target_side, s_other)):
        tilt_span = r.renal_tilt_right_deg if side > 0 else r.renal_tilt_left_deg
        renals.append(
            {
                "side": side,
                "arc": s,
                "takeoff": u(r.renal_takeoff_deg),
                "tilt": u(tilt_span),
                "course": u(r.renal_course_deg),
                "radius": max(MIN_RADIUS_MM, big_r * u(r.renal_ratio)),
                "length": u(r.renal_length_mm),
            }
        )
    accessory = None
    if rng.random() < r.accessory_probability:
        t = renals[0]
        gap = u(r.accessory_gap_mm)
        # on the side away from the other renal's ostium, so the two stay apart
        gap *= -1.0 if s_other > s_target or (s_other == s_target and rng.random() < 0.5) else 1.0
        accessory = {
            "side": target_side,
            "arc": s_target + gap,
            # below the target it leaves more caudally, above it more cranially: they diverge
            "takeoff": float(np.clip(t["takeoff"] - np.sign(gap) * u((10.0, 25.0)), 30.0, 110.0)),
            "tilt": t["tilt"] + float(rng.uniform(-15, 15)),
            "course": t["course"] + float(rng.uniform(-10, 10)),
            "radius": max(2.0, t["radius"] * u(r.accessory_ratio)),
            "length": u(r.renal_length_mm) * 0.8,
        }
    top = max(s_target, s_other, accessory["arc"] if accessory else 0.0)
    s_sma = min(top + u(r.sma_gap_mm), len(aorta) * 0.25 - 5.0)
    sma = {
        "arc": s_sma,
        "angle": u(r.sma_angle_deg),
        "azimuth": u(r.sma_azimuth_deg),
        "radius": max(MIN_RADIUS_MM, big_r * u(r.sma_ratio)),
        "length": u(r.sma_length_mm),
    }

    def renal_vessel(name: str, b: dict) -> VesselSpec:
        origin, axis = at_arc(aorta, b["arc"])
        d0 = _branch_direction(axis, b["side"], b["takeoff"], b["tilt"])
        course = max(b["takeoff"], b["course"])
        d1 = _branch_direction(axis, b["side"], course, b["tilt"] * 0.5)
        dense = centerline(
            origin,
            d0,
            b["length"],
            d1=d1,
            turn_from_mm=big_r,
            turn_over_mm=15.0,
            stop=_in_frame(52.0, -40.5, 40.5),
        )
        return VesselSpec(name, "aorta", dense, (b["radius"], 0.85 * b["radius"]), "")

    side_name = {1.0: "r", -1.0: "l"}
    vessels = [
        VesselSpec("iliac_r", None, iliac_access, r_il, "route"),
        VesselSpec("aorta", "iliac_r", aorta, big_r, "route"),
        VesselSpec("iliac_l", "iliac_r", iliac_contra, r_ilc, "decoy"),
    ]
    target_id = f"renal_{side_name[target_side]}"
    vessels.append(renal_vessel(target_id, renals[0]))
    vessels.append(renal_vessel(f"renal_{side_name[-target_side]}", renals[1]))
    if accessory is not None:
        vessels.append(renal_vessel(f"renal_{side_name[target_side]}_accessory", accessory))
    o, axis = at_arc(aorta, sma["arc"])
    sma_dir = _sma_direction(axis, sma["angle"], sma["azimuth"])
    vessels.append(
        VesselSpec(
            "sma",
            "aorta",
            centerline(o, sma_dir, sma["length"], stop=_in_frame(52.0, -40.5, 40.5)),
            sma["radius"],
        )
    )
    target_vessel = vessels[3]
    arc = min(u(r.target_arc_mm), target_vessel.length - 6.0)
    left_access = bool(rng.random() < r.left_access_probability)
    takeoff = angle_deg(at_arc(aorta, s_target)[1], target_vessel.tangent(0.0))
    params = {
        "access": "left" if left_access else "right",
        "target_side": "contralateral" if target_side < 0 else "ipsilateral",
        "aorta_radius_mm": big_r,
        "aorta_tilt_deg": tilt,
        "aorta_wiggle_deg": wiggle.amplitude_deg,
        "iliac_angles_deg": [alpha, alpha_c],
        "renals": [{k: v for k, v in b.items() if k != "side"} for b in [*renals, accessory] if b],
        "sma": sma,
        "target_takeoff_deg": takeoff,
        "target_tilt_deg": renals[0]["tilt"],
        "accessory": accessory is not None,
        "target_arc_mm": arc,
    }
    spec = PhantomSpec(
        name="renal",
        description=(
            f"Generated renal anatomy: femoral access from the {params['access']}, up the iliac "
            f"and the aorta into the {params['target_side']} renal artery (take-off "
            f"{takeoff:.0f} deg, tilted {renals[0]['tilt']:.0f} deg towards the camera). Wrong "
            "turns: the contralateral iliac, the other renal artery, the superior mesenteric "
            "artery" + (" and an accessory renal artery near the target." if accessory else ".")
        ),
        vessels=vessels,
        target=(target_id, arc, r.target_tolerance_mm),
        generator={"params": params},
    )
    return spec.mirrored(swap_sides=True) if left_access else spec


def _sma_direction(axis: np.ndarray, angle: float, azimuth: float) -> np.ndarray:
    lateral = unit(np.cross(Z, axis))
    az = math.radians(azimuth)
    across = math.cos(az) * Z + math.sin(az) * lateral
    a = math.radians(angle)
    return unit(math.cos(a) * axis + math.sin(a) * across)
