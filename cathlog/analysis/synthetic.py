"""Synthetic studies: recordings with the shape of a training study, written without an env.

Until real training recordings exist (and for tests and benchmarks of the analysis, which
must not train), :func:`write_study` writes one recording per (algorithm, seed) with
:class:`~cathlog.record.writer.Recorder`, carrying the ``run`` record a training run carries
(kind "train", algorithm, seed, phantom, run_id): per episode its steps (``/step``), the
expert corrections and fuzzy iterations of the EIL algorithms, and a summary whose
``bifurcation_errors`` hold a crossing error per junction (and each correction's final error).
No frames: the analysis reads steps and summaries.

The numbers follow a simple model, seeded: the success probability rises along a logistic
learning curve towards each algorithm's plateau (:data:`PROFILES`, after the paper's Table I),
a successful episode takes fewer steps, and the error at a junction is lognormal around the
algorithm's level. It is a model of the *shape* of the data, not of any result.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cathlog.constants import OBS_NAMES, REWARD_TERMS, SOURCE_FUZZY, SOURCE_POLICY
from cathlog.record import schema as s
from cathlog.record.writer import Recorder


@dataclass(frozen=True)
class Profile:
    """One algorithm's synthetic behaviour."""

    plateau: float  # success probability after learning
    half_episode: float  # episode of a 300-episode run at which half the plateau is reached
    error_px: float  # median deviation at a junction, px (translation + rotation)
    steps: float  # mean steps of a successful episode
    eil: bool  # expert corrections at junctions


PROFILES: dict[str, Profile] = {
    "td3": Profile(0.93, 150.0, 200.0, 9.2, False),
    "sac": Profile(0.94, 140.0, 100.0, 8.3, False),
    "sac-gail": Profile(0.96, 120.0, 150.0, 7.6, False),
    "sac-eil": Profile(0.96, 115.0, 87.0, 7.7, True),
    "sac-eil-gail": Profile(0.98, 100.0, 82.0, 7.6, True),
}
JUNCTIONS = ("iliac_r@50.8mm", "aorta@22.2mm", "aorta@27.2mm")
DAUGHTERS = ("aorta", "aorta", "renal_l")
MAX_STEPS = 20
STEP_S = 6.5  # simulated seconds per step


def _summary_errors(
    rng: np.random.Generator, profile: Profile, success: bool, length: int
) -> tuple[list[s.BifurcationError], int]:
    """(errors, crossings reached): a crossing error at each junction reached, and for EIL a
    correction's (smaller) final error before it."""
    reached = len(JUNCTIONS) if success else int(rng.integers(0, len(JUNCTIONS) + 1))
    errors = []
    for k in range(reached):
        total = profile.error_px * float(rng.lognormal(0.0, 0.5)) * (1.0 if success else 1.6)
        split = float(rng.uniform(0.3, 0.7))
        step = min(length - 1, 2 * k + 1)
        if profile.eil:
            errors.append(
                s.BifurcationError(
                    JUNCTIONS[k],
                    e_trans_mm=0.1163 * 0.3 * total * split,
                    e_rot_deg=0.3 * total * (1 - split) * 90.0 / 30.5,
                    kind=s.ERROR_CORRECTION,
                    e_trans_px=0.3 * total * split,
                    e_rot_px=0.3 * total * (1 - split),
                    step=step,
                    entered=DAUGHTERS[k],
                    daughter=DAUGHTERS[k],
                    intended=True,
                    source=SOURCE_FUZZY,
                )
            )
        errors.append(
            s.BifurcationError(
                JUNCTIONS[k],
                e_trans_mm=0.1163 * total * split,
                e_rot_deg=total * (1 - split) * 90.0 / 30.5,
                kind=s.ERROR_CROSSING,
                e_trans_px=total * split,
                e_rot_px=-total * (1 - split),
                step=step,
                entered=DAUGHTERS[k] if success or k + 1 < reached else "renal_r",
                daughter=DAUGHTERS[k],
                intended=success or k + 1 < reached,
                source=SOURCE_FUZZY if profile.eil else SOURCE_POLICY,
                compare_at="designated",
            )
        )
    return errors, reached


def _episode(
    rec: Recorder, rng: np.random.Generator, profile: Profile, episode: int, seed: int, p: float
) -> None:
    success = bool(rng.random() < p)
    if success:
        length = int(np.clip(round(rng.normal(profile.steps, 1.2)), 3, MAX_STEPS - 1))
    else:
        length = int(rng.choice([MAX_STEPS, int(rng.integers(2, MAX_STEPS))]))
    failure = "" if success else ("max_steps" if length == MAX_STEPS else "out_of_view")
    errors, _ = _summary_errors(rng, profile, success, length)
    corrected = {e.step for e in errors if e.kind == s.ERROR_CORRECTION}
    total = 0.0
    for k in range(length):
        last = k == length - 1
        terms = {t: 0.0 for t in REWARD_TERMS}
        terms["progress"] = float(rng.normal(12.0, 4.0))
        terms["rotation"] = -float(rng.uniform(0.0, 0.9))
        terms["alignment"] = -float(rng.uniform(0.0, 0.2))
        if last:
            terms["success" if success else "failure"] = 100.0 if success else -150.0
        reward = sum(terms.values())
        total += reward
        action = tuple(float(v) for v in rng.uniform(-1.0, 1.0, 2))
        is_corr = k in corrected
        t = k * STEP_S
        if is_corr:
            _correction(rec, rng, episode, k, t, action)
        rec.write_step(
            s.Step(
                episode=episode,
                step=k,
                sim_time_s=t,
                observation=tuple(float(v) for v in rng.uniform(-1, 1, len(OBS_NAMES))),
                action=(0.3, 0.1) if is_corr else action,
                policy_action=action,
                reward=reward,
                reward_terms=terms,
                terminated=last and failure != "max_steps",
                truncated=last and failure == "max_steps",
                source=SOURCE_FUZZY if is_corr else SOURCE_POLICY,
                is_intervention=is_corr,
                is_success=last and success,
                failure=failure if last else "",
                at_bifurcation=is_corr,
                vessel="aorta",
                target_distance_mm=max(0.0, 60.0 - 8.0 * k),
            )
        )
    rec.end_episode(
        s.EpisodeSummary(
            episode=episode,
            length=length,
            episode_return=total,
            success=success,
            sim_time_s=length * STEP_S,
            failure=failure,
            interventions=len(corrected),
            corrections=len(corrected),
            bifurcation_errors=tuple(errors),
            seed=seed + episode,
            has_seed=True,
            target_distance_mm=3.0 if success else 40.0,
        )
    )


def _correction(rec, rng, episode: int, step: int, t: float, action) -> None:
    iterations = int(rng.integers(3, 9))
    for i in range(iterations):
        e_trans = 6.0 * (1 - i / iterations)
        e_rot = 40.0 * (1 - i / iterations)
        mu = np.zeros(5)
        mu[min(4, 2 + i % 3)] = 1.0
        rec.write_fuzzy_step(
            s.FuzzyStep(
                episode=episode,
                step=step,
                iteration=i,
                sim_time_s=t + 0.5 * i,
                e_trans_mm=e_trans,
                e_rot_deg=e_rot,
                membership_trans=tuple(mu),
                membership_rot=tuple(mu[::-1]),
                rule_activation=tuple(np.outer(mu, mu[::-1]).ravel()),
                translation=0.2,
                rotation=-0.1,
            )
        )
    rec.write_correction(
        s.ExpertCorrection(
            episode=episode,
            step=step,
            sim_time_s=t,
            bifurcation=JUNCTIONS[0],
            target=s.Pose2((400.0, 300.0), 45.0, 20.0),
            start=s.Pose2((380.0, 310.0), 10.0, 5.0),
            final=s.Pose2((398.0, 301.0), 43.0, 19.0),
            e_trans_start_mm=6.0,
            e_rot_start_deg=40.0,
            e_trans_final_mm=0.3,
            e_rot_final_deg=2.0,
            iterations=iterations,
            success=True,
            outcome="converged",
            policy_action=action,
            expert="oracle",
        )
    )


def write_run(
    path: str | os.PathLike[str],
    algorithm: str,
    seed: int,
    *,
    episodes: int = 300,
    phantom: str = "renal",
    kind: str = "train",
    profile: Profile | None = None,
    train_phantom: str = "",
) -> Path:
    """One synthetic run of ``algorithm`` with ``seed`` to ``path`` (a .mcap file)."""
    profile = profile or PROFILES.get(algorithm, Profile(0.5, 100.0, 120.0, 8.0, False))
    rng = np.random.default_rng([seed, sum(map(ord, algorithm)), sum(map(ord, phantom))])
    # seeds differ: each run's plateau and speed are drawn around the algorithm's
    plateau = float(np.clip(profile.plateau + rng.normal(0.0, 0.02), 0.0, 1.0))
    # the learning curve keeps its shape whatever the run's length (the profiles are for 300)
    half = profile.half_episode * episodes / 300.0 * float(rng.lognormal(0.0, 0.15))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    run = {
        s.KEY_RUN_KIND: kind,
        s.KEY_RUN_ALGORITHM: algorithm,
        s.KEY_RUN_PHANTOM: phantom,
        s.KEY_RUN_SEED: seed,
        s.KEY_RUN_TRAIN_PHANTOM: train_phantom,
        s.KEY_RUN_ID: f"{kind}-{algorithm}-{phantom}-seed{seed}",
    }
    config = {"synthetic": {"algorithm": algorithm, "episodes": episodes, "seed": seed}}
    with Recorder(path, config=config, seed=seed, run=run, background=False) as rec:
        for e in range(episodes):
            if kind == "eval":
                p = plateau
            else:
                p = plateau / (1.0 + math.exp(-(e - half) / (0.08 * half + 1.0)))
            _episode(rec, rng, profile, e, seed * 1000, p)
    return path


def write_study(
    root: str | os.PathLike[str],
    algorithms: tuple[str, ...] = tuple(PROFILES),
    seeds: int = 10,
    episodes: int = 300,
    phantom: str = "renal",
) -> list[Path]:
    """``root/<algorithm>/seed<k>/run.mcap`` for every algorithm and seed."""
    root = Path(root)
    return [
        write_run(root / a / f"seed{k}" / "run.mcap", a, k, episodes=episodes, phantom=phantom)
        for a in algorithms
        for k in range(seeds)
    ]
