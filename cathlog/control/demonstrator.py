"""The scripted demonstrator: push forward between junctions, let the expert correct at each.

GAIL needs expert demonstrations in the env's own action space. The demonstrator is a simple
push-forward policy wrapped in :class:`~cathlog.control.eil.ExpertInTheLoop`: between
junctions it pushes, stopping ``approach_mm`` before the next branch point so that the tip
ends inside the env's bifurcation zone; there the expert designates the pose that enters the
right daughter and the fuzzy loop reaches it (one transition, ``source = "fuzzy"``); with no
junction ahead it pushes the remaining distance to the target.

Between junctions it plays an operator who knows the anatomy: it reads the route and the
tip's arc length from the simulator (privileged, as :class:`~cathlog.control.policies.
HeuristicPolicy`); the observations it is recorded with are the env's (image-derived by
default), and at junctions the expert and the loop see only images (the vision pose source).
After a wrong turn (the tip off the route, which the correction makes rare) it pulls back to
before the junction, where the expert corrects again (``EILConfig.max_attempts = 2``). A tip
caught in a steep ostium is pushed gently until the whole bend is inside the branch
(:func:`~cathlog.control.policies.gentle_push`), as an operator would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cathlog.control.correction import CorrectionConfig, CorrectionLoop
from cathlog.control.eil import EILConfig, ExpertInTheLoop, JunctionDetector, zone_junction
from cathlog.control.expert import Expert, OracleConfig, OracleExpert
from cathlog.control.policies import gentle_push, route_exit_mm
from cathlog.control.pose_source import make_pose_source


@dataclass(frozen=True)
class DemonstratorConfig:
    """The push-forward policy's distances (mm)."""

    approach_mm: float = 6.0  # stop this far before a branch point (inside the 10 mm zone)
    slip_guess: float = 0.9  # expected fraction of a push that reaches the tip (calibration)
    overshoot_mm: float = 2.0  # when pushing through an uncorrected junction, go this far past
    backoff_mm: float = 4.0  # after a wrong turn, pull back to this far before the junction


class PushForwardPolicy:
    """Push towards the next junction or the target, in the env's normalised action space.

    ``env`` is (or wraps) a BifurcationNavEnv. Distances come from the simulator (the route,
    the tip's arc): the demonstrator plays an operator who knows the anatomy; the expert and
    the correction loop at the junctions see only images.
    """

    def __init__(self, env, config: DemonstratorConfig | None = None):
        self.env = env.unwrapped
        self.config = config or DemonstratorConfig()

    def reset(self) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        env, c = self.env, self.config
        sim, phantom = env.sim, env.phantom
        vessel, arc = sim.tip_vessel, sim.tip_arc
        target = phantom.target
        exit_arc = route_exit_mm(env)
        if vessel not in phantom.route():
            # a wrong turn: back to before the junction, where the expert corrects again
            push = -(arc + c.backoff_mm)
        elif exit_arc is not None and arc > exit_arc:
            # past the junction where the route leaves this vessel (it stayed, or slipped out
            # of a steep ostium): back to before it
            push = -(arc - exit_arc + c.backoff_mm)
        else:
            ahead = env.next_branch_mm()
            if vessel == target.vessel and not arc + ahead < target.arc_mm:
                return self._reach_target()  # the target before any junction: go there
            elif ahead <= env.config.bifurcation_zone_mm:
                # at a junction and the expert did not take over: cross it as we are
                push = ahead + c.overshoot_mm
            elif math.isfinite(ahead):
                push = ahead - c.approach_mm
            else:
                push = env.config.max_translation_mm
            push = gentle_push(env, push)  # a tip caught in a steep ostium is pushed gently
        return _action(push / c.slip_guess / env.config.max_translation_mm)

    def _reach_target(self) -> np.ndarray:
        """The push (and, if the bend keeps the tip off the target, the bend rotation) that
        brings the bent tip closest to the target point, from the simulator's tip model: the
        tip sits beside the centerline, so pushing to the target's arc is not always enough."""
        env, c = self.env, self.config
        sim = env.sim
        goal = env.phantom.target_point
        pushes = np.arange(-6.0, env.config.max_translation_mm * c.slip_guess, 0.25)

        def best_push(theta: float) -> tuple[float, float]:
            dist = [
                float(np.linalg.norm(sim.pose_at(sim.state.depth + p, theta).tip - goal))
                for p in pushes
            ]
            k = int(np.argmin(dist))
            return dist[k], float(pushes[k])

        tolerance = env.phantom.target.tolerance_mm
        dist, push = best_push(sim.state.tip_angle)
        rotation = 0.0
        if dist > 0.75 * tolerance and sim.engaged_mm() is None:  # turning would unhook it
            for turn in np.radians([-90.0, 90.0, 180.0]):
                d, p = best_push(sim.state.tip_angle + turn)
                if d < dist:
                    # the base turns through the dead band and the tip follows it with a lag
                    dist, push = d, p
                    play = sim.config.backlash_deg / 2.0
                    rotation = np.degrees(turn) / sim.config.rotation_lag + np.sign(turn) * play
        cfg = env.config
        if push > 0:
            push = gentle_push(env, push)
        return _action(
            push / c.slip_guess / cfg.max_translation_mm, rotation / cfg.max_rotation_deg
        )


def make_demonstrator(
    env,
    *,
    expert: Expert | None = None,
    pose_source: str = "vision",
    correction: CorrectionConfig | None = None,
    eil: EILConfig | None = None,
    oracle: OracleConfig | None = None,
    config: DemonstratorConfig | None = None,
    detect: JunctionDetector = zone_junction,
) -> tuple[ExpertInTheLoop, PushForwardPolicy]:
    """The demonstrator for ``env``: (the env wrapped in ExpertInTheLoop, the policy to run in it).

    ``pose_source``: "vision" (default) or "truth", for the correction loop and the oracle's
    ExtractPose(I_expert). ``expert``: default an :class:`OracleExpert` with ``oracle``.
    ``detect``: the junction detector; default :func:`~cathlog.control.eil.zone_junction`
    (the simulator's zone: the policy stops there, so the two agree; the env's image-based
    ``info["at_bifurcation"]`` misses some junctions, see :func:`~cathlog.control.eil.
    info_junction`).
    """
    loop_source = make_pose_source(pose_source, env)
    if expert is None:
        # the expert's ExtractPose(I_expert) gets its own source: I_expert is not the live view
        extra = {"track": False} if pose_source == "vision" else {}
        expert_source = make_pose_source(pose_source, env, **extra)
        expert = OracleExpert(oracle, pose_source=expert_source)
    loop = CorrectionLoop(correction, pose_source=loop_source)
    wrapped = ExpertInTheLoop(
        env, expert, loop=loop, config=eil or EILConfig(max_attempts=2), detect=detect
    )
    return wrapped, PushForwardPolicy(env, config)


def _action(translation: float, rotation: float = 0.0) -> np.ndarray:
    return np.clip(np.array([translation, rotation], dtype=np.float32), -1.0, 1.0)
