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

    # --- commands ----------------------------------------------------------------------------

    def reset(self, base_angle_rad: float = 0.0) -> None:
        c = self.config
        self.state = CatheterState(
            [Segment(self.phantom.root, 0.0)], c.initial_depth_mm, base_angle_rad, base_angle_rad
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
        bend_start = max(0.0, st.depth - self.config.bend_length_mm)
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

    def _compute_pose(self, depth: float, theta: float) -> TipPose:
        c = self.config
        bend_start = max(0.0, depth - c.bend_length_mm)
        length = depth - bend_start
        b, t = self.shaft_at(bend_start)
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
                st.segments.append(Segment(chosen, st.depth, 0.0))
            st.events.append(f"{v.id}@{b:.1f}mm->{chosen or v.id}")

    def _choose(
        self, vessel: str, b: float, children: list[str], rng: np.random.Generator
    ) -> str | None:
        """The daughter the tip enters at branch arc ``b`` of ``vessel``, or None to stay."""
        c = self.config
        v = self.phantom.vessels[vessel]
        d = self._compute_pose(self.state.depth, self.state.tip_angle).direction
        scores = [
            float(d @ self.phantom.vessels[ch].direction(0.0))
            + c.branch_noise * float(rng.standard_normal())
            for ch in children
        ]
        best = int(np.argmax(scores))
        continues = v.length - b > 2.0
        if not continues:
            return children[best]
        stay = float(d @ v.direction(b)) + c.branch_noise * float(rng.standard_normal())
        return children[best] if scores[best] > stay + c.branch_margin else None
