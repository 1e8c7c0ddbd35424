"""``--mode actions``: re-execute a recording's actions in a rebuilt env, compare step by step.

The env is rebuilt from the recording alone: its config (``config["env"]``), its phantom
attachment, and each episode's reset seed (from its ``/episode/summary``). Each recorded step
is executed again as it was executed:

* a policy step (``source`` policy or expert): ``env.step(action)`` with the recorded
  executed action (the env clips it, as it did);
* an expert correction (``source`` fuzzy): move by move, as
  :class:`~cathlog.control.eil.ExpertInTheLoop` moved: ``begin_step()``, the state's frame
  (the loop perceived it first), then per recorded ``/fuzzy/step`` iteration
  ``move(translation, rotation, overhead)`` and the frame the loop perceived after it, then
  the executed push (``ExpertCorrection.pushed_mm``), then ``end_step(action)``. The overhead
  per move is the loop's ``iteration_overhead_s`` from the recording's ``correction`` config.

So every draw happens in the order it happened while recording: the physics stream
(``np_random``) only in ``sim.act``, the camera stream at each frame and each re-acquisition
of the env's perception. Experts and the loop's own re-acquisitions draw from generators
spawned from the seed (``env.spawn_rng()``), which replay does not need (their results are
the recorded moves). The replayed env is wrapped in the very
:class:`~cathlog.record.wrapper.RecordEpisodes` the recorder used, with frames rendered at
the recorder's ``--frame-every``, so the replayed records are built by the same code as the
recorded ones and compared field by field: every ``/step`` (observation, action, reward and
its terms, terminated, truncated, success, failure, vessel, distances, time), every state's
tip pose (``/catheter/tip``) and perception (``/perception``: perceived pose, truth, counters,
centerline), the time after each correction move, and the episode summary (its errors at
junction crossings measured again as the recorder measured them, ``--bifurcation-error``;
not its corrections' counts and final errors, which come from the expert's records).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from cathlog import constants as K
from cathlog.control.correction import CorrectionConfig
from cathlog.control.crossing import CrossingConfig, MeasureCrossings
from cathlog.errors import ReplayError
from cathlog.record import schema as s
from cathlog.record.wrapper import RecordEpisodes
from cathlog.replay import load
from cathlog.replay.compare import Difference, Tally, compare_values, differences, tip_values
from cathlog.replay.output import ReplayWriter
from cathlog.sim.env import BifurcationNavEnv

MODE = "actions"
# what the replay copies beside its own records: the inputs it executed and compared with
INPUT_TOPICS = (
    s.TOPIC_STEP,
    s.TOPIC_TIP,
    s.TOPIC_PERCEPTION,
    s.TOPIC_CORRECTION,
    s.TOPIC_FUZZY,
    s.TOPIC_SUMMARY,
)
# summary fields the replay does not rebuild: it counts the expert's correction records
SUMMARY_SKIP = ("corrections",)


@dataclass
class EpisodeReplay:
    """One episode replayed: its verdict and what it was based on."""

    episode: int
    seed: int
    steps: int  # steps replayed
    recorded_steps: int
    moves: int  # robot moves made (one per policy step, several per correction)
    tally: Tally
    wall_s: float  # wall time of the replay (for speed figures only; never written)
    sim_time_s: float = 0.0  # the recorded episode's duration, s

    @property
    def verdict(self) -> str:
        return self.tally.verdict

    def line(self) -> str:
        """One line for the terminal."""
        head = f"episode {self.episode} (seed {self.seed}, {self.recorded_steps} steps)"
        d = self.tally.reported
        if d is None:
            return f"{head}: identical ({self.tally.compared} values)"
        largest = max(self.tally.largest.values())
        tail = f"; {self.tally.differing} of {self.tally.compared} values differ"
        if self.verdict == "within_tolerance":
            within = f"within tolerance {self.tally.tolerance:g} (max |diff| {largest:.3g})"
            return f"{head}: {within}{tail}"
        return f"{head}: differs at {d}{tail}"

    def result(self) -> s.ReplayResult:
        stats = {f"max_diff.{k}": v for k, v in sorted(self.tally.largest.items())}
        stats.update(steps=float(self.steps), moves=float(self.moves))
        return self.tally.result(self.episode, MODE, self.verdict, stats, self.sim_time_s)


class _Capture:
    """Stands in for the Recorder under RecordEpisodes: keeps what it is handed, in memory."""

    def __init__(self) -> None:
        self.clear()

    def clear(self) -> None:
        self.steps: list[s.Step] = []
        self.perception: list[s.Perception] = []
        self.tips: list[tuple[float, tuple[float, float], float]] = []
        self.frames = 0
        self.summary: s.EpisodeSummary | None = None

    def write_step(self, step: s.Step) -> None:
        self.steps.append(step)

    def write_perception(self, perception: s.Perception) -> None:
        self.perception.append(perception)

    def write_tip(self, sim_time_s: float, tip_px, heading_deg: float) -> None:
        self.tips.append((sim_time_s, (float(tip_px[0]), float(tip_px[1])), float(heading_deg)))

    def write_frame(self, sim_time_s: float, image: np.ndarray) -> None:
        self.frames += 1  # rendered (the camera stream advanced), not kept

    def write_skeleton(self, sim_time_s: float, points_px: np.ndarray) -> None:
        pass

    def write_correction(self, correction: s.ExpertCorrection) -> None:
        pass

    def write_fuzzy_step(self, fuzzy: s.FuzzyStep) -> None:
        pass

    def attach_image(self, name: str, image: np.ndarray) -> None:
        pass

    def end_episode(self, summary: s.EpisodeSummary) -> None:
        self.summary = summary


class ReplayMoves(gym.Wrapper):
    """Executes recorded steps as they were executed (see the module docstring).

    ``plan(episode_records)`` before each episode; ``step(action)`` then executes the next
    recorded step (a correction move by move) and puts the recorded ``policy_action``,
    ``source`` and ``is_intervention`` into ``info``, as the expert wrapper did.
    """

    def __init__(self, env: gym.Env, *, overhead_s: float, path: str):
        super().__init__(env)
        self.overhead_s = overhead_s
        self.path = path
        self.records = load.EpisodeRecords()
        self.t = 0
        self.moves = 0
        self.move_differences: list[Difference] = []
        self.move_values = 0

    def plan(self, records: load.EpisodeRecords) -> None:
        self.records, self.t, self.moves = records, 0, 0

    def step(self, action):
        rec = self.records.steps[self.t]
        self.move_differences, self.move_values = [], 0
        if rec.source == K.SOURCE_FUZZY:
            out = self._correct(rec)
        else:
            out = self.env.step(action)
            self.moves += 1
        obs, reward, terminated, truncated, info = out
        info[K.INFO_POLICY_ACTION] = np.asarray(rec.policy_action or rec.action, np.float32)
        info[K.INFO_SOURCE] = rec.source
        info[K.INFO_IS_INTERVENTION] = rec.is_intervention
        self.t += 1
        return obs, reward, terminated, truncated, info

    def _correct(self, rec: s.Step):
        correction = self.records.corrections.get(rec.step)
        moves = self.records.fuzzy.get(rec.step, [])
        if correction is None or len(moves) != correction.iterations:
            found = "no /expert/correction" if correction is None else f"{len(moves)} /fuzzy/step"
            raise ReplayError(
                f"recording {self.path}, episode {rec.episode} step {rec.step}: an expert "
                f"correction ran there but the file holds {found} records"
                + (f" for its {correction.iterations} moves" if correction else "")
                + "; it cannot be replayed move by move (record with the expert wrapper's "
                "records, as `cathlog record --policy expert` does)"
            )
        base = self.env.unwrapped
        base.begin_step()
        base.frame()  # the loop perceived the state's frame first (rendered now if none was)
        for fz in moves:
            base.move(fz.translation, fz.rotation, overhead_s=self.overhead_s)
            base.frame()  # ... and the frame after every move
            self.move_values += compare_values(
                f"fuzzy.{fz.iteration}.sim_time_s",
                fz.sim_time_s,
                base.sim_time_s,
                rec.step,
                self.move_differences,
            )
        pushed = _pushed_mm(correction)
        if pushed:
            base.move(pushed, 0.0, overhead_s=self.overhead_s)
        self.moves += len(moves) + bool(pushed)
        return base.end_step(np.asarray(rec.action, np.float32))


def _pushed_mm(correction: s.ExpertCorrection) -> float:
    """The push executed after a correction. Files older than ``pushed_mm`` leave it 0: a
    converged loop always pushed its target's push, a failed one (by default) did not."""
    if correction.pushed_mm == 0.0 and correction.success and correction.push_mm > 0:
        return correction.push_mm
    return correction.pushed_mm


def _measure_crossings(source: load.Source, env: gym.Env) -> gym.Env:
    """``env`` measured at its junction crossings as the recorder measured it
    (``cathlog record``/``cathlog train --bifurcation-error``; an evaluation keeps its training
    run's), so the summaries' crossing errors compare too."""
    config = source.config
    section = config.get("record") or config.get("train") or {}
    compare_at = section.get("bifurcation_error", "off")
    if compare_at == "off":
        return env

    return MeasureCrossings(env, CrossingConfig(compare_at=compare_at))


def _crossings_only(summary: s.EpisodeSummary) -> s.EpisodeSummary:
    """The summary with the crossing errors alone (corrections' come from the expert)."""
    kept = tuple(e for e in summary.bifurcation_errors if e.kind == s.ERROR_CROSSING)
    return dataclasses.replace(summary, bifurcation_errors=kept)


def build_env(source: load.Source, phantom_override: str | None = None):
    """The env of the recording, from its config and phantom attachment."""
    phantom = load.source_phantom(source, phantom_override)
    return BifurcationNavEnv(load.env_config(source, phantom), phantom=phantom)


def replay_actions(
    source: load.Source,
    episodes: list[int],
    *,
    tolerance: float = 0.0,
    writer: ReplayWriter | None = None,
    phantom: str | None = None,
    env_hook: Callable[[Any], Any] | None = None,
    on_episode: Callable[[EpisodeReplay], None] | None = None,
) -> list[EpisodeReplay]:
    """Replay ``episodes`` of ``source``; each result says identical, or where it differs.

    ``tolerance``: absolute, for numbers (0: bit for bit). ``env_hook(env)`` may wrap or alter
    the rebuilt env before replaying (the benchmark perturbs it as another platform would).
    """
    env = build_env(source, phantom)
    if env_hook is not None:
        env = env_hook(env) or env
    overhead = load.config_section(source, "correction", CorrectionConfig).iteration_overhead_s
    moves = ReplayMoves(env, overhead_s=overhead, path=str(source.path))
    measured = _measure_crossings(source, moves)
    capture = _Capture()
    recorded = RecordEpisodes(measured, capture, frame_every=load.frame_every(source))  # type: ignore[arg-type]
    records_by_episode = load.read_episodes(source, episodes)
    results = []
    for episode in episodes:
        records = records_by_episode.get(episode, load.EpisodeRecords())
        result = _replay_episode(source, episode, records, recorded, moves, capture, tolerance)
        results.append(result)
        if writer is not None:
            _write_episode(writer, source, episode, capture, result)
        if on_episode is not None:
            on_episode(result)
    return results


def _replay_episode(
    source: load.Source,
    episode: int,
    records: load.EpisodeRecords,
    recorded: RecordEpisodes,
    moves: ReplayMoves,
    capture: _Capture,
    tolerance: float,
) -> EpisodeReplay:
    _, summary = source.summaries[episode]
    if not summary.has_seed:
        raise ReplayError(
            f"recording {source.path}: episode {episode} was reset without a seed, so it "
            "cannot be rebuilt; record with --seed (`cathlog record` seeds every episode)"
        )
    start = time.perf_counter()
    capture.clear()
    moves.plan(records)
    recorded.episode = episode - 1  # RecordEpisodes numbers the episode it resets next
    recorded.reset(seed=int(summary.seed))
    tally = Tally(tolerance)
    _compare_state(tally, records, capture, 0)
    for t, step in enumerate(records.steps):
        _, _, terminated, truncated, _ = recorded.step(np.asarray(step.action, np.float32))
        tally.add(moves.move_values, moves.move_differences)
        tally.add(*differences(step, capture.steps[t], t))
        _compare_state(tally, records, capture, t + 1)
        if terminated or truncated:
            break
    steps = len(capture.steps)
    if steps < len(records.steps):
        tally.add(1, [Difference(steps, "episode.length", len(records.steps), steps, math.nan)])
    if capture.summary is None:
        missing = Difference(steps, "episode.end", "ended", "still running", math.nan)
        tally.add(1, [missing])
    elif records.summary is not None:
        mine, theirs = _crossings_only(records.summary), _crossings_only(capture.summary)
        tally.add(*differences(mine, theirs, steps, "summary.", SUMMARY_SKIP))
    return EpisodeReplay(
        episode=episode,
        seed=int(summary.seed),
        steps=steps,
        recorded_steps=len(records.steps),
        moves=moves.moves,
        tally=tally,
        wall_s=time.perf_counter() - start,
        sim_time_s=summary.sim_time_s,
    )


def _compare_state(tally: Tally, records: load.EpisodeRecords, capture: _Capture, k: int) -> None:
    """The tip and perception of state ``k`` (after ``k`` steps), where either was written."""
    found: list[Difference] = []
    n = 0
    for name, mine, theirs in (
        ("tip", records.tips, capture.tips),
        ("perception", records.perception, capture.perception),
    ):
        if k >= len(mine) and k >= len(theirs):
            continue
        if k >= len(mine) or k >= len(theirs):
            found.append(Difference(k, f"{name}.present", k < len(mine), k < len(theirs), math.nan))
            n += 1
        elif name == "tip":
            _, tip, heading = theirs[k]
            replayed = tip_values(s.tip_message(tip, heading, 0))
            n += compare_values("tip", tip_values(mine[k]), replayed, k, found)
        else:
            counted, diffs = differences(mine[k], theirs[k], k, "perception.")
            n += counted
            found += diffs
    tally.add(n, found)


def _write_episode(
    writer: ReplayWriter,
    source: load.Source,
    episode: int,
    capture: _Capture,
    result: EpisodeReplay,
) -> None:
    start, end = source.episode_range(episode)
    writer.copy(INPUT_TOPICS, start, end)

    def at(sim_time_s: float) -> int:
        return start + round(float(sim_time_s) * 1e9)

    for step in capture.steps:
        writer.write_record(s.TOPIC_REPLAY_STEP, step, at(step.sim_time_s))
    for t, tip, heading in capture.tips:
        writer.write(s.TOPIC_REPLAY_TIP, s.tip_message(tip, heading, at(t)), at(t))
    for perception in capture.perception:
        writer.write_record(s.TOPIC_REPLAY_PERCEPTION, perception, at(perception.sim_time_s))
    if capture.summary is not None:
        writer.write_record(s.TOPIC_REPLAY_SUMMARY, capture.summary, at(capture.summary.sim_time_s))
    writer.write_record(s.TOPIC_REPLAY_RESULT, result.result(), end)
    writer.flush()
