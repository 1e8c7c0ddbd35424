"""The catheter: a shaft with a fixed constant-curvature distal bend, driven by a 2-DoF robot.

The model follows the paper (section II-B, eq. 2, and II-C):

* **Follow-the-leader insertion.** The shaft occupies a path through the vessel tree, a list of
  :class:`Segment` s; pushing lengthens the path along the centerline of the vessel the tip is
  in, pulling back shortens it and retraces exactly the way it came.
* **The bend.** The last ``bend_length_mm`` of the shaft is an arc of constant curvature
  κ = bend_angle / bend_length (paper eq. 2 gives κ(s) for a curve; here it is constant). The arc
  starts at the bend point B on the centerline, tangent t there, and curves towards
  n(θ) = cos θ n₀ + sin θ b₀, where n₀ = normalise(ẑ × t) lies in the image plane, to the left
  of the direction of travel, and b₀ = t × n₀ points towards the camera for an in-plane shaft.
  Rotating the base by θ rotates the bend about the shaft axis, so the projected offset of the
  tip from the shaft line is D = D_max cos θ: the paper's d' = |y cos θ - z sin θ| for a tip at
  (y, z) = (D_max, 0). θ is measured in this image-referenced frame (no torsional wind-up along
  the path: a documented simplification).
* **Bifurcations.** When the tip reaches a branch point it enters the daughter whose direction
  best agrees, in 3D, with the tip direction, if that agreement beats the parent's continuation
  by ``branch_margin``; ``branch_noise`` adds N(0, σ²) to each agreement (the randomness of a
  real junction). A vessel that ends offers only its daughters.
* **Steep ostia.** The direction rule cannot enter a side branch much steeper than the bend
  (with the 35° bend, branches beyond about 65° are out of its reach, however the bend is
  turned). A real fixed-bend catheter enters one differently: the bent tip, turned towards the
  ostium, slides along the parent's wall and drops into the opening as it passes, and the
  shaft, pushed on, carries it into the branch. So a side branch that leaves its parent (which
  goes on past it) at more than ``ostium_takeoff_deg`` is entered by *catching its ostium*: the
  tip catches it when the bend's lateral direction n⊥ (n projected across the parent's axis)
  points into the opening, i.e. the angle ψ between n⊥ and the ostium's direction u (the
  branch's first 5 mm projected across the parent's axis) is within the ostium's half-width
  w = asin(r_branch / R_parent) as seen from the parent's axis: ``cos ψ - cos w +
  N(0, ostium_noise²) > 0``. Caught, the tip is at the ostium (where the branch's centerline
  leaves the parent's lumen) and follows the branch; until it is ``ostium_hold_mm`` deep
  (by default the bend's length: until the whole bend is inside) it is held by its tip alone and
  *slips out* (back into the parent, which the shaft goes on up) when the bend is turned more
  than ``ostium_release_deg`` beyond w away from the opening, or, with probability
  ``1 - exp(-(push - ostium_gentle_push_mm) / ostium_slip_scale_mm)``, when one action pushes
  more than ``ostium_gentle_push_mm`` (the shaft buckles into the parent and pulls the tip
  out). While the bend straddles the ostium's corner its base is the ostium itself (the shaft
  before it is bent round the corner). Nothing of this applies to branches below the takeoff
  angle, whose behaviour (and random draws) are unchanged; the branch's margin for planners is
  :meth:`CatheterSim.way_margins`.
* **Encoder.** The robot reads its base rotation from an encoder of
  ``encoder_counts_per_rev`` counts, counted from the reset: the controller knows how far it
  turned the base, not the tip, which lags it through the backlash.
* **Realism knobs.** Insertion slip (advance = command x (slip_factor + N(0, slip_noise²))),
  rotation backlash (a dead band of ``backlash_deg`` between base and tip, then the tip follows
  ``rotation_lag`` of the remaining angle per action) and wall contact (the bend opens against
  the lumen: its angle shrinks until the tip fits inside the wall; the excess deflection times
  ``wall_stiffness`` is the contact-force proxy, N).

All lengths are mm, angles rad inside the code and deg in the config. This module knows nothing
of RL.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cathlog.errors import ConfigError
from cathlog.sim.phantom import TABLE_STEP_MM, Phantom


@dataclass(frozen=True)
class CatheterConfig:
    """Catheter geometry, robot speeds and realism knobs (defaults make the task non-trivial)."""

    diameter_mm: float = 1.33  # a 4 F catheter
    bend_length_mm: float = 12.0  # arc length of the distal bend
    bend_angle_deg: float = 35.0  # total turning angle of the bend ("small-angle")
    initial_depth_mm: float = 15.0  # inserted length at reset, beyond the entry point
    slip_factor: float = 0.9  # mean fraction of a commanded translation that reaches the tip
    slip_noise: float = 0.05  # std of that fraction
    backlash_deg: float = 8.0  # dead band between base and tip rotation
    rotation_lag: float = 0.8  # fraction of the remaining rotation the tip follows per action
    branch_margin: float = 0.05  # a daughter must beat the parent's agreement by this much
    branch_noise: float = 0.03  # std of the noise added to each agreement (cosine units)
    wall_stiffness_n_per_mm: float = 0.2  # contact-force proxy per mm of blocked deflection
    end_stiffness_n_per_mm: float = 0.5  # contact-force proxy per mm pushed against a dead end
    translation_speed_mm_s: float = 3.0  # robot's linear stage
    rotation_speed_deg_s: float = 45.0  # robot's rotary joint
    # steep side branches, entered by catching the ostium (module docstring)
    ostium_takeoff_deg: float = 55.0  # side branches leaving steeper than this, deg
    ostium_noise: float = 0.03  # std of the noise on the catch margin (cosine units)
    ostium_hold_mm: float = 12.0  # a caught tip can slip out until it is this deep, mm
    ostium_release_deg: float = 20.0  # bend turned this far beyond the ostium's half-width, deg
    ostium_gentle_push_mm: float = 6.0  # a push per action up to this never dislodges it, mm
    ostium_slip_scale_mm: float = 6.0  # beyond it P(slip) = 1 - exp(-excess / this), mm
    encoder_counts_per_rev: int = 4096  # resolution of the base's rotary encoder

    def __post_init__(self) -> None:
        positive = ("diameter_mm", "bend_length_mm", "translation_speed_mm_s")
        for name in (*positive, "rotation_speed_deg_s", "slip_factor"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"catheter.{name} must be > 0, got {getattr(self, name)}")
        if not 0 < self.bend_angle_deg < 180:
            raise ConfigError(
                f"catheter.bend_angle_deg must be in (0, 180), got {self.bend_angle_deg}"
            )
        if not 0 < self.rotation_lag <= 1:
            raise ConfigError(f"catheter.rotation_lag must be in (0, 1], got {self.rotation_lag}")
        if self.initial_depth_mm < self.bend_length_mm:
            raise ConfigError(
                f"catheter.initial_depth_mm ({self.initial_depth_mm}) must be at least "
                f"bend_length_mm ({self.bend_length_mm}) so that the bend is inside the vessel"
            )
        for name in ("slip_noise", "backlash_deg", "branch_noise", "wall_stiffness_n_per_mm"):
            if getattr(self, name) < 0:
                raise ConfigError(f"catheter.{name} must be >= 0, got {getattr(self, name)}")
        if not 0 < self.ostium_takeoff_deg < 180:
            raise ConfigError(
                f"catheter.ostium_takeoff_deg must be in (0, 180), got {self.ostium_takeoff_deg}"
            )
        for name in ("ostium_noise", "ostium_hold_mm", "ostium_release_deg"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"catheter.{name} must be >= 0, got {getattr(self, name)}")
        if not (self.ostium_gentle_push_mm >= 0 and self.ostium_slip_scale_mm > 0):
            raise ConfigError(
                "catheter.ostium_gentle_push_mm must be >= 0 and ostium_slip_scale_mm > 0, got "
                f"{self.ostium_gentle_push_mm} and {self.ostium_slip_scale_mm}"
            )
        if self.encoder_counts_per_rev < 1:
            raise ConfigError(
                f"catheter.encoder_counts_per_rev must be >= 1, got {self.encoder_counts_per_rev}"
            )

    @property
    def max_offset_mm(self) -> float:
        """Largest lateral offset D_max (mm) of the free tip from the shaft line."""
        phi = math.radians(self.bend_angle_deg)
        return self.bend_length_mm * (1.0 - math.cos(phi)) / phi


@dataclass
class Segment:
    """The part of the path inside one vessel: entered at path arc ``path_start`` (mm), at arc
    ``s0`` (mm) on the vessel."""

    vessel: str
    path_start: float
    s0: float = 0.0
    ostium: bool = False  # entered by catching a steep ostium (the tip may still slip out)


@dataclass(frozen=True)
class Ostium:
    """A steep side branch's opening: what catching it depends on (mm, unit vectors)."""

    parent: str
    branch_arc: float  # mm on the parent
    axis: np.ndarray  # (3,) the parent's unit tangent at the branch point
    direction: np.ndarray  # (3,) u: unit direction of the opening, across the parent's axis
    cos_half_width: float  # cos w, w = asin(r_branch / R_parent)
    entry_arc: float  # mm on the branch where its centerline leaves the parent's lumen
    takeoff_deg: float  # angle between the branch and the parent's axis, deg


@dataclass(frozen=True)
class TipPose:
    """Where the catheter's distal end is, in phantom coordinates (mm, unit vectors)."""

    tip: np.ndarray  # (3,) tip position
    direction: np.ndarray  # (3,) unit distal direction at the tip
    bend_point: np.ndarray  # (3,) B, where the bend starts
    shaft_tangent: np.ndarray  # (3,) unit t at B
    bend_normal: np.ndarray  # (3,) unit n(θ), the plane the bend curves towards
    bend_angle: float  # rad, after wall contact
    vessel: str  # vessel the tip is in
    arc: float  # mm, arc of the tip on that vessel
    contact_force: float  # N (proxy)

    def in_image(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(tip direction, shaft direction, signed bend offset D in mm) projected onto the
        image plane (x right, y up): D is the tip's distance from the shaft line through the
        bend point, > 0 to the left of the shaft's direction of travel."""
        heading = _unit2(self.direction[:2])
        shaft = _unit2(self.shaft_tangent[:2])
        rel = (self.tip - self.bend_point)[:2]
        return heading, shaft, float(shaft[0] * rel[1] - shaft[1] * rel[0])


def _unit2(v: np.ndarray) -> np.ndarray:
    n = math.hypot(float(v[0]), float(v[1]))
    return np.array([1.0, 0.0]) if n < 1e-9 else np.array([v[0] / n, v[1] / n])


@dataclass
class CatheterState:
    segments: list[Segment]
    depth: float  # mm of catheter inside, along the path
    base_angle: float  # rad, the robot's rotary joint
    tip_angle: float  # rad, the bend's orientation θ (lags the base through backlash)
    pushed_total: float = 0.0  # mm, sum of |commanded translation|
    blocked_mm: float = 0.0  # mm of the last push lost against a dead end
    events: list[str] = field(default_factory=list)  # branch decisions of the last action
    base_origin: float = 0.0  # rad, the base angle at reset (the encoder's zero)
    slips: int = 0  # times a caught tip slipped out of an ostium since the reset


SMOOTH_MM = 1.5  # σ of the shaft's smoothing across junction corners
_SMOOTH_STEP = 0.5  # mm between the smoothing kernel's samples
_OFFSETS = np.arange(-3 * SMOOTH_MM, 3 * SMOOTH_MM + 1e-9, _SMOOTH_STEP)
_GAUSS = np.exp(-0.5 * (_OFFSETS / SMOOTH_MM) ** 2)
_WEIGHTS = _GAUSS / _GAUSS.sum()
# derivative of the Gaussian-smoothed curve: d/da Σ w(o) p(a + o) = -Σ w'(o) p(a + o)
_SLOPES = _OFFSETS * _GAUSS / (SMOOTH_MM**2 * _GAUSS.sum())


class CatheterSim:
    """Kinematics of the catheter in one phantom. Randomness comes only from the ``rng`` passed."""

    def __init__(self, phantom: Phantom, config: CatheterConfig | None = None):
        self.phantom = phantom
        self.config = config or CatheterConfig()
        c = self.config
        self._phi = math.radians(c.bend_angle_deg)
        self._half_play = math.radians(c.backlash_deg) / 2.0
        self._radius = c.diameter_mm / 2.0
        self.state = CatheterState([Segment(phantom.root, 0.0)], c.initial_depth_mm, 0.0, 0.0)
        self._pose: TipPose | None = None
        self.ostia: dict[str, Ostium] = find_ostia(phantom, c.ostium_takeoff_deg)

    # --- commands ----------------------------------------------------------------------------

    def reset(self, base_angle_rad: float = 0.0) -> None:
        c = self.config
        self.state = CatheterState(
            [Segment(self.phantom.root, 0.0)],
            c.initial_depth_mm,
            base_angle_rad,
            base_angle_rad,
            base_origin=base_angle_rad,
        )
        self._pose = None

    def act(self, translation_mm: float, rotation_deg: float, rng: np.random.Generator) -> float:
        """Rotate, then translate, as the robot does; returns the time it took (s). Branch
        decisions are appended to ``state.events`` (the caller clears it)."""
        self.rotate(math.radians(rotation_deg))
        self.translate(translation_mm, rng)
        c = self.config
        return abs(rotation_deg) / c.rotation_speed_deg_s + abs(translation_mm) / (
            c.translation_speed_mm_s
        )

    def rotate(self, delta_rad: float) -> None:
        """Turn the base; the tip follows through a dead band and a lag."""
        st = self.state
        st.base_angle, st.tip_angle = self.preview_rotation(delta_rad)
        self._pose = None
        seg = self._engaged()
        if seg is not None:
            ost = self.ostia[seg.vessel]
            n = self._frame(ost.axis, st.tip_angle)
            lateral = n - float(n @ ost.axis) * ost.axis
            cos_psi = float(lateral @ ost.direction) / max(1e-9, float(np.linalg.norm(lateral)))
            w = math.acos(min(1.0, ost.cos_half_width))
            release = w + math.radians(self.config.ostium_release_deg)
            if cos_psi < math.cos(min(math.pi, release)):
                self._slip_out()  # turned away from the opening: the tip falls out of it

    def preview_rotation(self, delta_rad: float) -> tuple[float, float]:
        """(base, tip) angles (rad) that turning the base by ``delta_rad`` would give."""
        st = self.state
        base = st.base_angle + delta_rad
        gap = base - st.tip_angle
        if gap > self._half_play:
            goal = base - self._half_play
        elif gap < -self._half_play:
            goal = base + self._half_play
        else:
            goal = st.tip_angle
        return base, st.tip_angle + self.config.rotation_lag * (goal - st.tip_angle)

    def translate(self, delta_mm: float, rng: np.random.Generator) -> float:
        """Push (> 0) or pull back (< 0) the base; returns the tip's actual advance (mm)."""
        st = self.state
        st.pushed_total += abs(delta_mm)
        st.blocked_mm = 0.0
        if delta_mm == 0.0:
            return 0.0
        c = self.config
        actual = delta_mm * (c.slip_factor + c.slip_noise * float(rng.standard_normal()))
        before = st.depth
        if actual > 0:
            self._advance(actual, rng)
        else:
            st.depth = max(c.bend_length_mm, st.depth + actual)
            while len(st.segments) > 1 and st.segments[-1].path_start > st.depth:
                st.segments.pop()
        self._pose = None
        return st.depth - before

    # --- queries -----------------------------------------------------------------------------

    @property
    def tip_vessel(self) -> str:
        return self.state.segments[-1].vessel

    def encoder_count(self) -> int:
        """The base's rotary encoder: counts turned since the reset (the robot's own reading;
        the tip lags it through the backlash)."""
        st, n = self.state, self.config.encoder_counts_per_rev
        return round((st.base_angle - st.base_origin) / (2 * math.pi) * n)

    def engaged_mm(self) -> float | None:
        """How deep (mm) the tip is in a caught ostium while it can still slip out; None when
        it is not held by an ostium (see the module docstring)."""
        seg = self._engaged()
        return None if seg is None else self.state.depth - seg.path_start

    def way_margins(self, b: float, theta_rad: float) -> dict[str | None, float]:
        """For each way at branch arc ``b`` (mm) of the tip's vessel, with the tip pushed to it
        and the bend at θ, how much it beats the best other way without the junction noise
        (cosine units; the way with a positive margin is taken). Keys: the daughters, and None
        (stay in the vessel) where it goes on. For planners and experts; the state is
        unchanged."""
        vessel = self.phantom.vessels[self.tip_vessel]
        pose = self.pose_at(self.state.depth + (b - self.tip_arc), theta_rad)
        children = [ch for bb, ch in self.phantom.branches.get(vessel.id, ()) if abs(bb - b) < 1e-6]
        direct, catch = self._way_scores(vessel, b, children, pose)
        best_catch = max(catch.values(), default=-math.inf)
        out: dict[str | None, float] = {}
        for k, m in catch.items():
            others = max((x for j, x in catch.items() if j != k), default=0.0)
            out[k] = m - max(0.0, others)
        for w, score in direct.items():
            beat = score - max((x for j, x in direct.items() if j != w), default=-2.0)
            out[w] = beat if not catch else min(beat, -best_catch)
        return out

    @property
    def tip_arc(self) -> float:
        seg = self.state.segments[-1]
        return seg.s0 + self.state.depth - seg.path_start

    def pose(self) -> TipPose:
        if self._pose is None:
            self._pose = self._compute_pose(self.state.depth, self.state.tip_angle)
        return self._pose

    def pose_at(self, depth: float, theta_rad: float) -> TipPose:
        """The pose the tip would have at ``depth`` (mm, beyond the tip: along its vessel) and
        bend orientation ``theta_rad``, the state unchanged (for planners and experts)."""
        return self._compute_pose(depth, theta_rad)

    def path_point(self, a: float) -> tuple[np.ndarray, np.ndarray, str, float]:
        """(position, tangent, vessel, vessel arc) at path arc ``a`` (mm)."""
        for seg in reversed(self.state.segments):
            if a >= seg.path_start or seg is self.state.segments[0]:
                v = self.phantom.vessels[seg.vessel]
                s = seg.s0 + a - seg.path_start
                i = v.index(s)
                return v.pos[i], v.tan[i], seg.vessel, s
        raise AssertionError("the path always has a root segment")

    def path_positions(self, a: np.ndarray) -> np.ndarray:
        """(N, 3) mm: the centerline path at path arcs ``a`` (mm; beyond the tip: along its
        vessel; before the entry: the entry point)."""
        a = np.asarray(a, dtype=float)
        out = np.empty((len(a), 3))
        segs = self.state.segments
        for k, seg in enumerate(segs):
            lo = -np.inf if k == 0 else seg.path_start
            hi = segs[k + 1].path_start if k + 1 < len(segs) else np.inf
            sel = (a >= lo) & (a < hi)
            if not sel.any():
                continue
            v = self.phantom.vessels[seg.vessel]
            idx = ((seg.s0 + a[sel] - seg.path_start) / TABLE_STEP_MM + 0.5).astype(int)
            out[sel] = v.pos[np.clip(idx, 0, len(v.pos) - 1)]
        return out

    def shaft_at(self, a: float) -> tuple[np.ndarray, np.ndarray]:
        """(position, unit tangent) of the shaft at path arc ``a`` (mm).

        The follow-the-leader path has a corner where it enters a daughter vessel; a real
        shaft is smooth there. Position and tangent are those of the path smoothed by a
        Gaussian of ``SMOOTH_MM`` (the same kernel that :meth:`shaft_points` draws with), so
        what the camera shows and the bend's base agree near junctions.
        """
        pts = self.path_positions(a + _OFFSETS)
        p = _WEIGHTS @ pts
        t = _SLOPES @ pts
        n = math.sqrt(float(t @ t))
        if n < 1e-9:
            return p, self.path_point(a)[1]
        return p, t / n

    def shaft_points(self, spacing_mm: float = 1.0, bend_samples: int = 8) -> np.ndarray:
        """(N, 3) mm: the catheter from the entry to the tip, for drawing (the shaft smoothed
        as in :meth:`shaft_at`, then the bend)."""
        st = self.state
        pose = self.pose()
        bend_start = self._bend_base(st.depth)[0]
        pieces = []
        if bend_start > 0:
            # fine samples, smoothed by the shaft kernel, kept every spacing_mm
            fine = np.arange(_OFFSETS[0], bend_start + _OFFSETS[-1] + 1e-9, _SMOOTH_STEP)
            raw = self.path_positions(fine)
            smooth = np.stack(
                [np.convolve(raw[:, i], _WEIGHTS[::-1], mode="valid") for i in range(3)], axis=1
            )
            keep = max(1, round(spacing_mm / _SMOOTH_STEP))
            pieces.append(smooth[:-1:keep])
        length = st.depth - bend_start
        u = np.linspace(0.0, length, bend_samples)[:, None]
        kappa = pose.bend_angle / length if length > 0 else 0.0
        if kappa > 1e-9:
            arc = (
                np.sin(kappa * u) / kappa * pose.shaft_tangent
                + (1 - np.cos(kappa * u)) / kappa * pose.bend_normal
            )
        else:
            arc = u * pose.shaft_tangent
        pieces.append(pose.bend_point + arc)
        return np.concatenate(pieces)

    # --- internals ---------------------------------------------------------------------------

    def _frame(self, t: np.ndarray, theta: float) -> np.ndarray:
        """n(θ) for a shaft tangent t: θ = 0 in the image plane, left of travel; π/2 towards +z."""
        tx, ty, tz = float(t[0]), float(t[1]), float(t[2])
        norm = math.hypot(tx, ty)
        if norm > 1e-6:  # n0 = ẑ x t / |ẑ x t|
            n0 = (-ty / norm, tx / norm, 0.0)
        else:  # a shaft pointing at the camera: any in-plane normal will do
            n0 = (0.0, 1.0, 0.0)
        b0 = (ty * n0[2] - tz * n0[1], tz * n0[0] - tx * n0[2], tx * n0[1] - ty * n0[0])
        c, s = math.cos(theta), math.sin(theta)
        return np.array([c * n0[0] + s * b0[0], c * n0[1] + s * b0[1], c * n0[2] + s * b0[2]])

    def _segment_at(self, a: float) -> Segment:
        for seg in reversed(self.state.segments):
            if a >= seg.path_start:
                return seg
        return self.state.segments[0]

    def _bend_base(self, depth: float) -> tuple[float, np.ndarray, np.ndarray]:
        """(path arc mm, point, unit tangent) where the distal bend starts for a tip at
        ``depth``: ``bend_length_mm`` before the tip on the smoothed shaft; but in a caught
        ostium, never before the ostium (the shaft before it is bent round the corner), and on
        the branch's own centerline while the smoothing would still reach round the corner."""
        bend_start = max(0.0, depth - self.config.bend_length_mm)
        seg = self._segment_at(depth)
        if seg.ostium and bend_start < seg.path_start + 3 * SMOOTH_MM:
            start = max(bend_start, seg.path_start)
            v = self.phantom.vessels[seg.vessel]
            i = v.index(seg.s0 + start - seg.path_start)
            return start, v.pos[i], v.tan[i]
        b, t = self.shaft_at(bend_start)
        return bend_start, b, t

    def _compute_pose(self, depth: float, theta: float) -> TipPose:
        c = self.config
        bend_start, b, t = self._bend_base(depth)
        length = depth - bend_start
        centre, centre_t, vessel, arc = self.path_point(depth)
        n = self._frame(t, theta)
        allowed = max(0.0, self.phantom.vessels[vessel].radius(arc) - self._radius)
        phi = self._phi * length / c.bend_length_mm
        tip, lateral = self._bent_tip(b, t, n, phi, length, centre, centre_t)
        force = 0.0
        if lateral > allowed:
            free_lateral = lateral
            for _ in range(3):  # the wall closes the bend until the tip fits in the lumen
                phi *= allowed / lateral if lateral > 1e-9 else 1.0
                tip, lateral = self._bent_tip(b, t, n, phi, length, centre, centre_t)
                if lateral <= allowed * 1.02:
                    break
            force = c.wall_stiffness_n_per_mm * (free_lateral - allowed)
        force += c.end_stiffness_n_per_mm * self.state.blocked_mm
        direction = math.cos(phi) * t + math.sin(phi) * n
        return TipPose(tip, direction, b, t, n, phi, vessel, arc, force)

    @staticmethod
    def _bent_tip(b, t, n, phi, length, centre, centre_t) -> tuple[np.ndarray, float]:
        if phi > 1e-9:
            kappa = phi / length
            tip = b + (math.sin(phi) / kappa) * t + ((1.0 - math.cos(phi)) / kappa) * n
        else:
            tip = b + length * t
        off = tip - centre
        off = off - float(off @ centre_t) * centre_t
        return tip, math.sqrt(float(off @ off))

    def _advance(self, distance: float, rng: np.random.Generator) -> None:
        st = self.state
        phantom = self.phantom
        if self._engaged() is not None:
            self._push_load(distance, rng)
        while distance > 1e-9:
            seg = st.segments[-1]
            v = phantom.vessels[seg.vessel]
            s = seg.s0 + st.depth - seg.path_start
            reach = s + distance
            ahead = [(arc, ch) for arc, ch in phantom.branches.get(v.id, ()) if s < arc <= reach]
            if not ahead:
                end = min(reach, v.length)
                st.depth += end - s
                st.blocked_mm = reach - end
                return
            b = ahead[0][0]
            st.depth += b - s
            distance -= b - s
            children = [ch for arc, ch in ahead if arc == b]
            chosen = self._choose(v.id, b, children, rng)
            if chosen is not None:
                ostium = self.ostia.get(chosen)
                if ostium is None:
                    st.segments.append(Segment(chosen, st.depth, 0.0))
                else:  # caught: the tip is at the opening, where the branch leaves the lumen
                    st.segments.append(Segment(chosen, st.depth, ostium.entry_arc, ostium=True))
            st.events.append(f"{v.id}@{b:.1f}mm->{chosen or v.id}")
            if chosen is not None and chosen in self.ostia:
                self._push_load(distance, rng)  # the rest of this push loads the caught tip

    def _push_load(self, push_mm: float, rng: np.random.Generator) -> None:
        """A caught tip held by its tip alone may slip out under a long push (module docstring)."""
        c = self.config
        excess = push_mm - c.ostium_gentle_push_mm
        if excess > 0 and rng.random() < 1.0 - math.exp(-excess / c.ostium_slip_scale_mm):
            self._slip_out()

    def _engaged(self) -> Segment | None:
        """The tip's segment when it is a caught ostium the tip can still slip out of."""
        seg = self.state.segments[-1]
        if seg.ostium and self.state.depth - seg.path_start < self.config.ostium_hold_mm:
            return seg
        return None

    def _slip_out(self) -> None:
        """The caught tip falls back into the parent; the shaft goes on up the parent."""
        st = self.state
        seg = st.segments.pop()
        ost = self.ostia[seg.vessel]
        parent_seg = st.segments[-1]
        parent = self.phantom.vessels[parent_seg.vessel]
        # the shaft that was in the branch now lies in the parent, up to the parent's end
        st.depth = min(st.depth, parent_seg.path_start + parent.length - parent_seg.s0)
        st.slips += 1
        st.events.append(f"{ost.parent}@{ost.branch_arc:.1f}mm->{ost.parent}")
        self._pose = None

    def _way_scores(
        self, vessel, b: float, children: list[str], pose: TipPose
    ) -> tuple[dict[str | None, float], dict[str, float]]:
        """Noise-free scores at branch arc ``b`` of ``vessel`` for a tip pose: the direction
        rule's agreements (None: the parent's continuation, with ``branch_margin`` added) and
        the catch margins ``cos ψ - cos w`` of steep ostia."""
        d = pose.direction
        direct: dict[str | None, float] = {
            ch: float(d @ self.phantom.vessels[ch].direction(0.0))
            for ch in children
            if ch not in self.ostia
        }
        if vessel.length - b > 2.0:
            direct[None] = float(d @ vessel.direction(b)) + self.config.branch_margin
        steep = [ch for ch in children if ch in self.ostia]
        catch = {ch: self._catch_margin(self.ostia[ch], pose) for ch in steep}
        return direct, catch

    def _catch_margin(self, ost: Ostium, pose: TipPose) -> float:
        """cos ψ - cos w: > 0 when the bend points into the ostium's opening."""
        if pose.bend_angle < 1e-6:
            return -1.0 - ost.cos_half_width  # a straight tip has no side to catch with
        n = pose.bend_normal
        lateral = n - float(n @ ost.axis) * ost.axis
        norm = float(np.linalg.norm(lateral))
        if norm < 1e-9:
            return -1.0 - ost.cos_half_width
        return float(lateral @ ost.direction) / norm - ost.cos_half_width

    def _choose(
        self, vessel: str, b: float, children: list[str], rng: np.random.Generator
    ) -> str | None:
        """The daughter the tip enters at branch arc ``b`` of ``vessel``, or None to stay.

        The draws for a junction without steep ostia are the direction rule's alone (one per
        daughter, then one for the continuation), so such junctions behave as before."""
        c = self.config
        v = self.phantom.vessels[vessel]
        pose = self._compute_pose(self.state.depth, self.state.tip_angle)
        direct, catch = self._way_scores(v, b, children, pose)
        ways = [ch for ch in children if ch not in self.ostia]
        scores = [direct[ch] + c.branch_noise * float(rng.standard_normal()) for ch in ways]
        continues = None in direct
        stay = direct[None] + c.branch_noise * float(rng.standard_normal()) if continues else 0.0
        caught = {ch: m + c.ostium_noise * float(rng.standard_normal()) for ch, m in catch.items()}
        if caught and max(caught.values()) > 0.0:
            return max(caught, key=caught.__getitem__)
        if not ways:
            return None
        best = int(np.argmax(scores))
        if not continues:
            return ways[best]
        return ways[best] if scores[best] > stay + c.branch_margin else None


def find_ostia(phantom: Phantom, takeoff_deg: float) -> dict[str, Ostium]:
    """The side branches of ``phantom`` that leave their parent (which goes on past them) at
    more than ``takeoff_deg`` (deg): branch id -> :class:`Ostium`."""
    out: dict[str, Ostium] = {}
    for vid, branch_list in phantom.branches.items():
        parent = phantom.vessels[vid]
        for b, child_id in branch_list:
            if parent.length - b <= 2.0:
                continue  # the parent ends here: a fork, decided by the direction rule
            child = phantom.vessels[child_id]
            axis = parent.tangent(b)
            c = child.direction(0.0)
            takeoff = math.degrees(math.acos(max(-1.0, min(1.0, float(axis @ c)))))
            if takeoff <= takeoff_deg:
                continue
            across = c - float(c @ axis) * axis
            u = across / max(1e-9, float(np.linalg.norm(across)))
            big_r, small_r = parent.radius(b), child.radius(0.0)
            origin = parent.point(b)
            rel = child.pos - origin
            dist = np.linalg.norm(rel - np.outer(rel @ axis, axis), axis=1)
            outside = np.nonzero(dist >= max(0.0, big_r - small_r))[0]
            i = int(outside[0]) if len(outside) else len(child.pos) - 1
            entry = min(i * TABLE_STEP_MM, max(0.0, child.length - 1.0))
            out[child_id] = Ostium(
                parent=vid,
                branch_arc=b,
                axis=axis,
                direction=u,
                cos_half_width=math.cos(math.asin(min(1.0, small_r / big_r))),
                entry_arc=entry,
                takeoff_deg=takeoff,
            )
    return out
