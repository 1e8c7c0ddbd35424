"""The expert-corrected pose loop of Algorithm 1 (lines 7-13): perceive, compare, fuzzy, move.

Given a target pose ``(D_target, P_target)`` (an expert's, in image px), the loop repeats

1. perceive: a frame from the loop's frame source (:mod:`cathlog.vision.frame_source`; by default
   the simulator's camera, :class:`~cathlog.sim.camera_source.SimCamera`) -> pose source ->
   ``(D_current, P_current, heading, shaft)``;
2. errors: ``e_trans`` (cm) and ``e_rot`` (deg), see below; stop when both are within
   ``eps_trans_cm`` and ``eps_rot_deg`` (success), or after ``max_iterations`` (failure);
3. fuzzy control: ``FuzzyController(e_trans, e_rot)`` -> translation (mm), rotation (deg);
4. act: ``env.move(translation, sign x rotation)``: a robot motion inside the current env step.

It never calls ``env.step``: the caller opens and closes the step (``begin_step`` /
``end_step``), so a whole correction is one transition (see :mod:`cathlog.control.eil`).

**Translation error.** Signed: its magnitude is the paper's ``||P_target - P_current||_2`` (px,
then cm by the camera's scale: 215 px = 2.5 cm at the paper's 0.1163 mm/px), its sign + when
the target lies ahead of the tip along the catheter's axis (the fitted shaft direction, which is
the direction a push moves the tip; the tip heading when no shaft is known), - when behind.
``trans_error="axial"`` uses the signed projection on that axis alone instead.

**Rotation error.** ``e_rot = D_target - D_current`` in px (paper) mapped to degrees. The bend
projects as ``D = D_max cos θ``; two mappings are offered:

* ``"linear"`` (default): the paper's ``e = (E_max - E) x deg_per_px`` with ``E_max = D_max``
  and ``deg_per_px = 90 / D_max``, applied to both offsets: ``e_rot = (D_t - D_c) 90 / D_max``.
  Well conditioned everywhere: one px of perception noise is always ``90 / D_max`` deg
  (2.9 deg at 960x720).
* ``"arccos"``: ``G(D) = arccos(D / D_max)``, ``e_rot = G(D_c) - G(D_t)``, the true angle
  between the bend orientations (up to the mirror below). Exact, but ill conditioned near an
  in-plane bend (``|D| -> D_max``), where one px of noise is worth ~15 deg.

Both are positive when D must grow, which is what the fuzzy controller's positive rotation
command means ("rotate so that D grows").

**The sign of the base rotation.** One view cannot tell θ from -θ (the bend tilted towards or
away from the camera gives the same D), so whether a positive base rotation makes D grow
(``dD/dθ = -D_max sin θ``) is unknown. The loop keeps a hypothesis ``sign`` (start:
``initial_rotation_sign``) and probes it with every rotation it commands: when D moved
*against* the commanded direction by more than ``probe_tol_px``, the hypothesis was wrong and
``sign`` flips for the rest of the loop. A rotation swallowed by the backlash dead band moves D
by nothing and proves nothing, so it flips nothing; an overshoot moves D the commanded way and
keeps the sign. The loop can therefore reach the target's mirror image (-θ), which looks the
same: experts should designate poses whose mirror also works (the oracle does where one
exists).

**The side of the image plane.** Where no mirror-proof pose exists (a daughter leaving towards
or away from the camera, with a decoy on the other side), the expert says on which side the bend
must lean (``side`` = +1 towards the camera, -1 away; 0: either, the plain loop above), and the
loop uses what a robot knows beside the image: its own base rotation, read from the encoder
(``env.encoder_deg()``), which the tip follows through the backlash. :class:`BendSideEstimator`
models the tip angle φ in the encoder's frame (the base reading through the transmission's dead
band and lag, the robot's calibration of itself) and fits the perceived offsets as
``D ≈ a cos φ + b sin φ`` (least squares over the last ``side_window`` iterations): the bend's
angle in the image frame is θ̂ = φ - atan2(b, a), its side sign(sin θ̂). Until the samples span
``side_min_span_deg`` the loop turns at least ``side_probe_deg`` per move; then, on the wrong
side, it drives the angular error wrap(θ_target - θ̂) (θ_target = side x G(D_target) with the
fitted amplitude) through the in-plane pose, and on the right side it knows the rotation's
sign (-side) and finishes with the linear D error. It converges only on the expert's side.
One camera cannot see the side directly; a second, orthogonal view (a biplane camera) would
make all of this unnecessary.

**Rules.** The loop's controller is the paper's (sets, min/max, centroid) with a decoupled rule
table, ``CORRECTION_RULES``: translation follows e_trans alone and rotation e_rot alone. The
fuzzy module's default table holds the push while the bend is mis-oriented, which protects a
target beyond a junction; but experts here designate the pose *before* the branch point, so a
push cannot commit the tip to a branch, and how far the bend shows in the image (its D range)
depends on the depth (wall contact and the vessel's curvature squash it), so rotating at the
wrong depth chases a D that exists only at the target depth. Measured on the built-in phantoms
with vision poses, the default table stalled in 9-18 % of corrections, the decoupled one in
none (``rules="default"`` restores it).

Rotation backlash (a dead band between base and tip) and lag are real obstacles: the loop only
sees the tip. ``backlash_comp_deg`` adds that much base rotation whenever the direction of
rotation reverses (0: none; a robot's calibrated dead band otherwise).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from cathlog.control.fuzzy import (
    DEFAULT_RULES,
    SET_NAMES,
    FuzzyConfig,
    FuzzyController,
    FuzzyResult,
)
from cathlog.control.pose_source import PoseReading, PoseSource, VisionPoseSource
from cathlog.errors import ConfigError
from cathlog.sim.camera_source import SimCamera
from cathlog.vision.bend_side import BendSideEstimator
from cathlog.vision.frame_source import FrameSource

# CorrectionSummary.reason values
REASON_CONVERGED = "converged"
REASON_MAX_ITERATIONS = "max_iterations"
REASON_PERCEPTION = "perception_lost"

# (trans set, rot set, out trans set, out rot set): each output follows its own error
CORRECTION_RULES: tuple[tuple[str, str, str, str], ...] = tuple(
    (t, r, t, r) for t in SET_NAMES for r in SET_NAMES
)


@dataclass(frozen=True)
class CorrectionConfig:
    """Thresholds and knobs of the correction loop (the paper gives no thresholds: ours)."""

    # stop when |e_rot| <= this, deg (with the linear mapping about 1.7 px of D at 960x720)
    eps_rot_deg: float = 5.0
    # and |e_trans| <= this, cm (1 mm: 8.6 px at 960x720)
    eps_trans_cm: float = 0.1
    # fuzzy iterations before the loop gives up and reports failure
    max_iterations: int = 40
    # D -> angle mapping of e_rot: "linear" (paper's E -> e) or "arccos" (G(D))
    rot_mapping: Literal["linear", "arccos"] = "linear"
    # e_trans: "euclidean" (paper's distance, signed by the axis) or "axial" (projection)
    trans_error: Literal["euclidean", "axial"] = "euclidean"
    # image scale for e_trans, px per cm; None: the camera's (10 mm / mm_per_px)
    px_per_cm: float | None = None
    # the catheter's largest bend offset D_max, px; None: from the env's catheter and camera
    d_max_px: float | None = None
    # perception + inference time per iteration, s (one frame of the paper's 10 fps camera)
    iteration_overhead_s: float = 0.1
    # fuzzy rule table: "decoupled" (CORRECTION_RULES) or "default" (fuzzy.DEFAULT_RULES)
    rules: Literal["decoupled", "default"] = "decoupled"
    # first hypothesis of the base rotation that makes D grow: +1 or -1
    initial_rotation_sign: int = 1
    # D must move against the commanded direction by more than this to flip the sign, px
    # (vision's frame-to-frame noise on D is ~1.5 px std at 960x720)
    probe_tol_px: float = 3.0
    # extra base rotation when the rotation direction reverses (dead band), deg; 0: none
    backlash_comp_deg: float = 0.0
    # fresh frames rendered after a failed perception, per iteration
    reacquire: int = 2
    # iterations in a row without a valid pose before the loop gives up
    max_perception_failures: int = 3
    # --- the side of the image plane (targets with side != 0; module docstring) ---
    # base rotation per move while the encoder/D samples span less than side_min_span_deg, deg
    side_probe_deg: float = 20.0
    # the modelled tip angles must span this much before the side is trusted, deg
    side_min_span_deg: float = 10.0
    # iterations whose (encoder, D) samples the fit uses
    side_window: int = 8
    # a bend within this of the image plane has no side yet, deg
    side_deadzone_deg: float = 10.0
    # the transmission's dead band and lag as the robot calibrated them; None: the env's catheter
    encoder_backlash_deg: float | None = None
    encoder_lag: float | None = None

    def __post_init__(self) -> None:
        for name in ("eps_rot_deg", "eps_trans_cm", "iteration_overhead_s", "probe_tol_px"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"correction.{name} must be a finite number >= 0, got {value}")
        if self.max_iterations < 1:
            raise ConfigError(f"correction.max_iterations must be >= 1, got {self.max_iterations}")
        if self.rot_mapping not in ("linear", "arccos"):
            raise ConfigError(
                f"correction.rot_mapping must be 'linear' or 'arccos', got {self.rot_mapping!r}"
            )
        if self.rules not in ("decoupled", "default"):
            raise ConfigError(
                f"correction.rules must be 'decoupled' or 'default', got {self.rules!r}"
            )
        if self.trans_error not in ("euclidean", "axial"):
            raise ConfigError(
                f"correction.trans_error must be 'euclidean' or 'axial', got {self.trans_error!r}"
            )
        if self.initial_rotation_sign not in (1, -1):
            raise ConfigError(
                f"correction.initial_rotation_sign must be +1 or -1, got "
                f"{self.initial_rotation_sign}"
            )
        for name in ("px_per_cm", "d_max_px"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise ConfigError(f"correction.{name} must be > 0 or None, got {value}")
        if self.backlash_comp_deg < 0 or self.reacquire < 0 or self.max_perception_failures < 1:
            raise ConfigError(
                "correction.backlash_comp_deg and reacquire must be >= 0 and "
                "max_perception_failures >= 1"
            )
        for name in ("side_probe_deg", "side_min_span_deg", "side_deadzone_deg"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"correction.{name} must be a finite number >= 0, got {value}")
        if self.side_window < 2:
            raise ConfigError(f"correction.side_window must be >= 2, got {self.side_window}")
        if self.encoder_backlash_deg is not None and not self.encoder_backlash_deg >= 0:
            raise ConfigError(
                f"correction.encoder_backlash_deg must be >= 0 or None, got "
                f"{self.encoder_backlash_deg}"
            )
        if self.encoder_lag is not None and not 0 < self.encoder_lag <= 1:
            raise ConfigError(
                f"correction.encoder_lag must be in (0, 1] or None, got {self.encoder_lag}"
            )


def rotation_error_deg(
    d_target_px: float, d_current_px: float, d_max_px: float, mapping: str = "linear"
) -> float:
    """e_rot, deg: > 0 when D must grow. ``mapping`` "linear" or "arccos" (module docstring)."""
    if mapping == "linear":
        return (d_target_px - d_current_px) * 90.0 / d_max_px

    def g(d: float) -> float:
        return math.degrees(math.acos(min(1.0, max(-1.0, d / d_max_px))))

    return g(d_current_px) - g(d_target_px)


def translation_error_px(
    p_target_px: np.ndarray, reading: PoseReading, mode: str = "euclidean"
) -> float:
    """e_trans, px: + when ``p_target_px`` (col, row) lies ahead of the tip along its axis."""
    delta = np.asarray(p_target_px, float) - reading.tip_px
    delta_xy = np.array([delta[0], -delta[1]])  # rows grow downwards; the axis is y-up
    axis = reading.shaft_dir if np.all(np.isfinite(reading.shaft_dir)) else reading.heading
    along = float(delta_xy @ axis)
    if mode == "axial":
        return along
    return math.copysign(math.hypot(*delta_xy), along)


def _wrap_deg(angle: float) -> float:
    return (angle + 180.0) % 360.0 - 180.0


@dataclass(frozen=True, eq=False)
class CorrectionStep:
    """One fuzzy iteration: the errors it saw, what it commanded, the pose that resulted."""

    iteration: int  # 0-based
    e_trans_px: float  # signed translation error fed to the controller, px
    e_trans_cm: float  # the same, cm
    e_rot_deg: float  # rotation error fed to the controller, deg
    d_current_px: float  # perceived D before the move, px
    tip_px: np.ndarray  # perceived tip before the move, (2,) px
    fuzzy: FuzzyResult  # every intermediate value of the inference
    translation_mm: float  # commanded translation, mm (the fuzzy output)
    rotation_deg: float  # commanded base rotation, deg (sign x fuzzy output + compensation)
    rotation_sign: int  # the sign hypothesis used for this move
    flipped: bool  # the probe after this move flipped the hypothesis
    pose_after: PoseReading  # perceived after the move (ok False: perception failed)
    true_tip_px: np.ndarray  # ground truth after the move, (2,) px (for analysis only)
    true_bend_offset_px: float  # ground truth D after the move, px
    move_time_s: float  # simulated time of the move, s
    sim_time_s: float  # the env's episode time after the move, s
    encoder_deg: float = math.nan  # the base's encoder after the move, deg since the reset
    side_estimate: int = 0  # the loop's side of the bend after the move: +1, -1, 0 unknown

    def to_dict(self) -> dict[str, Any]:
        """Plain floats and lists (the fuzzy result flattened by ``FuzzyResult.to_dict``)."""
        return {
            "iteration": self.iteration,
            "e_trans_px": self.e_trans_px,
            "e_trans_cm": self.e_trans_cm,
            "e_rot_deg": self.e_rot_deg,
            "d_current_px": self.d_current_px,
            "tip_px": [float(v) for v in self.tip_px],
            "fuzzy": self.fuzzy.to_dict(),
            "translation_mm": self.translation_mm,
            "rotation_deg": self.rotation_deg,
            "rotation_sign": self.rotation_sign,
            "flipped": self.flipped,
            "pose_after": self.pose_after.as_dict(),
            "true_tip_px": [float(v) for v in self.true_tip_px],
            "true_bend_offset_px": self.true_bend_offset_px,
            "move_time_s": self.move_time_s,
            "sim_time_s": self.sim_time_s,
            "encoder_deg": self.encoder_deg,
            "side_estimate": self.side_estimate,
        }


@dataclass(frozen=True)
class CorrectionSummary:
    """The outcome of one correction loop."""

    success: bool  # both errors within their thresholds
    reason: str  # "converged", "max_iterations" or "perception_lost"
    iterations: int  # robot moves made
    e_trans_px: float  # final signed translation error, px (NaN when never perceived)
    e_trans_cm: float  # the same, cm
    e_rot_deg: float  # final rotation error, deg
    d_target_px: float  # the target's D, px
    p_target_px: tuple[float, float]  # the target's tip, px
    final_pose: dict[str, Any]  # last valid perceived pose (PoseReading.as_dict())
    flips: int  # rotation sign flips by the probe
    translation_mm: float  # sum of commanded translations, mm
    rotation_deg: float  # sum of commanded base rotations (signed), deg
    rotation_abs_deg: float  # sum of their magnitudes, deg
    duration_s: float  # simulated time the loop took, s
    perception_failures: int  # iterations whose perception failed
    side: int = 0  # the expert's side of the bend: +1 towards the camera, -1 away, 0 either
    side_final: int = 0  # the loop's estimate of the side at the end (0: unknown / not asked)
    encoder_start_deg: float = math.nan  # the base's encoder before the loop, deg
    encoder_final_deg: float = math.nan  # and after it, deg

    def to_dict(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class CorrectionResult:
    summary: CorrectionSummary
    steps: list[CorrectionStep] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {
            "summary": self.summary.to_dict(),
            "steps": [s.to_dict() for s in self.steps],
        }


@dataclass(eq=False)
class _Run:
    """One correction in flight: what is fixed for it, and the state its steps carry."""

    cfg: CorrectionConfig
    base: Any  # the BifurcationNavEnv
    frames: FrameSource
    estimator: BendSideEstimator
    d_target: float  # px
    p_target: np.ndarray  # (col, row), px
    d_max: float  # px
    px_per_cm: float
    side: int
    start_time: float  # s
    encoder_start: float  # deg
    sign: int  # the sign applied to the fuzzy rotation
    flips: int = 0
    last_direction: float = 0.0  # sign of the last non-zero base rotation, for the dead band
    totals: np.ndarray = field(default_factory=lambda: np.zeros(3))  # trans, rot, |rot|
    last_valid: PoseReading | None = None
    # failed perceptions: in a row (the loop acts on the last valid pose meanwhile, as the
    # paper reuses the last valid frame) and in all
    streak: int = 0
    fails: int = 0
    iteration: int = 0

    def errors(self, r: PoseReading) -> tuple[float, float]:
        """(e_rot deg, e_trans px) of a pose against the target."""
        e_rot = rotation_error_deg(
            self.d_target, r.bend_offset_px, self.d_max, self.cfg.rot_mapping
        )
        return e_rot, translation_error_px(self.p_target, r, self.cfg.trans_error)

    def side_now(self) -> int:
        return self.estimator.side(self.cfg.side_deadzone_deg) if self.side else 0


class CorrectionLoop:
    """Algorithm 1's while loop around any pose source (vision by default).

    Args:
        config: thresholds and knobs (:class:`CorrectionConfig`).
        pose_source: frame -> :class:`PoseReading`; None: the vision pipeline, built for the
            env of the first correction (its entry pixel tells the proximal end).
        controller: the fuzzy controller; None: the paper's sets with ``config.rules``.
        frames: where frames come from (a :class:`~cathlog.vision.frame_source.FrameSource`);
            None: the simulator's camera of the env being corrected (:class:`SimCamera`:
            re-acquisitions from a stream of its own, so they never shift the env's).
    """

    def __init__(
        self,
        config: CorrectionConfig | None = None,
        *,
        pose_source: PoseSource | None = None,
        controller: FuzzyController | None = None,
        frames: FrameSource | None = None,
    ):
        self.config = config or CorrectionConfig()
        self.pose_source = pose_source
        self.frames = frames
        self._sim_camera: SimCamera | None = None
        if controller is None:
            rules = CORRECTION_RULES if self.config.rules == "decoupled" else DEFAULT_RULES
            controller = FuzzyController(FuzzyConfig(rules=rules))
        self.controller = controller

    def reset(self) -> None:
        """At an episode's start: reset the pose source and the frame source (if stateful)."""
        for part in (self.pose_source, self.frames, self._sim_camera):
            reset = getattr(part, "reset", None)
            if callable(reset):
                reset()

    def _frame_source(self, base) -> FrameSource:
        if self.frames is not None:
            return self.frames
        if self._sim_camera is None or self._sim_camera.env is not base:
            self._sim_camera = SimCamera(base)
        return self._sim_camera

    def run(
        self,
        env,
        d_target_px: float,
        p_target_px: np.ndarray,
        on_iteration: Callable[[CorrectionStep], None] | None = None,
        *,
        side: int = 0,
    ) -> CorrectionResult:
        """Run the loop to its end; every step is also passed to ``on_iteration``. ``side``:
        the expert's side of the bend (+1 towards the camera, -1 away, 0 either)."""
        steps: list[CorrectionStep] = []
        gen = self.iterate(env, d_target_px, p_target_px, side=side)
        while True:
            try:
                step = next(gen)
            except StopIteration as stop:
                return CorrectionResult(stop.value, steps)
            steps.append(step)
            if on_iteration is not None:
                on_iteration(step)

    def iterate(
        self, env, d_target_px: float, p_target_px: np.ndarray, *, side: int = 0
    ) -> Generator[CorrectionStep, None, CorrectionSummary]:
        """Yield one :class:`CorrectionStep` per robot move; return the summary.

        ``env`` is a BifurcationNavEnv (or a wrapper) inside ``begin_step()``; the loop takes
        frames from its frame source, moves with ``env.unwrapped.move()`` and reads the
        robot's encoder with ``env.unwrapped.encoder_deg()``. ``d_target_px``: target D, px;
        ``p_target_px``: target tip (col, row), px; ``side``: +1 / -1 when the bend must lean
        towards / away from the camera, 0 when either will do.

        Each iteration: stop (pose lost, converged, out of iterations), or take the errors
        from the last valid pose, choose the rotation's sign from the bend side
        (:meth:`_steer_to_side`), ask the fuzzy controller, size the command (the side probe,
        the backlash compensation: :meth:`_command`), move, and perceive the result (which
        may flip the sign: :meth:`_observe`).
        """
        run = self._start(env, d_target_px, p_target_px, side)
        reason = REASON_MAX_ITERATIONS
        while True:
            stop = self._stop(run)
            if stop is not None:
                reason = stop
                break
            e_rot, e_trans_px = run.errors(run.last_valid)
            e_trans_cm = e_trans_px / run.px_per_cm
            e_rot, probing = self._steer_to_side(run, e_rot)
            fuzzy = self.controller(e_trans_cm, e_rot)
            translation, rotation = self._command(run, fuzzy, probing)
            base = run.base
            move_time = base.move(translation, rotation, overhead_s=run.cfg.iteration_overhead_s)
            run.estimator.moved(base.encoder_deg())
            run.totals += (translation, rotation, abs(rotation))
            after = self._perceive(run.frames)
            sign = run.sign
            flipped = self._observe(run, after, fuzzy)
            truth = run.frames.frame()  # ground truth where the source has it (NaN otherwise)
            yield CorrectionStep(
                iteration=run.iteration,
                e_trans_px=e_trans_px,
                e_trans_cm=e_trans_cm,
                e_rot_deg=e_rot,
                d_current_px=run.last_valid.bend_offset_px,
                tip_px=run.last_valid.tip_px,
                fuzzy=fuzzy,
                translation_mm=translation,
                rotation_deg=rotation,
                rotation_sign=sign,
                flipped=flipped,
                pose_after=after,
                true_tip_px=np.asarray(getattr(truth, "tip_px", (math.nan,) * 2), float),
                true_bend_offset_px=float(getattr(truth, "bend_offset_px", math.nan)),
                move_time_s=move_time,
                sim_time_s=base.sim_time_s,
                encoder_deg=base.encoder_deg(),
                side_estimate=run.side_now(),
            )
            run.iteration += 1
            if after.ok:
                run.last_valid = after
        return self._summary(run, reason)

    # --- the named steps of iterate --------------------------------------------------------

    def _start(self, env, d_target_px: float, p_target_px: np.ndarray, side: int) -> _Run:
        """The correction's fixed quantities and its state before the first move."""
        cfg = self.config
        if side not in (-1, 0, 1):
            raise ConfigError(f"correction side must be -1, 0 or +1, got {side!r}")
        base = env.unwrapped
        if self.pose_source is None:
            # the entry read per frame: an env on an anatomy family moves it at every reset
            self.pose_source = VisionPoseSource(lambda: base.camera.to_px(base.phantom.entry_point))
        mm_per_px = base.camera.spec.mm_per_px
        catheter = base.config.catheter
        estimator = BendSideEstimator(
            catheter.backlash_deg if cfg.encoder_backlash_deg is None else cfg.encoder_backlash_deg,
            catheter.rotation_lag if cfg.encoder_lag is None else cfg.encoder_lag,
            min_span_deg=cfg.side_min_span_deg,
            window=cfg.side_window,
        )
        run = _Run(
            cfg=cfg,
            base=base,
            frames=self._frame_source(base),
            estimator=estimator,
            d_target=float(d_target_px),
            p_target=np.asarray(p_target_px, float),
            d_max=cfg.d_max_px or catheter.max_offset_mm / mm_per_px,
            px_per_cm=cfg.px_per_cm or 10.0 / mm_per_px,
            side=side,
            start_time=base.sim_time_s,
            encoder_start=base.encoder_deg(),
            sign=cfg.initial_rotation_sign,
        )
        estimator.start(run.encoder_start)
        reading = self._perceive(run.frames)
        run.last_valid = reading if reading.ok else None
        if reading.ok:
            estimator.observe(reading.bend_offset_px)
        run.streak = run.fails = 0 if reading.ok else 1
        return run

    def _stop(self, run: _Run) -> str | None:
        """Why the loop ends before its next move (pose lost, converged on the wanted side,
        out of iterations), or None to go on."""
        cfg = run.cfg
        if run.last_valid is None or run.streak >= cfg.max_perception_failures:
            return REASON_PERCEPTION
        e_rot, e_trans_px = run.errors(run.last_valid)
        on_side = run.side == 0 or run.side_now() == run.side
        if (
            on_side
            and abs(e_rot) <= cfg.eps_rot_deg
            and abs(e_trans_px) / run.px_per_cm <= cfg.eps_trans_cm
        ):
            return REASON_CONVERGED
        if run.iteration >= cfg.max_iterations:
            return REASON_MAX_ITERATIONS
        return None

    def _steer_to_side(self, run: _Run, e_rot: float) -> tuple[float, bool]:
        """Side estimation: (rotation error to act on, whether the side is still unknown).

        With a wanted side and the encoder fit of D(θ) (:class:`BendSideEstimator`), the fit
        sets the rotation's sign; on the wrong side the error becomes the angle to turn
        through the in-plane pose. Without a fit yet, the next move is a probe."""
        side = run.side
        on_side = side == 0 or run.side_now() == side
        fit = run.estimator.fit() if side else None
        probing = side != 0 and fit is None
        if side and fit is not None and not on_side:
            # the wrong side (or the image plane): turn through the in-plane pose by the
            # angular error, which has the rotation's sign in it
            theta_t = side * math.degrees(math.acos(max(-1.0, min(1.0, run.d_target / fit[1]))))
            e_rot = _wrap_deg(theta_t - fit[0])
            run.sign = 1
        elif side and fit is not None:
            run.sign = -side  # on the right side, dD/dθ = -A sin θ has the sign -side
        return e_rot, probing

    def _command(self, run: _Run, fuzzy: Any, probing: bool) -> tuple[float, float]:
        """The move (translation mm, rotation deg) for the fuzzy output: the sign applied, a
        side probe at least ``side_probe_deg``, and the backlash compensation on reversals."""
        cfg = run.cfg
        translation = float(fuzzy.translation_mm)
        rotation = run.sign * float(fuzzy.rotation_deg)
        if probing and abs(rotation) < cfg.side_probe_deg:
            # the side is not known yet: a turn big enough to tell it from the encoder
            rotation = math.copysign(cfg.side_probe_deg, rotation or run.sign)
        if rotation != 0.0:
            # backlash: a reversal of the base rotation first takes up the play
            if run.last_direction and math.copysign(1.0, rotation) != run.last_direction:
                rotation += math.copysign(cfg.backlash_comp_deg, rotation)
            run.last_direction = math.copysign(1.0, rotation)
        return translation, rotation

    def _observe(self, run: _Run, after: PoseReading, fuzzy: Any) -> bool:
        """Take in the pose after a move; returns whether sign probing flipped the sign.

        Sign probing: D moved against the commanded direction, so the sign was wrong. (With a
        wanted side, the encoder fit sets the sign instead.) A failed perception counts
        towards ``max_perception_failures``; the loop acts on the last valid pose meanwhile."""
        if not after.ok:
            run.streak += 1
            run.fails += 1
            return False
        run.estimator.observe(after.bend_offset_px)
        moved = after.bend_offset_px - run.last_valid.bend_offset_px
        wanted = math.copysign(1.0, float(fuzzy.rotation_deg))
        flipped = False
        if not run.side and fuzzy.rotation_deg != 0.0 and moved * wanted < -run.cfg.probe_tol_px:
            run.sign, flipped = -run.sign, True
            run.flips += 1
        run.streak = 0
        return flipped

    def _summary(self, run: _Run, reason: str) -> CorrectionSummary:
        last_valid, base = run.last_valid, run.base
        e_rot, e_trans_px = run.errors(last_valid) if last_valid is not None else (math.nan,) * 2
        return CorrectionSummary(
            success=reason == REASON_CONVERGED,
            reason=reason,
            iterations=run.iteration,
            e_trans_px=e_trans_px,
            e_trans_cm=e_trans_px / run.px_per_cm,
            e_rot_deg=e_rot,
            d_target_px=run.d_target,
            p_target_px=(float(run.p_target[0]), float(run.p_target[1])),
            final_pose=(last_valid or PoseReading(ok=False)).as_dict(),
            flips=run.flips,
            translation_mm=float(run.totals[0]),
            rotation_deg=float(run.totals[1]),
            rotation_abs_deg=float(run.totals[2]),
            duration_s=base.sim_time_s - run.start_time,
            perception_failures=run.fails,
            side=run.side,
            side_final=run.side_now(),
            encoder_start_deg=run.encoder_start,
            encoder_final_deg=base.encoder_deg(),
        )

    def _perceive(self, frames: FrameSource) -> PoseReading:
        """The pose in the current frame; on failure, up to ``reacquire`` fresh frames of the
        same state (the paper's "short pause and reacquisition"), while the source has them."""
        reading = self.pose_source(frames.frame())
        for _ in range(self.config.reacquire):
            if reading.ok:
                break
            fresh = frames.reacquire()
            if fresh is None:
                break
            reading = self.pose_source(fresh)
        return reading
