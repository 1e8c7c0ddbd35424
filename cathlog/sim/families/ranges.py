"""Parameter ranges and the frame every family draws in (mm, deg).

A range is ``(low, high)``, drawn uniformly. The sources of the figures, and where a range is
ours, are in the README's "Anatomy families" section and beside each field. The camera's
field of view (111.6 x 83.7 mm at the paper's 0.1163 mm/px) is smaller than the anatomy: the
built-in phantoms are scaled silicone models, and so are these (the aorta about 0.65 of an
adult's); ratios between vessels follow the literature, absolute sizes the built-in phantoms.
"""

from __future__ import annotations

from dataclasses import dataclass

Range = tuple[float, float]

# the paper's camera (the built-in phantoms' camera block)
CAMERA = {"width_px": 960, "height_px": 720, "mm_per_px": 0.1163, "center_mm": [0.0, 0.0]}
HALF_W_MM = 960 * 0.1163 / 2  # 55.8 mm
HALF_H_MM = 720 * 0.1163 / 2  # 41.9 mm
# the env ends an episode when the tip leaves x in [10, 900] px (the paper's bounds)
VIEW_X_MM = ((10 - 480) * 0.1163, (900 - 480) * 0.1163)  # (-54.7, 48.8)
# the catheter needs room: a 4 F shaft (1.33 mm) whose free bend stands 3.6 mm off the shaft
MIN_RADIUS_MM = 2.4


@dataclass(frozen=True)
class RenalRanges:
    """Femoral access -> iliac -> aorta -> one renal artery (after the built-in ``renal``)."""

    aorta_radius: Range = (5.5, 7.5)  # built-in 6.5; adult infrarenal diameter 17-19 mm median
    aorta_tilt_deg: Range = (-10.0, 10.0)  # the aorta's lean from the image vertical (ours)
    aorta_wiggle_deg: Range = (0.0, 8.0)  # tortuosity: heading swing either way (ours)
    aorta_wavelength_mm: Range = (40.0, 90.0)
    bifurcation_x: Range = (-5.0, 5.0)  # the aortic bifurcation in the image (ours)
    bifurcation_y: Range = (-14.0, -6.0)
    iliac_angle_deg: Range = (25.0, 55.0)  # each iliac's angle from the aortic axis (ours)
    iliac_ratio: Range = (0.6, 0.78)  # iliac / aortic radius (built-in 0.7)
    renal_arc_mm: Range = (18.0, 30.0)  # the target renal ostium, along the aorta (ours)
    # both ostia at the same level in 50 of 100 patients (Beregi 1999); else the other renal
    # leaves this far above or below (ours; at least the junction gap of the checks)
    same_level_probability: float = 0.5
    renal_level_offset_mm: Range = (4.0, 8.0)
    # take-off from the aortic axis (the catheter's way up): 40-90 deg, including the steep
    # 60-90 deg ones (Issue 15; renal arteries course laterally to caudally)
    renal_takeoff_deg: Range = (40.0, 90.0)
    # out of the image plane, towards the camera (anterior), at the ostium: Beregi 1999
    # (spiral CTA, 200 arteries): right -10..+55 deg (mean +24), left -55..+30 (mean -11)
    renal_tilt_right_deg: Range = (-10.0, 55.0)
    renal_tilt_left_deg: Range = (-55.0, 30.0)
    # renal / aortic diameter: 0.09-0.51 in Majos 2019 (254 CTAs); the catheter needs the
    # upper part (built-in 0.54), and the radius is at least MIN_RADIUS_MM
    renal_ratio: Range = (0.35, 0.55)
    renal_course_deg: Range = (60.0, 100.0)  # where the renal turns to, from the aortic axis
    renal_length_mm: Range = (30.0, 45.0)
    sma_gap_mm: Range = (6.0, 14.0)  # SMA ostium above the upper renal (SMA just above them)
    sma_angle_deg: Range = (40.0, 65.0)  # from the aorta (aortomesenteric angle 38-65 deg)
    sma_azimuth_deg: Range = (-20.0, 20.0)  # about the camera axis: mostly towards the camera
    sma_ratio: Range = (0.4, 0.5)
    sma_length_mm: Range = (14.0, 22.0)
    # an accessory renal artery near the target's ostium (20-25 % of kidneys)
    accessory_probability: float = 0.25
    accessory_gap_mm: Range = (4.0, 8.0)
    accessory_ratio: Range = (0.6, 0.8)  # of the target renal's radius
    target_arc_mm: Range = (14.0, 26.0)  # the target's depth in the renal artery
    target_tolerance_mm: float = 5.0  # the built-in renal's
    contralateral_probability: float = 0.5  # the target renal is on the far side of the access
    left_access_probability: float = 0.5  # femoral access from the left: the mirror image


@dataclass(frozen=True)
class ArchRanges:
    """Femoral access up the descending aorta, over the arch, into a supra-aortic branch."""

    aorta_radius: Range = (5.5, 7.0)  # built-in 6.0 (the arch is scaled, as the built-in)
    descending_x: Range = (30.0, 42.0)  # the descending aorta enters at the bottom here (ours)
    arch_half_width_mm: Range = (22.0, 30.0)  # half the distance between the limbs (ours)
    arch_top_y: Range = (6.0, 16.0)  # the arch's apex (ours)
    arch_height_mm: Range = (12.0, 20.0)  # apex above where the limbs start to curve (ours)
    plane_tilt_deg: Range = (-25.0, 25.0)  # the arch's plane turned about the vertical
    descending_wiggle_deg: Range = (0.0, 6.0)
    # arch type I/II/III: the brachiocephalic origin lies < 1, 1-2 or > 2 left-common-carotid
    # diameters below the arch's top (the classification's definition); type I is the most
    # common and II/III grow with age (Hosseinzadeh 2024); the shares are ours
    type_probabilities: tuple[float, float, float] = (0.5, 0.35, 0.15)
    # gaps between neighbouring origins along the arch's centerline (ours: the CTA figures
    # of 4.4 and 6.4 mm between the walls of BCT-LCCA and LCCA-LSA plus the two radii)
    origin_gap_mm: Range = (9.0, 15.0)
    # branch / arch radius: ~0.36 (BCT), 0.24 (LCCA), 0.30 (LSA) of the arch in CTA; the
    # catheter needs more (built-in 0.63 / 0.53 / 0.57), at least MIN_RADIUS_MM
    bct_ratio: Range = (0.55, 0.68)
    lcca_ratio: Range = (0.42, 0.55)
    lsa_ratio: Range = (0.48, 0.6)
    branch_lean_deg: Range = (-20.0, 20.0)  # a branch's lean from the image vertical (ours)
    branch_tilt_deg: Range = (-25.0, 25.0)  # and out of the image plane
    branch_length_mm: Range = (20.0, 30.0)
    bovine_probability: float = 0.1  # LCCA from the brachiocephalic trunk (7.8 % in 1001 CTAs)
    # which branch is the target: LCCA, BCT, LSA (ours)
    target_probabilities: tuple[float, float, float] = (0.5, 0.25, 0.25)
    max_target_takeoff_deg: float = 95.0  # beyond it the fixed 35-deg bend cannot be aimed
    target_arc_mm: Range = (10.0, 16.0)
    target_tolerance_mm: float = 4.0  # the built-in arch's
    left_access_probability: float = 0.5  # the mirror image (descending aorta on the left)


@dataclass(frozen=True)
class BifurcationRanges:
    """A tortuous trunk and one or two Y bifurcations in a row (after ``tortuous``)."""

    trunk_radius: Range = (3.6, 5.0)  # built-in tortuous 4.2
    trunk_length_mm: Range = (34.0, 55.0)
    trunk_heading_deg: Range = (-25.0, 25.0)  # from +x (the trunk enters at the left edge)
    trunk_wiggle_deg: Range = (0.0, 30.0)  # tortuosity: an S when large (ours)
    trunk_wavelength_mm: Range = (30.0, 60.0)
    # the angle between the two daughters (ours; arterial bifurcations span ~40-120 deg)
    bifurcation_angle_deg: Range = (50.0, 110.0)
    asymmetry: Range = (0.25, 0.75)  # share of that angle on the target daughter's side
    # daughter radii by Murray's law r0^3 = r1^3 + r2^3 (Murray 1926), their ratio r1/r2:
    radius_ratio: Range = (0.75, 1.0)
    daughter_tilt_deg: Range = (-30.0, 30.0)  # out of the image plane
    daughter_length_mm: Range = (26.0, 40.0)
    second_probability: float = 0.5  # a second bifurcation on the way to the target
    second_after_mm: Range = (16.0, 24.0)  # ... this far into the first daughter
    decoy_probability: float = 0.4  # a side branch just before the target's junction
    decoy_before_mm: Range = (5.0, 9.0)
    decoy_takeoff_deg: Range = (50.0, 80.0)
    decoy_ratio: Range = (0.55, 0.7)
    target_arc_mm: Range = (12.0, 20.0)
    target_tolerance_mm: float = 4.0  # the built-in tortuous'
    left_access_probability: float = 0.5  # the trunk enters at the right edge: mirror image
