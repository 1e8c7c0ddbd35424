"""``MeasureCrossings``: the deviation from the expert's pose at every junction crossing.

The paper's "Avg. Error (px)" is the deviation of the catheter from the pose the expert
designates at a bifurcation (translation + rotation). An expert correction records its own
final error, but a plain policy (TD3, SAC, SAC-GAIL) never asks the expert. This wrapper asks
the scripted oracle *without acting*: whenever the tip crosses a branch point (the env's
``info["branch_events"]``: ``"vessel@ARCmm->daughter"``), it computes the pose the
:class:`~cathlog.control.expert.OracleExpert` would have designated there
(``OracleExpert.target``: ``d_target_px``, ``p_target_px``) and the tip pose's deviation from
it, with the correction loop's own error functions
(:func:`~cathlog.control.correction.translation_error_px`,
:func:`~cathlog.control.correction.rotation_error_deg`). Every algorithm, corrected or not, is
measured the same way, so the errors of an EIL run and of a plain SAC run compare.

**Which pose is compared** (``CrossingConfig.compare_at``):

* ``"designated"`` (default): the tip pose when the tip passed the point the expert designates,
  ``designated_mm`` before the branch point (the oracle's ``clearance_mm``, 2 mm), with the bend
  orientation the catheter crossed with (the robot rotates, then pushes, so the orientation of
  the step's end is the one it crossed with). This is the pose an expert correction ends at
  before its entry push, so a correction that converged measures about its own final error.
* ``"last_state"``: the last state observed before the crossing, i.e. the state the crossing
  step started from (for a corrected step: before the correction, so it measures what the
  policy left the expert to correct).

**Whose pose.** ``pose="truth"`` (default) compares the simulator's true tip pose with the
oracle's ground-truth target (the oracle's pose source is the renderer's truth): the measure is
free of perception noise. ``pose="vision"`` extracts both from rendered frames with the vision
pipeline, as Algorithm 1 does (about 4 ms more per crossing).

**Cost.** The oracle plans the bend over 72 orientations (tens of ms); with ground-truth
poses and a noise-free oracle the designated pose depends on the junction alone (a tree has
one path to each junction), so it is computed once per junction and phantom and reused
(``CrossingConfig.cache``); a crossing then costs the pose comparison only. See
``benchmarks/bench_crossing.py``.

**Side effects: none.** The oracle is queried on the catheter state just before the junction,
rebuilt from the path (the segments up to the junction's vessel): the simulator's state is
swapped for it during the query and restored exactly afterwards. The oracle renders I_expert
with a generator of its own, seeded from ``CrossingConfig.seed`` and the episode's reset seed;
nothing draws from the env's ``np_random`` or the camera's stream, so adding the wrapper never
changes a run's physics, observations or rewards.

A crossing off the route (the tip already in a wrong vessel) has no designated pose: the oracle
declines, and the crossing is counted but not measured. Each measured crossing is one plain
dict in ``info["bifurcation_crossings"]`` (see :func:`crossing_record`); the recorder
(:class:`~cathlog.record.wrapper.RecordEpisodes`) writes them into the episode summary's
``bifurcation_errors``. Add it with one line, outside any expert-correction wrapper::

    env = MeasureCrossings(env)          # or MeasureCrossings(env, CrossingConfig(...))
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from cathlog import constants as K
from cathlog.control.correction import rotation_error_deg, translation_error_px
from cathlog.control.expert import ExpertTarget, Junction, OracleConfig, OracleExpert
from cathlog.control.pose_source import PoseReading, ground_truth_pose, make_pose_source
from cathlog.errors import ConfigError
from cathlog.sim.catheter import CatheterState, TipPose

INFO_CROSSINGS = K.INFO_CROSSINGS
COMPARE_AT = ("designated", "last_state")
POSES = ("truth", "vision")


@dataclass(frozen=True)
class CrossingConfig:
    """How the deviation from the expert pose is measured at each junction crossing."""

    # which tip pose is compared: "designated" (at the expert's point before the branch) or
    # "last_state" (the state the crossing step started from); see the module docstring
    compare_at: Literal["designated", "last_state"] = "designated"
    # the designated point's distance before the branch point, mm; None: the oracle's
    # clearance_mm (where an expert correction sets the pose up)
    designated_mm: float | None = None
    # "truth": simulator poses (no perception noise); "vision": poses extracted from frames
    pose: Literal["truth", "vision"] = "truth"
    # the rotation error's mapping, as CorrectionConfig.rot_mapping ("linear" or "arccos")
    rot_mapping: Literal["linear", "arccos"] = "linear"
    # the translation error, as CorrectionConfig.trans_error ("euclidean" or "axial")
    trans_error: Literal["euclidean", "axial"] = "euclidean"
    # seeds the oracle's own generator (with each episode's reset seed)
    seed: int = 0
    # reuse the designated pose of a junction (and phantom) once computed: exact where the
    # oracle is deterministic (pose="truth", no oracle noise), where it is not used
    cache: bool = True
    # where the oracle puts its pose (its clearance, noise, ...)
    oracle: OracleConfig = field(default_factory=OracleConfig)

    def __post_init__(self) -> None:
        if self.compare_at not in COMPARE_AT:
            raise ConfigError(
                f"crossing.compare_at must be one of {', '.join(COMPARE_AT)}, got "
                f"{self.compare_at!r} (--bifurcation-error)"
            )
        if self.pose not in POSES:
            raise ConfigError(f"crossing.pose must be one of {', '.join(POSES)}, got {self.pose!r}")
        if self.rot_mapping not in ("linear", "arccos"):
            raise ConfigError(
                f"crossing.rot_mapping must be 'linear' or 'arccos', got {self.rot_mapping!r}"
            )
        if self.trans_error not in ("euclidean", "axial"):
            raise ConfigError(
                f"crossing.trans_error must be 'euclidean' or 'axial', got {self.trans_error!r}"
            )
        if self.designated_mm is not None and not (
            math.isfinite(self.designated_mm) and self.designated_mm >= 0
        ):
            raise ConfigError(
                f"crossing.designated_mm must be a finite number >= 0 or None, got "
                f"{self.designated_mm}"
            )

    @property
    def cacheable(self) -> bool:
        """The designated pose depends on the junction alone: the path to a junction of a
        tree is unique, and without noise the oracle's plan and ground-truth pose are fixed."""
        o = self.oracle
        noise = o.d_noise_px or o.d_bias_px or o.p_noise_px or any(o.p_bias_px)
        return self.cache and self.pose == "truth" and not noise

    @property
    def before_mm(self) -> float:
        """The designated point's distance before the branch point, mm."""
        return self.oracle.clearance_mm if self.designated_mm is None else self.designated_mm


def parse_event(event: str) -> tuple[str, float, str] | None:
    """``"aorta@27.2mm->renal_l"`` -> ("aorta", 27.2, "renal_l"); None if not one."""
    head, sep, entered = event.partition("->")
    vessel, at, arc = head.rpartition("@")[0], "@" in head, head.rpartition("@")[2]
    if not (sep and at and arc.endswith("mm")):
        return None
    try:
        return vessel, float(arc[:-2]), entered
    except ValueError:
        return None


def _snapshot(state: CatheterState) -> CatheterState:
    """A copy of the catheter's state that later moves cannot change."""
    return replace(state, segments=[replace(s) for s in state.segments], events=[])


@contextmanager
def _swapped(sim, state: CatheterState) -> Iterator[None]:
    """The simulator in ``state`` for the duration; its own state and pose cache restored."""
    saved_state, saved_pose = sim.state, sim._pose
    sim.state, sim._pose = state, None
    try:
        yield
    finally:
        sim.state, sim._pose = saved_state, saved_pose


class MeasureCrossings(gym.Wrapper):
    """Measure the deviation from the oracle's pose at every junction crossing (see module).

    Args:
        env: a BifurcationNavEnv or a wrapper of one (e.g. :class:`ExpertInTheLoop`); wrap it
            *inside* :class:`~cathlog.record.wrapper.RecordEpisodes`.
        config: what is compared and how (:class:`CrossingConfig`).
    """

    def __init__(self, env: gym.Env, config: CrossingConfig | None = None):
        super().__init__(env)
        self.config = config or CrossingConfig()
        base = env.unwrapped
        if not hasattr(base, "sim") or not hasattr(base, "camera"):
            raise ConfigError(
                f"MeasureCrossings needs a cathlog BifurcationNavEnv underneath, got "
                f"{type(base).__name__}"
            )
        if self.config.pose == "vision":
            self._pose_source = make_pose_source("vision", base, track=False)
        else:
            self._pose_source = ground_truth_pose
        self._oracle = self._new_oracle(None, 0)
        self._before: CatheterState | None = None
        self._targets: dict[tuple, ExpertTarget | None] = {}  # see CrossingConfig.cache
        self.episode = -1
        self.unmeasured = 0  # crossings of this episode with no designated pose
        self.crossings: list[dict[str, Any]] = []  # this episode's measured crossings

    def _new_oracle(self, seed: int | None, episode: int) -> OracleExpert:
        # an episode's measures follow from its reset seed alone (or its index without one)
        key = [self.config.seed, 0 if seed is None else 1, episode if seed is None else seed]
        self._rng = np.random.default_rng(key)  # I_expert and, with pose="vision", our frames
        return OracleExpert(self.config.oracle, pose_source=self._pose_source, rng=self._rng)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.episode += 1
        self._oracle = self._new_oracle(seed, self.episode)
        self._oracle.reset(self.episode)
        self._before = _snapshot(self.env.unwrapped.sim.state)
        self.unmeasured = 0
        self.crossings = []
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        sim = self.env.unwrapped.sim
        measured = []
        for event in info.get("branch_events", ()):
            record = self._measure(event, info)
            if record is None:
                self.unmeasured += 1
            else:
                measured.append(record)
        if measured:
            info[INFO_CROSSINGS] = measured
            self.crossings.extend(measured)
        self._before = _snapshot(sim.state)
        return obs, reward, terminated, truncated, info

    # --- one crossing ----------------------------------------------------------------------
    def _measure(self, event: str, info: dict[str, Any]) -> dict[str, Any] | None:
        parsed = parse_event(event)
        if parsed is None or self._before is None:
            return None
        vessel, arc, entered = parsed
        base = self.env.unwrapped
        at = self._at_designated(base.sim, vessel, arc)
        if at is None:
            return None
        junction = self._junction(base, vessel, arc)
        target = self._target(base, junction, at)
        if target is None:
            return None
        if self.config.compare_at == "designated":
            compared = at
        else:
            compared = self._before
        with _swapped(base.sim, compared):
            reading = self._reading(base, base.sim.pose())
        return crossing_record(
            base,
            junction,
            target,
            reading,
            entered=entered,
            config=self.config,
            source=str(info.get(K.INFO_SOURCE, K.SOURCE_POLICY)),
        )

    def _target(self, base, junction: Junction, at: CatheterState) -> ExpertTarget | None:
        """The oracle's pose for ``junction``, asked with the catheter at ``at``."""
        key = (base.phantom.path, hash(base.phantom.source), junction.key)
        if self.config.cacheable and key in self._targets:
            return self._targets[key]
        with _swapped(base.sim, at):
            target = self._oracle.target(self.env, junction)
        if self.config.cacheable:
            self._targets[key] = target
        return target

    def _at_designated(self, sim, vessel: str, arc: float) -> CatheterState | None:
        """The state with the tip ``before_mm`` ahead of the branch point at ``arc`` of
        ``vessel`` on the path just taken, bent as the catheter crossed (None when the path
        no longer passes there: a correction that crossed and pulled back out)."""
        segments = sim.state.segments
        index = next((i for i, s in enumerate(segments) if s.vessel == vessel), None)
        if index is None:
            return None
        seg = segments[index]
        depth = seg.path_start + (arc - seg.s0) - self.config.before_mm
        # strictly before the branch point, so the oracle sees it ahead
        depth = min(depth, seg.path_start + (arc - seg.s0) - 1e-3)
        state = sim.state
        return replace(
            state,
            segments=[replace(s) for s in segments[: index + 1]],
            depth=max(sim.config.bend_length_mm, depth),
            events=[],
        )

    @staticmethod
    def _junction(base, vessel: str, arc: float) -> Junction:
        # snap to the branch table so the key is the branch events' exact spelling
        branches = base.phantom.branches.get(vessel, ())
        if branches:
            arc = min((b for b, _ in branches), key=lambda b: abs(b - arc))
        point = base.camera.to_px(base.phantom.vessels[vessel].point(arc))
        return Junction(f"{vessel}@{arc:.1f}mm", vessel, arc, (float(point[0]), float(point[1])))

    def _reading(self, base, pose: TipPose) -> PoseReading:
        """The compared pose in image terms (px; vectors x right, y up)."""
        if self.config.pose == "vision":
            frame = base.camera.render(base.sim, self._rng)
            reading = self._pose_source(frame)
            if reading.ok:
                return reading
        heading, shaft, offset_mm = pose.in_image()
        return PoseReading(
            ok=True,
            tip_px=np.asarray(base.camera.to_px(pose.tip), float),
            bend_offset_px=offset_mm / base.camera.spec.mm_per_px,
            heading=np.asarray(heading, float),
            shaft_dir=np.asarray(shaft, float),
        )


def crossing_record(
    base,
    junction: Junction,
    target: ExpertTarget,
    reading: PoseReading,
    *,
    entered: str,
    config: CrossingConfig,
    source: str,
) -> dict[str, Any]:
    """One measured crossing as plain values (px, mm, deg), the layout the recorder reads.

    ``e_trans_px`` is signed (+: the designated tip lies ahead); ``e_rot_px`` is
    ``D_target - D`` (the paper's e_rot), ``e_rot_deg`` the same through ``rot_mapping``.
    """
    mm_per_px = base.camera.spec.mm_per_px
    d_max = base.config.catheter.max_offset_mm / mm_per_px
    d_target = float(target.d_target_px)
    p_target = np.asarray(target.p_target_px, float)
    e_trans_px = translation_error_px(p_target, reading, config.trans_error)
    e_rot_deg = rotation_error_deg(d_target, reading.bend_offset_px, d_max, config.rot_mapping)
    return {
        "bifurcation": junction.key,
        "entered": entered,
        "daughter": target.daughter,
        "intended": bool(entered) and entered == target.daughter,
        "compare_at": config.compare_at,
        "source": source,
        "target": {"tip_px": [float(v) for v in p_target], "bend_offset_px": d_target},
        "actual": {
            "tip_px": [float(v) for v in reading.tip_px],
            "bend_offset_px": float(reading.bend_offset_px),
            "heading": [float(v) for v in reading.heading],
        },
        "e_trans_px": float(e_trans_px),
        "e_trans_mm": float(e_trans_px) * mm_per_px,
        "e_rot_px": d_target - float(reading.bend_offset_px),
        "e_rot_deg": float(e_rot_deg),
        "d_max_px": d_max,
    }
