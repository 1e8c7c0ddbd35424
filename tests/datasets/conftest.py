"""Tiny synthetic recordings (small frames, a few short episodes) written by the Recorder."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from cathlog.constants import OBS_NAMES, REWARD_TERMS, SOURCE_FUZZY, SOURCE_POLICY
from cathlog.record import schema as s
from cathlog.record.writer import Recorder

DATA = Path(__file__).resolve().parents[1] / "data"
FRAME_SHAPE = (24, 32)
DT_S = 0.7  # sim time per step, s


@dataclass(frozen=True)
class Ep:
    """What one fake episode looks like."""

    length: int = 5
    corrected: tuple[int, ...] = (2,)  # steps the fuzzy loop corrects
    success: bool = True
    truncated: bool = False


def frame(episode: int, step: int) -> np.ndarray:
    rng = np.random.default_rng(1000 * episode + step)
    return rng.integers(0, 256, FRAME_SHAPE, dtype=np.uint8)


def observation(episode: int, step: int, width: int = len(OBS_NAMES)) -> tuple[float, ...]:
    # float32 values that are not round in binary, so a float64 path would show
    return tuple(
        float(np.float32(0.1 * (i + 1) + 0.013 * step + 0.37 * episode)) for i in range(width)
    )


def step_record(episode: int, k: int, ep: Ep, width: int) -> s.Step:
    corrected = k in ep.corrected
    last = k == ep.length - 1
    return s.Step(
        episode=episode,
        step=k,
        sim_time_s=k * DT_S,
        observation=observation(episode, k, width),
        action=(0.3 + 0.01 * k, -0.2) if corrected else (1.0, 0.05 * k),
        policy_action=(1.0, 0.0) if corrected else (1.0, 0.05 * k),
        reward=0.1 + k + 10 * episode + (100.0 if last and ep.success else 0.0),
        reward_terms={t: 0.25 * j + k for j, t in enumerate(REWARD_TERMS)},
        terminated=last and not ep.truncated,
        truncated=last and ep.truncated,
        source=SOURCE_FUZZY if corrected else SOURCE_POLICY,
        is_intervention=corrected,
        is_success=last and ep.success,
        failure="" if not last or ep.success else ("max_steps" if ep.truncated else "push_limit"),
    )


def write_episode(
    rec: Recorder, e: int, ep: Ep, *, frame_every: int = 1, width: int = 12, end: bool = True
) -> None:
    for k in range(ep.length):
        if frame_every and k % frame_every == 0:
            rec.write_frame(k * DT_S, frame(e, k))
        if k in ep.corrected:
            rec.write_correction(
                s.ExpertCorrection(
                    episode=e,
                    step=k,
                    sim_time_s=k * DT_S,
                    bifurcation="j0",
                    target=s.Pose2((10.0, 12.0), 30.0, 5.0),
                    start=s.Pose2(),
                    final=s.Pose2(),
                    e_trans_start_mm=3.0,
                    e_rot_start_deg=40.0,
                    e_trans_final_mm=0.5 + k,
                    e_rot_final_deg=-2.5,
                    iterations=3,
                    success=True,
                    outcome="converged",
                    policy_action=(1.0, 0.0),
                )
            )
            for i in range(3):
                rec.write_fuzzy_step(
                    s.FuzzyStep(
                        episode=e,
                        step=k,
                        iteration=i,
                        sim_time_s=k * DT_S,
                        e_trans_mm=1.0,
                        e_rot_deg=10.0,
                        membership_trans=(0.0,) * 5,
                        membership_rot=(0.0,) * 5,
                        rule_activation=(0.0,) * 25,
                        translation=1.5 + i,
                        rotation=-10.0 * i,
                    )
                )
        rec.write_step(step_record(e, k, ep, width))
    if frame_every and ep.length % frame_every == 0:
        rec.write_frame(ep.length * DT_S, frame(e, ep.length))
    if not end:
        return
    rec.end_episode(
        s.EpisodeSummary(
            episode=e,
            length=ep.length,
            episode_return=0.0,
            success=ep.success,
            sim_time_s=ep.length * DT_S,
            interventions=len(ep.corrected),
            seed=40 + e,
            has_seed=True,
            final_observation=observation(e, 99, width),
        )
    )


def make_recording(
    path: Path,
    episodes: tuple[Ep, ...] = (Ep(), Ep(success=False, corrected=()), Ep(length=4)),
    *,
    policy: str = "expert",
    phantom: Path | None = DATA / "example-y.json",
    frame_every: int = 1,
    names: dict | None = None,
    width: int = 12,
    end: bool = True,
) -> Path:
    """A recording of ``episodes``; ``end=False`` leaves it cut off like a crash."""
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = Recorder(
        path,
        config={"record": {"policy": policy}},
        seed=40,
        phantom=phantom,
        names=names,
        run={s.KEY_RUN_KIND: "record", s.KEY_RUN_POLICY: policy, s.KEY_RUN_ALGORITHM: policy},
        background=False,
        chunk_size=4096,
    )
    for e, ep in enumerate(episodes):
        write_episode(rec, e, ep, frame_every=frame_every, width=width)
    if end:
        rec.close()
    else:
        # an episode in flight: small chunks, so some of it reached the file
        write_episode(rec, len(episodes), Ep(length=8), width=width, end=False)
        rec.abort()
    return path


@pytest.fixture
def recording(tmp_path: Path) -> Path:
    return make_recording(tmp_path / "rec" / "run.mcap")
