"""Fake episodes of synthetic data: every message type, small frames, no env."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cathlog.constants import OBS_NAMES, REWARD_TERMS, SOURCE_EXPERT, SOURCE_POLICY
from cathlog.record import schema as s
from cathlog.record.writer import Recorder

STEPS = 6
DT_S = 0.3  # sim time per step, s
FRAME_SHAPE = (48, 64)


def frame(episode: int, step: int) -> np.ndarray:
    """A deterministic frame that differs per episode and step."""
    rng = np.random.default_rng(1000 * episode + step)
    return rng.integers(0, 256, FRAME_SHAPE, dtype=np.uint8)


def step_record(episode: int, step: int) -> s.Step:
    corrected = step == 3
    return s.Step(
        episode=episode,
        step=step,
        sim_time_s=step * DT_S,
        observation=tuple(np.float32(0.01 * (i + step + episode)) for i in range(len(OBS_NAMES))),
        action=(0.5, -0.25) if corrected else (1.0, 0.0),
        policy_action=(1.0, 0.0),
        reward=float(step) - 1.5,
        reward_terms={t: 0.125 * k for k, t in enumerate(REWARD_TERMS)},
        terminated=step == STEPS - 1,
        source=SOURCE_EXPERT if corrected else SOURCE_POLICY,
        is_intervention=corrected,
        at_bifurcation=corrected,
        vessel="aorta",
        target_distance_mm=30.0 - step,
    )


def correction(episode: int) -> s.ExpertCorrection:
    return s.ExpertCorrection(
        episode=episode,
        step=3,
        sim_time_s=3 * DT_S,
        bifurcation="renal_l",
        target=s.Pose2((400.0, 300.0), 45.0, 20.0),
        start=s.Pose2((380.0, 310.0), 10.0, 5.0),
        final=s.Pose2((398.0, 301.0), 43.0, 19.0),
        e_trans_start_mm=2.5,
        e_rot_start_deg=35.0,
        e_trans_final_mm=0.25,
        e_rot_final_deg=2.0,
        iterations=2,
        success=True,
        outcome="converged",
        policy_action=(1.0, 0.0),
    )


def fuzzy(episode: int, iteration: int) -> s.FuzzyStep:
    return s.FuzzyStep(
        episode=episode,
        step=3,
        iteration=iteration,
        sim_time_s=3 * DT_S,
        e_trans_mm=2.5 - iteration,
        e_rot_deg=35.0 - 10 * iteration,
        membership_trans=(0.0, 0.0, 0.0, 0.5, 0.5),
        membership_rot=(0.0, 0.0, 0.0, 0.75, 0.25),
        rule_activation=tuple(0.04 * k for k in range(25)),
        translation=0.5,
        rotation=-0.25,
        pose=s.Pose2((390.0, 305.0), 30.0, 12.0),
    )


def perception(episode: int, step: int) -> s.Perception:
    line = np.array([[10.0 + step, 40.0], [20.0, 30.0], [30.0 + step, 20.0]])
    return s.Perception(
        episode=episode,
        step=step,
        sim_time_s=step * DT_S,
        ok=step != 2,
        failure="" if step != 2 else "no_skeleton",
        centerline_px=line,
        perceived=s.Pose2((30.0 + step, 20.0), 60.0, 4.0),
        truth=s.Pose2((30.5 + step, 20.5), 61.0, 4.5),
        skeleton_px=120,
        consecutive_failures=int(step == 2),
        total_failures=int(step >= 2),
    )


def summary(episode: int) -> s.EpisodeSummary:
    return s.EpisodeSummary(
        episode=episode,
        length=STEPS,
        episode_return=sum(step_record(episode, k).reward for k in range(STEPS)),
        success=episode % 2 == 0,
        sim_time_s=STEPS * DT_S,
        failure="" if episode % 2 == 0 else "out_of_view",
        interventions=1,
        corrections=1,
        bifurcation_errors=(s.BifurcationError("renal_l", 0.25, 2.0),),
        seed=100 + episode,
        has_seed=True,
        final_observation=tuple(np.float32(0.5) for _ in OBS_NAMES),
        target_distance_mm=3.0,
    )


def write_episode(rec: Recorder, episode: int, *, frames: bool = True, end: bool = True) -> None:
    """One fake episode with every message type; ``end=False`` leaves it in flight."""
    for k in range(STEPS):
        t = k * DT_S
        if frames:
            rec.write_frame(t, frame(episode, k))
        rec.write_tip(t, (30.0 + k, 20.0), 60.0)
        rec.write_skeleton(t, perception(episode, k).centerline_px)
        rec.write_perception(perception(episode, k))
        if k == 3:
            rec.write_correction(correction(episode))
            for i in range(2):
                rec.write_fuzzy_step(fuzzy(episode, i))
        rec.write_step(step_record(episode, k))
    rec.write_log(STEPS * DT_S, f"episode {episode} done")
    if frames:
        rec.write_frame(STEPS * DT_S, frame(episode, STEPS))
    if end:
        rec.end_episode(summary(episode))


@pytest.fixture
def phantom_file(tmp_path: Path) -> Path:
    src = Path(__file__).resolve().parents[1] / "data" / "example-y.json"
    dst = tmp_path / "example-y.json"
    dst.write_bytes(src.read_bytes())
    return dst


def record(path: Path, episodes: int = 3, **kwargs) -> Path:
    kwargs.setdefault("config", {"policy": "heuristic", "episodes": episodes})
    kwargs.setdefault("seed", 7)
    with Recorder(path, **kwargs) as rec:
        for e in range(episodes):
            write_episode(rec, e)
    return path


@pytest.fixture
def recording(tmp_path: Path, phantom_file: Path) -> Path:
    return record(tmp_path / "run.mcap", phantom=phantom_file)
