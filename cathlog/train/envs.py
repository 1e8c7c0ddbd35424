"""The training env stack, built in one place: :func:`make_train_env`.

From the inside out::

    BifurcationNavEnv(config.env)            the task (image observations by default)
    ExpertInTheLoop(detect=from episode 50)  EIL variants: the expert corrects at junctions
    MeasureCrossings                         the deviation from the expert pose at every
                                             junction crossing, every algorithm (recorded)
    RecordEpisodes(recorder)                 every step, correction and episode to MCAP
    TrainEpisodes(seeds, limit)              episode i reset with seed S * 100000 + i

SB3 adds its ``Monitor`` outside. The recorder sits outside the expert wrapper, so each
``/step`` records the policy's proposal and the action executed instead. A wrapper that must
see every step of every algorithm (a per-junction deviation measure, say) belongs between
``ExpertInTheLoop`` and ``RecordEpisodes``, here (``MeasureCrossings`` does).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from cathlog import constants as K
from cathlog.control.correction import CorrectionLoop
from cathlog.control.crossing import CrossingConfig, MeasureCrossings
from cathlog.control.eil import (
    EILConfig,
    ExpertInTheLoop,
    JunctionDetector,
    ProposalGate,
    WouldFail,
    info_junction,
    zone_junction,
)
from cathlog.control.eil import loop_config_sections as eil_sections
from cathlog.control.expert import OracleExpert
from cathlog.control.expert_input import ScriptedInput, TerminalInput
from cathlog.control.expert_web import WebInput
from cathlog.control.human import HumanExpert
from cathlog.control.pose_source import make_pose_source
from cathlog.record.expert_replay import designation_replay
from cathlog.record.wrapper import RecordEpisodes
from cathlog.sim.env import BifurcationNavEnv, EnvConfig
from cathlog.train.config import REPLAY_PREFIX
from cathlog.train.schedule import TrainClock

DETECT: dict[str, JunctionDetector] = {"info": info_junction, "zone": zone_junction}


class WithinReach:
    """ "At a bifurcation" with a zone of its own: a branch point at most ``zone_mm`` ahead, from
    the perceived pose in image mode (the roadmap bifurcation ahead of the perceived tip, as
    the env's ``at_bifurcation``), from the simulator otherwise; the junction is then named
    by :func:`~cathlog.control.eil.info_junction`. With a zone of one full push (15 mm) no
    single step can carry the tip across a junction before the expert sees it; with the env's
    10 mm a policy that pushes fully skips the zone (and the correction) about half the time.
    """

    def __init__(self, zone_mm: float):
        self.zone_mm = zone_mm

    def __call__(self, env, info: dict):
        base = env.unwrapped
        pose = info.get(K.INFO_PERCEIVED_POSE)
        if base.perceiver is not None and pose is not None:
            ahead_mm = float(pose["next_bifurcation_px"]) * base.camera.spec.mm_per_px
        else:
            ahead_mm = base.next_branch_mm()
        return info_junction(env, {K.INFO_AT_BIFURCATION: ahead_mm <= self.zone_mm})


def make_detector(config: Any) -> JunctionDetector:
    """The expert's junction detection of a TrainConfig (``eil_detect``, ``eil_zone_mm``)."""
    if config.eil_zone_mm > 0:
        return WithinReach(config.eil_zone_mm)
    return DETECT[config.eil_detect]


class FromEpisode:
    """A junction detector that is silent before episode ``start`` (Algorithm 1: the expert
    corrects from episode 50 on), the episode read from the shared :class:`TrainClock`.

    ``final_probability`` < 1 hands junctions back to the policy as training goes (our
    extension; the paper's expert corrects at every junction): the expert takes a junction
    with a probability falling linearly from 1 at ``start`` to ``final_probability`` at
    episode ``end``, drawn once per junction and episode from a generator seeded with
    (``seed``, episode), so a run stays a pure function of its config. A junction the expert
    declined is the policy's for the rest of that episode.
    """

    def __init__(
        self,
        detect: JunctionDetector,
        clock: TrainClock,
        start: int,
        *,
        final_probability: float = 1.0,
        end: int = 0,
        seed: int = 0,
    ):
        self.detect, self.clock, self.start = detect, clock, start
        self.final_probability, self.end, self.seed = final_probability, end, seed
        self._episode = -1
        self._decided: dict[str, bool] = {}
        self._rng: np.random.Generator | None = None

    def probability(self, episode: int) -> float:
        """The chance that the expert takes a junction in ``episode`` (from ``start`` on)."""
        if self.final_probability >= 1.0 or self.end <= self.start:
            return 1.0
        frac = min(max((episode - self.start) / (self.end - self.start), 0.0), 1.0)
        return 1.0 - (1.0 - self.final_probability) * frac

    def __call__(self, env, info: dict):
        episode = self.clock.episode
        if episode < self.start:
            return None
        junction = self.detect(env, info)
        if junction is None or self.final_probability >= 1.0:
            return junction
        if episode != self._episode:
            self._episode, self._decided = episode, {}
            self._rng = np.random.default_rng([self.seed, episode])
        if junction.key not in self._decided:
            assert self._rng is not None
            self._decided[junction.key] = bool(self._rng.random() < self.probability(episode))
        return junction if self._decided[junction.key] else None


class TrainEpisodes(gym.Wrapper):
    """Seeds every reset (episode i: ``seed_of(i)``, whatever seed the caller passes) and
    plays at most ``limit`` episodes.

    SB3's vector env resets as soon as an episode ends, so after the last episode it would
    start one that is never played (and the recorder would hold its first state). Past the
    limit, ``reset`` returns the last observation without touching the env.
    """

    def __init__(self, env: gym.Env, seed_of: Callable[[int], int], limit: int | None = None):
        super().__init__(env)
        self.seed_of, self.limit = seed_of, limit
        self.started = 0
        self._last: tuple[Any, dict] | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if self.limit is not None and self.started >= self.limit and self._last is not None:
            return self._last[0], dict(self._last[1])
        obs, info = self.env.reset(seed=self.seed_of(self.started), options=options)
        self.started += 1
        self._last = (obs, info)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._last = (obs, info)
        return obs, reward, terminated, truncated, info


def make_expert(config: Any, env: gym.Env):
    """The expert of ``config.expert`` (``TrainConfig.expert``), its poses on vision:

    * ``oracle``: :class:`~cathlog.control.expert.OracleExpert`;
    * ``human``: :class:`~cathlog.control.human.HumanExpert` at this terminal, an annotated
      view per junction written to ``<run>/human/`` (the prompt names the file);
    * ``human:web``: the same with the view on a local web page (a click or a key chooses);
    * ``human:scripted``: the same expert answered by
      :class:`~cathlog.control.expert_input.ScriptedInput` (no files written);
    * ``replay:REC``: :class:`~cathlog.control.replay_expert.DesignationReplay` of REC's
      human designations where the situation matches, the oracle elsewhere.
    """
    import sys

    choice = getattr(config, "expert", "oracle")
    if choice == "oracle":
        return OracleExpert(pose_source=make_pose_source("vision", env, track=False))
    if choice in ("human", "human:scripted", "human:web"):
        person = choice != "human:scripted"
        chooser = {
            "human": lambda: TerminalInput(sys.stdin, sys.stdout),
            "human:web": lambda: WebInput(sys.stdout),
            "human:scripted": ScriptedInput,
        }[choice]()
        return HumanExpert(
            output=sys.stdout if person else _Silent(),
            chooser=chooser,
            image_dir=config.out_dir / "human",
            pose_source=make_pose_source("vision", env, track=False),
            view=person,
            write_images=False,
        )
    if choice.startswith(REPLAY_PREFIX):
        fallback = OracleExpert(pose_source=make_pose_source("vision", env, track=False))
        return designation_replay(
            choice[len(REPLAY_PREFIX) :],
            fallback=fallback,
            pose_source=make_pose_source("vision", env, track=False),
        )
    raise AssertionError(f"unchecked expert {choice!r}")  # TrainConfig validates it


class _Silent:
    """A text sink for an expert nobody reads (the scripted stand-in's prompts)."""

    def write(self, text: str) -> int:
        return len(text)

    def flush(self) -> None:
        pass


def make_expert_in_the_loop(
    env: gym.Env,
    detect: JunctionDetector,
    *,
    seed: int | None = None,
    config: Any = None,
    accept: ProposalGate | None = None,
) -> ExpertInTheLoop:
    """The expert of ``config`` (default the scripted oracle) and the fuzzy loop around
    ``env``, both on vision poses; the expert's ExtractPose(I_expert) gets its own pose
    source, as in the demonstrator. ``accept``: a selective expert's check of the policy's
    proposal (``sac-hil``)."""
    expert = make_expert(config, env)
    return ExpertInTheLoop(
        env,
        expert,
        detect=detect,
        pose_source=make_pose_source("vision", env),
        accept=accept,
    )


def takes_single_steps(config: Any) -> bool:
    """sac-hil with the heuristic expert: takeovers of single steps, no fuzzy loop."""
    return bool(config.spec.hil and config.hil_expert == "heuristic")


def loop_config_sections(config: Any) -> dict[str, Any]:
    """The EIL variants' expert-loop sections for the recording: what
    :func:`make_expert_in_the_loop` builds (its defaults), so ``cathlog replay`` rebuilds the
    same correction loop from a training run."""
    if not config.spec.expert_in_loop or takes_single_steps(config):
        return {}
    return eil_sections(EILConfig(), CorrectionLoop())


def make_train_env(
    config: Any,
    *,
    clock: TrainClock | None = None,
    recorder: Any = None,
    env_config: EnvConfig | None = None,
    expert: bool | None = None,
    seed_of: Callable[[int], int] | None = None,
    limit: int | None = None,
    frame_every: int | None = None,
) -> gym.Env:
    """The env one training run (a :class:`~cathlog.train.config.TrainConfig`) plays.

    ``clock``: the shared episode counter (gates the expert; default a fresh one);
    ``recorder``: a :class:`~cathlog.record.writer.Recorder` to record into (None: none);
    ``env_config``, ``expert``, ``seed_of``, ``limit`` and ``frame_every`` override what the
    config implies (evaluation uses this stack with another phantom, no expert, its own seeds).
    """
    clock = clock or TrainClock()
    env: gym.Env = BifurcationNavEnv(env_config or config.env)
    with_expert = config.spec.expert_in_loop if expert is None else expert
    if with_expert and takes_single_steps(config):
        # torch and SB3 load with sac-hil's learner parts (start-up cost of the other verbs)
        from cathlog.train.hil import SelectiveTakeover

        env = SelectiveTakeover(
            env,
            clock,
            config.hil_start,
            config.hil_gate_margin,
            practice=config.hil_practice,
            alone=config.hil_alone,
            alone_from=config.hil_alone_from,
            seed=config.seed,
        )
    elif with_expert:
        gate = FromEpisode(
            make_detector(config),
            clock,
            config.hil_start if config.spec.hil else config.correction_start,
            final_probability=config.eil_final_probability,
            end=config.episodes,
            seed=config.seed,
        )
        accept = WouldFail(config.hil_gate_margin) if config.spec.hil else None
        env = make_expert_in_the_loop(env, gate, config=config, accept=accept)
    if recorder is not None:
        if getattr(config, "bifurcation_error", "off") != "off":
            env = MeasureCrossings(env, CrossingConfig(compare_at=config.bifurcation_error))
        every = config.frame_every if frame_every is None else frame_every
        env = RecordEpisodes(env, recorder, frame_every=every)
    env = TrainEpisodes(
        env,
        seed_of or config.episode_seed,
        limit=config.episodes if limit is None and seed_of is None else limit,
    )
    if getattr(config, "obs_history", 1) > 1:
        # outside the recorder: recordings keep the env's own 12-field observations
        from gymnasium.wrappers import FlattenObservation, FrameStackObservation

        env = FlattenObservation(FrameStackObservation(env, config.obs_history))
    return env
