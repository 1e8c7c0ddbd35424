"""Experts: who designates the target pose ``(D_target, P_target)`` at a bifurcation.

Every expert answers :meth:`Expert.target` for a :class:`Junction` with an
:class:`ExpertTarget` (or None to let the policy act). Three are provided:

* :class:`OracleExpert` (default), scripted and privileged: it knows the phantom, builds the
  catheter pose that enters the route's daughter (a copy of the catheter with the tip just
  before the junction and the bend turned as :func:`~cathlog.control.policies.plan_bend`
  says), renders it with the env's camera as the expert pose image I_expert, and extracts
  ``(D_target, P_target)`` from that image with the pose source, as Algorithm 1 does with
  ExtractPose(I_expert). Noise and bias (px) model an imperfect expert.
* :class:`ReplayExpert` plays back targets recorded earlier, keyed by (episode, junction)
  (from MCAP recordings: :func:`cathlog.record.expert_replay.replay_expert`).
* :class:`~cathlog.control.human.HumanExpert` asks a person at a terminal.

Why the oracle prefers mirror-proof poses: one camera view cannot tell the bend tilted by +θ
from -θ (same D), so the correction loop may settle on either. The oracle therefore picks the
θ whose worse of (θ, -θ) still enters the right daughter, falling back to the plain best θ
(``ExpertTarget.meta["mirror_safe"] = False``) where no such pose exists; there it says on
which side of the image plane the bend must lean (``ExpertTarget.side``), and the correction
loop turns to that side with the help of the robot's encoder.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from cathlog.control.policies import junction_margin, junctions_ahead, plan_bend
from cathlog.control.pose_source import PoseSource, make_pose_source
from cathlog.errors import ConfigError
from cathlog.sim.camera import Frame
from cathlog.sim.catheter import CatheterSim, CatheterState, Segment


@dataclass(frozen=True)
class Junction:
    """A bifurcation ahead of the tip, as the detector saw it."""

    key: str  # stable within an episode, e.g. "aorta@27.2mm" (the sim's branch-event spelling)
    vessel: str  # the vessel the tip is in ("" when unknown, e.g. from the image alone)
    arc_mm: float  # the branch point's arc on that vessel, mm (NaN when unknown)
    point_px: tuple[float, float]  # the branch point in the image, px (col, row)


@dataclass(frozen=True, eq=False)
class ExpertTarget:
    """An expert's target pose at a junction, in image px."""

    junction: str  # Junction.key it was designated for
    d_target_px: float  # signed bend offset D to reach, px
    p_target_px: np.ndarray  # (2,) tip pixel to reach, (col, row)
    daughter: str = ""  # vessel the expert means to enter (the parent's id: stay), "" unknown
    push_mm: float = 0.0  # after reaching the pose, push this far to cross the junction, mm
    source: str = ""  # "oracle", "replay" or "human"
    image: np.ndarray | None = None  # I_expert, (H, W) uint8 (recorded as an attachment)
    meta: dict[str, Any] = field(default_factory=dict)  # expert-specific extras (plain values)
    # the side of the image plane the bend must lean to (towards the branch): +1 towards the
    # camera, -1 away, 0 either (a mirror-proof pose, or unknown); the loop turns to it
    side: int = 0

    def to_dict(self) -> dict[str, Any]:
        """Everything but the image, as plain values (the replay expert reads this back)."""
        return {
            "junction": self.junction,
            "d_target_px": float(self.d_target_px),
            "p_target_px": [float(v) for v in self.p_target_px],
            "daughter": self.daughter,
            "push_mm": float(self.push_mm),
            "source": self.source,
            "meta": dict(self.meta),
            "side": int(self.side),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ExpertTarget:
        return cls(
            junction=str(d["junction"]),
            d_target_px=float(d["d_target_px"]),
            p_target_px=np.asarray(d["p_target_px"], float),
            daughter=str(d.get("daughter", "")),
            push_mm=float(d.get("push_mm", 0.0)),
            source=str(d.get("source", "")),
            meta=dict(d.get("meta", {})),
            side=int(d.get("side", 0)),
        )


class Expert:
    """The interface: ``reset(episode)`` per episode, ``target(env, junction)`` per junction.

    ``watch(step)`` and ``finish(record)`` let an expert follow a correction it asked for
    (each :class:`~cathlog.control.correction.CorrectionStep`, then the wrapper's correction
    record); they do nothing by default.
    """

    name = "expert"

    def reset(self, episode: int) -> None:
        self.episode = episode

    def target(self, env, junction: Junction) -> ExpertTarget | None:
        raise NotImplementedError

    def watch(self, step) -> None:
        pass

    def finish(self, record: dict[str, Any]) -> None:
        pass


# --- rendering a designated pose -----------------------------------------------------------------


def ghost_catheter(sim: CatheterSim, depth_mm: float, theta_rad: float) -> CatheterSim:
    """A copy of ``sim`` with the catheter inserted ``depth_mm`` along its path (beyond the tip:
    along the tip's vessel) and the bend at orientation θ; ``sim`` itself is unchanged."""
    ghost = CatheterSim(sim.phantom, sim.config)
    segments = [replace(s) for s in sim.state.segments]
    while len(segments) > 1 and segments[-1].path_start > depth_mm:
        segments.pop()  # pulled back out of a daughter: retrace, as the sim does
    ghost.state = CatheterState(
        segments=segments or [Segment(sim.phantom.root, 0.0)],
        depth=max(sim.config.bend_length_mm, depth_mm),
        base_angle=theta_rad,
        tip_angle=theta_rad,
    )
    return ghost


def render_pose(env, depth_mm: float, theta_rad: float, rng: np.random.Generator) -> Frame:
    """The env's camera frame of the catheter at ``depth_mm`` (mm) with bend θ (rad)."""
    base = env.unwrapped
    return base.camera.render(ghost_catheter(base.sim, depth_mm, theta_rad), rng)


# --- the scripted oracle --------------------------------------------------------------------------


@dataclass(frozen=True)
class OracleConfig:
    """Where the oracle puts the target pose, and how imperfect it is (px are image px)."""

    clearance_mm: float = 2.0  # target tip this far before the branch point, mm
    past_mm: float = 2.0  # then push to this far beyond it (push_mm = clearance + past), mm
    mirror_safe: bool = True  # prefer a θ whose mirror image -θ enters the daughter too
    # ... by at least this margin both ways (cosine units; the junction noise makes the
    # difference of two ways' agreements vary with a std of about 0.04)
    mirror_margin: float = 0.1
    # decline (the policy acts) while the branch point is farther ahead than this, mm: a
    # detection from the image can fire early, and the pose is only set up at the junction
    max_ahead_mm: float = 12.0
    d_noise_px: float = 0.0  # std of the noise added to D_target, px
    d_bias_px: float = 0.0  # bias added to D_target, px
    p_noise_px: float = 0.0  # std of the noise added to each coordinate of P_target, px
    p_bias_px: tuple[float, float] = (0.0, 0.0)  # bias added to P_target (col, row), px

    def __post_init__(self) -> None:
        for name in ("clearance_mm", "past_mm", "d_noise_px", "p_noise_px"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"oracle.{name} must be >= 0, got {getattr(self, name)}")


class OracleExpert(Expert):
    """The scripted expert that knows the phantom (see the module docstring).

    Args:
        config: target placement and noise.
        pose_source: ExtractPose for I_expert; None: the vision pipeline of the env.
        rng: noise and I_expert's rendering; None: spawned from the episode's seed at its
            first junction (``env.spawn_rng()``, which draws nothing from the env's streams),
            so an episode's targets follow from its seed.
    """

    name = "oracle"

    def __init__(
        self,
        config: OracleConfig | None = None,
        *,
        pose_source: PoseSource | None = None,
        rng: np.random.Generator | None = None,
    ):
        self.config = config or OracleConfig()
        self.pose_source = pose_source
        self._given_rng = rng
        self._rng = rng
        self.episode = 0

    def reset(self, episode: int) -> None:
        self.episode = episode
        self._rng = self._given_rng

    def plan(self, env, junction: Junction) -> tuple[float, str | None, bool] | None:
        """(θ rad, child to enter or None to stay, mirror-safe) for ``junction``; None when
        the junction is not ahead of the tip on the route."""
        base = env.unwrapped
        sim = base.sim
        decisions = [
            d
            for d in junctions_ahead(base, sim.tip_vessel, sim.tip_arc, junction.arc_mm + 1e-6)
            if abs(d[0] - junction.arc_mm) < 1e-6
        ]
        if not decisions:
            return None
        enter = decisions[0][1]
        if self.config.mirror_safe:

            def both(b: float, child: str | None, theta: float) -> float:
                return min(
                    junction_margin(base, b, child, theta), junction_margin(base, b, child, -theta)
                )

            theta, _ = plan_bend(base, decisions, margin=both)
            if both(decisions[0][0], enter, theta) > self.config.mirror_margin:
                return theta, enter, True
        theta, _ = plan_bend(base, decisions)
        return theta, enter, False

    def target(self, env, junction: Junction) -> ExpertTarget | None:
        base = env.unwrapped
        sim, phantom = base.sim, base.phantom
        if sim.tip_vessel not in phantom.route() or not math.isfinite(junction.arc_mm):
            return None  # off the route (or a junction it cannot place): not this expert's job
        c = self.config
        if junction.arc_mm - sim.tip_arc > c.max_ahead_mm:
            return None
        if self._rng is None:  # spawned, not drawn: the physics stream stays the env's alone
            self._rng = base.spawn_rng()
        if self.pose_source is None:
            self.pose_source = make_pose_source("vision", base, track=False)
        planned = self.plan(base, junction)
        if planned is None:
            return None
        theta, enter, safe = planned
        depth = sim.state.depth + (junction.arc_mm - c.clearance_mm - sim.tip_arc)
        frame = render_pose(base, depth, theta, self._rng)
        reading = self.pose_source(frame)
        if not reading.ok:  # ExtractPose failed on I_expert: use the ghost's drawn pose
            reading_tip, reading_d = np.asarray(frame.tip_px, float), float(frame.bend_offset_px)
        else:
            reading_tip, reading_d = reading.tip_px, reading.bend_offset_px
        noise = self._rng.standard_normal(3)
        d_target = reading_d + c.d_bias_px + c.d_noise_px * noise[0]
        p_target = reading_tip + np.asarray(c.p_bias_px, float) + c.p_noise_px * noise[1:]
        return ExpertTarget(
            side=0 if safe else bend_side(theta),
            junction=junction.key,
            d_target_px=float(d_target),
            p_target_px=np.asarray(p_target, float),
            daughter=enter or sim.tip_vessel,
            push_mm=c.clearance_mm + c.past_mm,
            source=self.name,
            image=frame.image,
            meta={
                "theta_deg": math.degrees(theta),
                "mirror_safe": safe,
                "extracted": bool(reading.ok),
                "true_d_px": float(frame.bend_offset_px),
                "true_tip_px": [float(v) for v in frame.tip_px],
                "depth_mm": float(depth),
            },
        )


def bend_side(theta_rad: float, deadzone_deg: float = 10.0) -> int:
    """The side of the image plane a bend at θ leans to: +1 towards the camera (sin θ > 0),
    -1 away, 0 within ``deadzone_deg`` of the plane (where the mirror pose is the same)."""
    s = math.sin(theta_rad)
    return 0 if abs(s) <= math.sin(math.radians(deadzone_deg)) else (1 if s > 0 else -1)


# --- replaying recorded corrections ---------------------------------------------------------------


class ReplayExpert(Expert):
    """Plays back targets recorded earlier, keyed by (episode, junction key).

    ``records``: a plain sequence, each either a mapping with ``"episode"`` and ``"target"``
    (an :meth:`ExpertTarget.to_dict`, as in the wrapper's ``info["correction"]``), a flat
    mapping with ``"episode"`` and the target's keys, or an ``(episode, ExpertTarget)`` pair.
    A junction with no record gets ``fallback``'s answer (None: the policy acts).
    """

    name = "replay"

    def __init__(self, records: Sequence[Any], *, fallback: Expert | None = None):
        self._targets: dict[tuple[int, str], ExpertTarget] = {}
        for record in records:
            episode, target = _parse_record(record)
            self._targets[(episode, target.junction)] = target
        self.fallback = fallback
        self.episode = 0

    def __len__(self) -> int:
        return len(self._targets)

    def reset(self, episode: int) -> None:
        self.episode = episode
        if self.fallback is not None:
            self.fallback.reset(episode)

    def target(self, env, junction: Junction) -> ExpertTarget | None:
        found = self._targets.get((self.episode, junction.key))
        if found is not None:
            return replace(found, source=self.name, image=None)
        return self.fallback.target(env, junction) if self.fallback is not None else None


def _parse_record(record: Any) -> tuple[int, ExpertTarget]:
    if isinstance(record, tuple) and len(record) == 2:
        episode, target = record
        if not isinstance(target, ExpertTarget):
            target = ExpertTarget.from_dict(target)
        return int(episode), target
    if isinstance(record, Mapping) and "episode" in record:
        inner = record.get("target", record)
        if isinstance(inner, ExpertTarget):
            return int(record["episode"]), inner
        try:
            return int(record["episode"]), ExpertTarget.from_dict(inner)
        except KeyError as err:
            raise ConfigError(
                f"replay record lacks {err}; expected the keys of ExpertTarget.to_dict() "
                "(junction, d_target_px, p_target_px), flat or under 'target'"
            ) from None
    raise ConfigError(
        f"replay record {record!r:.80}: expected a mapping with 'episode' and 'target' "
        "(the wrapper's info['correction']) or an (episode, ExpertTarget) pair"
    )
