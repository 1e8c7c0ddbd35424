"""Small studies for the analysis tests: synthetic training runs, hand-made runs, real ones."""

from __future__ import annotations

from pathlib import Path

import pytest

from cathlog.analysis import synthetic
from cathlog.record import schema as s
from cathlog.record.writer import Recorder

EPISODES = 40


@pytest.fixture(scope="session")
def study_dir(tmp_path_factory) -> Path:
    """3 algorithms x 3 seeds x 40 episodes of synthetic training runs."""
    root = tmp_path_factory.mktemp("study")
    synthetic.write_study(root, ("sac", "sac-eil", "sac-eil-gail"), seeds=3, episodes=EPISODES)
    return root


def summary(episode: int, success: bool, length: int = 5, errors=()) -> s.EpisodeSummary:
    return s.EpisodeSummary(
        episode=episode,
        length=length,
        episode_return=100.0 if success else -150.0,
        success=success,
        sim_time_s=2.0 * length,
        failure="" if success else "max_steps",
        bifurcation_errors=tuple(errors),
    )


def crossing(trans_px: float, rot_px: float, step: int = 1) -> s.BifurcationError:
    return s.BifurcationError(
        "aorta@27.2mm",
        e_trans_mm=0.1163 * trans_px,
        e_rot_deg=rot_px * 3.0,
        kind=s.ERROR_CROSSING,
        e_trans_px=trans_px,
        e_rot_px=-rot_px,  # signed as recorded: the analysis uses magnitudes
        step=step,
        entered="renal_l",
        daughter="renal_l",
        intended=True,
    )


def write_summaries(path: Path, summaries, *, algorithm="sac", seed=0, kind="train", **run):
    """A run whose episodes are exactly ``summaries`` (no steps: metrics read summaries)."""
    run = {"kind": kind, "algorithm": algorithm, "seed": seed, "phantom": "renal", **run}
    with Recorder(path, run=run, seed=seed, background=False) as rec:
        for summary in summaries:
            rec.end_episode(summary)
    return path
