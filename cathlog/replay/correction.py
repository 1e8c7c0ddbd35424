"""``--mode correction``: a fuzzy controller's decisions on a recording's correction iterations.

Each recorded ``/fuzzy/step`` holds the errors the controller was fed (e_trans, e_rot) and
what it answered. The replay feeds the same errors to a controller built from a
:class:`~cathlog.control.fuzzy.FuzzyConfig` (by default the recording's own, from its
``fuzzy`` config, else the loop's: the paper's sets with the ``correction.rules`` table) and
compares the crisp commands: translation (mm) and rotation (deg, the controller's output
before the loop's sign hypothesis). This is how a change to the rule table or the sets is
checked against logged corrections before it runs on the robot. It is open loop: the errors
are the recorded ones, so it tells where a controller would have commanded otherwise, not
where the catheter would then have gone (``--mode actions`` replays what was executed).

The recording stores e_trans in mm and the controller takes cm: ``mm / 10`` may differ from
the value the loop fed in the last bit, so commands are compared within a tolerance
(default ``DEFAULT_TOLERANCE``, far below any robot's resolution), not bit for bit.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cathlog.control.correction import CORRECTION_RULES, CorrectionConfig
from cathlog.control.fuzzy import DEFAULT_RULES, FuzzyConfig, FuzzyController
from cathlog.errors import ConfigError, ReplayError
from cathlog.record import schema as s
from cathlog.replay import load
from cathlog.replay.compare import Difference, Tally
from cathlog.replay.output import ReplayWriter

MODE = "correction"
DEFAULT_TOLERANCE = 1e-9  # mm and deg
INPUT_TOPICS = (s.TOPIC_FUZZY, s.TOPIC_CORRECTION, s.TOPIC_STEP, s.TOPIC_SUMMARY)


@dataclass
class CorrectionEpisode:
    """One episode's correction iterations fed to the controller again."""

    episode: int
    diffs: list[s.FuzzyDiff]
    replayed: list[s.FuzzyStep]
    tally: Tally
    steps: int  # the recorded episode's steps
    wall_s: float  # never written; speed figures only
    sim_time_s: float = 0.0

    @property
    def verdict(self) -> str:
        return self.tally.verdict

    def stats(self) -> dict[str, float]:
        return correction_stats(self.diffs)

    def line(self) -> str:
        st = self.stats()
        head = f"episode {self.episode}: {int(st['iterations'])} iterations"
        if not self.diffs:
            return f"{head} (no correction)"
        if not st["differing"]:
            same = "identical" if self.verdict == "identical" else "the same"
            return (
                f"{head}, commands {same} (max |diff| translation "
                f"{st['translation_diff_mm.max']:.2g} mm, rotation "
                f"{st['rotation_diff_deg.max']:.2g} deg)"
            )
        d = self.tally.reported
        return (
            f"{head}, {int(st['differing'])} commands differ (max |diff| translation "
            f"{st['translation_diff_mm.max']:.3g} mm, rotation {st['rotation_diff_deg.max']:.3g} "
            f"deg); first at {d}"
        )

    def result(self) -> s.ReplayResult:
        return self.tally.result(self.episode, MODE, self.verdict, self.stats(), self.sim_time_s)


def correction_stats(diffs: list[s.FuzzyDiff]) -> dict[str, float]:
    """Iterations, those whose commands differ, and the largest differences."""

    def largest(name: str) -> float:
        values = [abs(getattr(d, name)) for d in diffs]
        return float(max(values)) if values else math.nan

    return {
        "iterations": float(len(diffs)),
        "differing": float(sum(d.differs for d in diffs)),
        "translation_diff_mm.max": largest("translation_diff_mm"),
        "rotation_diff_deg.max": largest("rotation_diff_deg"),
        "membership_diff.max": largest("membership_diff"),
    }


# --- which controller ---------------------------------------------------------------------------
def recorded_fuzzy_config(source: load.Source):
    """The FuzzyConfig the recording's correction loop used (its ``fuzzy`` config; else the
    paper's sets with the table its ``correction.rules`` names; else the loop's default)."""
    if "fuzzy" in source.config:
        return load.config_section(source, "fuzzy", FuzzyConfig)
    rules = load.config_section(source, "correction", CorrectionConfig).rules
    return FuzzyConfig(rules=CORRECTION_RULES if rules == "decoupled" else DEFAULT_RULES)


def fuzzy_config_file(path: str | Path, base) -> Any:
    """A FuzzyConfig from a JSON file (``--fuzzy-config``): an object of FuzzyConfig fields,
    each replacing the ``base`` config's; ``"rules"`` is the 25 ``[trans set, rot set, out
    trans set, out rot set]`` lists, or ``"decoupled"`` / ``"default"`` for the built-in tables.
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except OSError as err:
        raise ConfigError(f"--fuzzy-config {path}: cannot read it ({err.strerror or err})") from err
    except ValueError as err:
        raise ConfigError(f"--fuzzy-config {path}: not valid JSON ({err})") from err
    if not isinstance(doc, dict):
        raise ConfigError(
            f"--fuzzy-config {path}: expected a JSON object of FuzzyConfig fields, got "
            f"{type(doc).__name__}"
        )
    tables = {"decoupled": CORRECTION_RULES, "default": DEFAULT_RULES}
    if isinstance(doc.get("rules"), str):
        if doc["rules"] not in tables:
            raise ConfigError(
                f"--fuzzy-config {path}: rules {doc['rules']!r} is not a built-in table; "
                "expected 'decoupled', 'default' or the 25 4-element lists"
            )
        doc["rules"] = tables[doc["rules"]]
    from dataclasses import asdict

    try:
        return load.from_dict(FuzzyConfig, {**asdict(base), **doc}, f"--fuzzy-config {path}")
    except ReplayError as err:  # a bad file is a bad flag, not a bad recording
        raise ConfigError(str(err)) from None


# --- the replay ----------------------------------------------------------------------------------
def _recorded_rotation(fz: s.FuzzyStep) -> float:
    """The controller's recorded rotation output. Files older than ``fuzzy_rotation_deg``
    hold only the commanded base rotation (sign hypothesis x output): the output has the sign
    of e_rot in every table that rotates by e_rot, which both built-in tables do."""
    if fz.fuzzy_rotation_deg == 0.0 and fz.rotation != 0.0:
        return math.copysign(abs(fz.rotation), fz.e_rot_deg)
    return fz.fuzzy_rotation_deg


def replay_correction(
    source: load.Source,
    episodes: list[int],
    *,
    config=None,
    tolerance: float = DEFAULT_TOLERANCE,
    writer: ReplayWriter | None = None,
    on_episode: Callable[[CorrectionEpisode], None] | None = None,
) -> list[CorrectionEpisode]:
    """Feed the recorded errors of ``episodes`` to a controller of ``config`` (a
    FuzzyConfig; default :func:`recorded_fuzzy_config`) and compare its commands."""
    if not source.info.message_counts.get(s.TOPIC_FUZZY, 0):
        raise ReplayError(
            f"recording {source.path} holds no fuzzy iterations ({s.TOPIC_FUZZY} is empty): "
            "no expert correction ran in it; record with --policy expert (or a trainer with "
            "expert corrections) for --mode correction"
        )
    controller = FuzzyController(config or recorded_fuzzy_config(source))
    recorded = load.read_episodes(source, episodes)
    results = []
    for episode in episodes:
        start = time.perf_counter()
        records = recorded.get(episode, load.EpisodeRecords())
        tally = Tally(tolerance)
        diffs, replayed = [], []
        for step in sorted(records.fuzzy):
            for fz in records.fuzzy[step]:
                diff, again = _feed(controller, fz, tolerance)
                diffs.append(diff)
                replayed.append(again)
                found = [
                    Difference(step, f"fuzzy.{fz.iteration}.{name}", a, b, abs(a - b))
                    for name, a, b in (
                        ("translation_mm", diff.recorded_translation_mm, diff.translation_mm),
                        ("rotation_deg", diff.recorded_rotation_deg, diff.rotation_deg),
                    )
                    if a != b
                ]
                tally.add(2, found)
        results.append(
            CorrectionEpisode(
                episode=episode,
                diffs=diffs,
                replayed=replayed,
                tally=tally,
                steps=len(records.steps),
                wall_s=time.perf_counter() - start,
                sim_time_s=source.summaries[episode][1].sim_time_s,
            )
        )
        if writer is not None:
            _write_episode(writer, source, episode, results[-1])
        if on_episode is not None:
            on_episode(results[-1])
    return results


def _feed(controller, fz: s.FuzzyStep, tolerance: float) -> tuple[s.FuzzyDiff, s.FuzzyStep]:
    """One recorded iteration through ``controller``: its diff and the replayed FuzzyStep."""
    result = controller(fz.e_trans_mm / 10.0, fz.e_rot_deg)
    translation, rotation = float(result.translation_mm), float(result.rotation_deg)
    recorded_rotation = _recorded_rotation(fz)
    mu = np.concatenate([result.mu_trans, result.mu_rot])
    mu_recorded = np.asarray(fz.membership_trans + fz.membership_rot, float)
    membership_diff = (
        float(np.max(np.abs(mu - mu_recorded))) if mu.shape == mu_recorded.shape else math.inf
    )
    d_t, d_r = translation - fz.translation, rotation - recorded_rotation
    diff = s.FuzzyDiff(
        episode=fz.episode,
        step=fz.step,
        iteration=fz.iteration,
        sim_time_s=fz.sim_time_s,
        e_trans_mm=fz.e_trans_mm,
        e_rot_deg=fz.e_rot_deg,
        recorded_translation_mm=fz.translation,
        recorded_rotation_deg=recorded_rotation,
        translation_mm=translation,
        rotation_deg=rotation,
        translation_diff_mm=d_t,
        rotation_diff_deg=d_r,
        membership_diff=membership_diff,
        differs=abs(d_t) > tolerance or abs(d_r) > tolerance,
    )
    # the base rotation the loop would have commanded: its sign hypothesis, the new output
    sign = math.copysign(1.0, fz.rotation * recorded_rotation) if fz.rotation else 1.0
    again = s.FuzzyStep(
        episode=fz.episode,
        step=fz.step,
        iteration=fz.iteration,
        sim_time_s=fz.sim_time_s,
        e_trans_mm=fz.e_trans_mm,
        e_rot_deg=fz.e_rot_deg,
        membership_trans=tuple(float(v) for v in result.mu_trans),
        membership_rot=tuple(float(v) for v in result.mu_rot),
        rule_activation=tuple(float(v) for v in np.ravel(result.rule_activation)),
        translation=translation,
        rotation=sign * rotation,
        pose=fz.pose,
        fuzzy_rotation_deg=rotation,
    )
    return diff, again


def _write_episode(writer, source, episode: int, result: CorrectionEpisode) -> None:
    start, end = source.episode_range(episode)
    writer.copy(INPUT_TOPICS, start, end)
    for diff, again in zip(result.diffs, result.replayed, strict=True):
        t = start + round(diff.sim_time_s * 1e9)
        writer.write_record(s.TOPIC_REPLAY_FUZZY, again, t)
        writer.write_record(s.TOPIC_REPLAY_FUZZY_DIFF, diff, t)
    writer.write_record(s.TOPIC_REPLAY_RESULT, result.result(), end)
    writer.flush()
