"""``ExpertInTheLoop``: at a bifurcation, an expert's pose correction replaces the policy's step.

When the detector reports a junction ahead (by default the env's ``info["at_bifurcation"]``)
that was not corrected yet in this episode, the wrapper asks the expert for a target pose and,
instead of executing the policy's action, runs the fuzzy correction loop inside ONE env step:

    env.begin_step()
    CorrectionLoop: perceive -> errors -> fuzzy -> env.move(...)   (until converged / bounded)
    env.move(push_mm, 0)          # the expert's entry push, only after a converged loop
    env.end_step(executed_action) # the net normalised action of all the moves

**Entering the daughter.** The experts designate the pose *just before* the branch point (the
oracle: ``clearance_mm`` before it), where the bend's orientation can still be set without the
tip already committing to a branch; the junction is decided when the tip crosses the branch
point (the simulator picks the daughter that agrees best with the tip direction there). So the
step ends with a short straight push of ``ExpertTarget.push_mm`` (clearance + 2 mm for the
oracle) that carries the tip across it. A loop that failed does not push (unless
``push_on_failure``): the policy decides what to do with a catheter the expert could not
orient. ``info["correction"]["entered"]`` says where the tip went.

The transition's info carries ``is_intervention`` (True), ``policy_action`` (the proposed
action, not executed), ``source`` ("fuzzy") and ``correction`` (junction, target, summary,
per-iteration steps, ``entered``: the vessel the tip took at the junction, "" when it did
not cross it, and ``entered_intended``: that it is the expert's daughter); the expert pose
image I_expert is in ``info["expert_image"]`` (an attachment for the recorder). Policy steps
carry ``is_intervention`` False, ``policy_action`` = the action and ``source`` "policy".

The wrapper calls the *unwrapped* env's ``begin_step``/``move``/``end_step``, so it belongs
directly around the :class:`~cathlog.sim.env.BifurcationNavEnv` (or around wrappers that do
not change steps, such as Gymnasium's order enforcing); put observation wrappers outside it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from cathlog import constants as K
from cathlog.control.correction import CorrectionConfig, CorrectionLoop
from cathlog.control.expert import Expert, Junction, OracleExpert
from cathlog.control.policies import junction_margin, junctions_ahead
from cathlog.control.pose_source import PoseSource, make_pose_source
from cathlog.errors import ConfigError

# info keys of a correction transition (beside cathlog.constants' INFO_IS_INTERVENTION, ...)
INFO_CORRECTION = K.INFO_CORRECTION
INFO_EXPERT_IMAGE = K.INFO_EXPERT_IMAGE

JunctionDetector = Callable[[Any, dict], Junction | None]
# (env, junction, the policy's proposed action) -> True: let the policy's step run uncorrected
ProposalGate = Callable[[Any, Junction, np.ndarray], bool]


def _junction_ahead(base) -> Junction | None:
    """The next branch point of the tip's vessel, from the simulator (None when none)."""
    ahead = base.next_branch_mm()
    if not math.isfinite(ahead):
        return None
    vessel = base.sim.tip_vessel
    arc = base.sim.tip_arc + ahead
    # snap to the branch table so the key is exact (the branch events' spelling)
    arc = min((b for b, _ in base.phantom.branches[vessel]), key=lambda b: abs(b - arc))
    point = base.camera.to_px(base.phantom.vessels[vessel].point(arc))
    return Junction(f"{vessel}@{arc:.1f}mm", vessel, arc, (float(point[0]), float(point[1])))


def info_junction(env, info: dict) -> Junction | None:
    """Detected when the env's ``info["at_bifurcation"]`` says so (from the roadmap image in
    the env's image mode, from the simulator in privileged mode); the junction is then named
    by the simulator's next branch point ahead of the tip."""
    if not info.get(K.INFO_AT_BIFURCATION, False):
        return None
    return _junction_ahead(env.unwrapped)


def zone_junction(env, info: dict) -> Junction | None:
    """Privileged detection: the simulator's next branch point is within the env's
    ``bifurcation_zone_mm`` ahead of the tip (``info`` unused)."""
    base = env.unwrapped
    if not base.next_branch_mm() <= base.config.bifurcation_zone_mm:
        return None
    return _junction_ahead(base)


class WouldFail:
    """A selective expert (HG-DAgger, RLIF): it lets the policy's proposal run unless that
    step would carry the tip across ``junction`` into another way than the route's.

    The check is the simulator's own branch rule without its noise
    (:func:`~cathlog.control.policies.junction_margin`), applied to the pose the proposal
    would leave: the robot rotates first (the tip follows through the backlash,
    :meth:`~cathlog.sim.catheter.CatheterSim.preview_rotation`), then pushes (the mean slip).
    A proposal that stops short of the branch point is always let through (the policy may be
    setting the bend first; ``reach_tolerance_mm`` covers the slip's noise); one that crosses
    is accepted when the route's way beats every
    other by at least ``margin`` (cosine units; the junction noise has a std of 0.03). It
    reads the simulator and changes nothing. Junctions off the route (the tip in a wrong
    vessel already) are not this expert's: the proposal runs.
    """

    def __init__(self, margin: float = 0.05, reach_tolerance_mm: float = 1.0):
        self.margin, self.reach_tolerance_mm = margin, reach_tolerance_mm

    def __call__(self, env, junction: Junction, action: np.ndarray) -> bool:

        base = env.unwrapped
        sim, c = base.sim, base.config
        a = np.clip(np.asarray(action, dtype=float).reshape(-1), -1.0, 1.0)
        ahead = junction.arc_mm - sim.tip_arc
        push = float(a[0]) * c.max_translation_mm * sim.config.slip_factor
        if push < ahead - self.reach_tolerance_mm:
            return True
        if sim.tip_vessel not in base.phantom.route():
            return True
        decisions = [
            d
            for d in junctions_ahead(base, sim.tip_vessel, sim.tip_arc, junction.arc_mm + 1e-6)
            if abs(d[0] - junction.arc_mm) < 1e-6
        ]
        if not decisions:
            return True
        _, tip_angle = sim.preview_rotation(math.radians(float(a[1]) * c.max_rotation_deg))
        b, enter = decisions[0]
        return junction_margin(base, b, enter, tip_angle) >= self.margin


@dataclass(frozen=True)
class EILConfig:
    """What the wrapper does around the correction loop."""

    max_attempts: int = 1  # corrections per junction and episode (a failed one may retry)
    push_on_failure: bool = False  # push past the junction even when the loop did not converge

    def __post_init__(self) -> None:
        if self.max_attempts < 1:
            raise ConfigError(f"eil.max_attempts must be >= 1, got {self.max_attempts}")


def loop_config_sections(config: EILConfig, loop: CorrectionLoop) -> dict[str, Any]:
    """The expert loop's configs as recordings carry them (``eil``, ``correction``,
    ``fuzzy``): ``cathlog replay --mode actions`` re-executes a correction's moves with the
    loop's per-move overhead, and ``--mode correction`` rebuilds its fuzzy controller."""
    return {
        "eil": asdict(config),
        "correction": asdict(loop.config),
        "fuzzy": asdict(loop.controller.config),
    }


class ExpertInTheLoop(gym.Wrapper):
    """Expert pose correction at bifurcations (see the module docstring).

    Args:
        env: a BifurcationNavEnv (or a thin wrapper of one).
        expert: who designates the target (default: :class:`OracleExpert`).
        loop: the correction loop; default ``CorrectionLoop(correction, pose_source=...)``.
        config: attempts and pushing (:class:`EILConfig`).
        correction: the loop's thresholds, when ``loop`` is not given.
        detect: ``(env, last_info) -> Junction | None``; default :func:`info_junction`.
        pose_source: the loop's perception; default the vision pipeline.
        accept: ``(env, junction, proposed_action) -> bool``; when given, a detected
            junction is corrected only if it returns False for the policy's proposal (a
            selective expert, e.g. :class:`WouldFail`); None: every junction (the paper's).
    """

    def __init__(
        self,
        env: gym.Env,
        expert: Expert | None = None,
        *,
        loop: CorrectionLoop | None = None,
        config: EILConfig | None = None,
        correction: CorrectionConfig | None = None,
        detect: JunctionDetector | None = None,
        pose_source: PoseSource | None = None,
        accept: ProposalGate | None = None,
    ):
        super().__init__(env)
        self.accept = accept
        self.accepted = 0  # proposals at a detected junction the selective expert let run
        self.expert = expert or OracleExpert()
        if loop is None:
            loop = CorrectionLoop(
                correction, pose_source=pose_source or make_pose_source("vision", env)
            )
        self.loop = loop
        self.config = config or EILConfig()
        self.detect = detect or info_junction
        self.episode = -1
        self._attempts: dict[str, int] = {}
        self._last_info: dict = {}
        self.corrections: list[dict[str, Any]] = []  # this episode's correction records

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.episode += 1
        self.expert.reset(self.episode)
        self.loop.reset()  # its pose source and frame source start the episode afresh
        self._attempts = {}
        self.corrections = []
        self._last_info = info
        return obs, info

    def step(self, action):
        policy_action = np.asarray(action, dtype=np.float32).copy()
        target, junction = None, self.detect(self.env, self._last_info)
        if junction is not None and self._attempts.get(junction.key, 0) < self.config.max_attempts:
            if self.accept is not None and self.accept(self.env, junction, policy_action):
                self.accepted += 1
            else:
                target = self.expert.target(self.env, junction)
        if target is not None:
            self._attempts[junction.key] = self._attempts.get(junction.key, 0) + 1
        if target is None:
            obs, reward, terminated, truncated, info = self.env.step(action)
            info[K.INFO_IS_INTERVENTION] = False
            info[K.INFO_POLICY_ACTION] = policy_action
            info[K.INFO_SOURCE] = K.SOURCE_POLICY
        else:
            obs, reward, terminated, truncated, info = self._correct(junction, target)
            info[K.INFO_POLICY_ACTION] = policy_action
        self._last_info = info
        return obs, reward, terminated, truncated, info

    def _correct(self, junction: Junction, target):
        base = self.env.unwrapped
        c = base.config
        base.begin_step()
        result = self.loop.run(
            base,
            target.d_target_px,
            target.p_target_px,
            on_iteration=self.expert.watch,
            side=int(getattr(target, "side", 0)),
        )
        s = result.summary
        push = 0.0
        if target.push_mm > 0 and (s.success or self.config.push_on_failure):
            push = target.push_mm
            base.move(push, 0.0, overhead_s=self.loop.config.iteration_overhead_s)
        net = np.array([s.translation_mm + push, s.rotation_deg])
        executed = np.clip(net / (c.max_translation_mm, c.max_rotation_deg), -1.0, 1.0)
        obs, reward, terminated, truncated, info = base.end_step(executed.astype(np.float32))
        # the branch decision at this junction, if the tip crossed it ("" when it did not)
        crossings = [e for e in info.get("branch_events", []) if e.startswith(junction.key + "->")]
        entered = crossings[-1].split("->")[-1] if crossings else ""
        record = {
            "episode": self.episode,
            "junction": asdict(junction),
            "target": target.to_dict(),
            **result.to_dict(),
            "push_mm": push,
            "entered": entered,
            "entered_intended": bool(entered) and entered == target.daughter,
            "branch_events": list(info.get("branch_events", [])),
        }
        self.corrections.append(record)
        self.expert.finish(record)
        info[K.INFO_IS_INTERVENTION] = True
        info[K.INFO_SOURCE] = K.SOURCE_FUZZY
        info[INFO_CORRECTION] = record
        info[INFO_EXPERT_IMAGE] = target.image
        return obs, reward, terminated, truncated, info
