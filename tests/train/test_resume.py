"""Ctrl-C and `cathlog train --resume`: a resumed run is the run that never stopped."""

from __future__ import annotations

import dataclasses

import pandas as pd
import pytest
import torch
from stable_baselines3.common.callbacks import BaseCallback

from cathlog.errors import ConfigError
from cathlog.record.reader import read_corrections, read_episodes, read_steps, recording_files
from cathlog.train.checkpoint import load_checkpoint
from cathlog.train.run import Interrupted, train
from tests.train.conftest import tiny_config


class InterruptAt(BaseCallback):
    """Raises KeyboardInterrupt (as Ctrl-C does) at step ``step`` of episode ``episode``,
    counted from the run's start (the event is the episode count, never the clock)."""

    def __init__(self, episode: int, step: int):
        super().__init__()
        self.episode, self.step, self.done, self.steps = episode, step, 0, 0

    def _on_step(self) -> bool:
        if self.done == self.episode and self.steps == self.step:
            raise KeyboardInterrupt
        self.steps += 1
        if self.locals["dones"][0]:
            self.done, self.steps = self.done + 1, 0
        return True


def _table(frame: pd.DataFrame) -> pd.DataFrame:
    return frame.drop(columns=["file"], errors="ignore").reset_index(drop=True)


@pytest.mark.parametrize(
    ("algo", "expert_choice"), [("sac-eil-gail", "human:scripted"), ("td3", "oracle")]
)
def test_a_resumed_run_equals_the_uninterrupted_one(tmp_path, expert, algo, expert_choice):
    config = tiny_config(tmp_path / "whole", algo, expert=expert_choice, episodes=5)
    whole = train(config, expert=expert)

    cut = dataclasses.replace(config, out=str(tmp_path / "cut"))
    with pytest.raises(Interrupted) as stopped:
        # in episode 3 (0-based), 2 steps in: episodes 0-2 are complete, 3 is dropped
        train(cut, expert=expert, callbacks=(InterruptAt(3, 2),))
    assert stopped.value.episodes == 3 and "--resume" in str(stopped.value)
    assert len(read_episodes(cut.out_dir / "train.mcap")) == 3  # cut back, readable
    again = train(cut, expert=expert, resume=True)

    files = recording_files(cut.out_dir)
    assert [f.name for f in files] == ["train.mcap", "train.resume-001.mcap"]
    for read in (read_steps, read_episodes, read_corrections):
        a, b = _table(read(whole.recording)), _table(read(cut.out_dir))
        assert len(a) > 0 or read is read_corrections
        pd.testing.assert_frame_equal(a, b)
    if expert_choice != "oracle":
        assert len(read_corrections(cut.out_dir)) > 0
    pd.testing.assert_frame_equal(
        pd.read_csv(whole.out / "episodes.csv"), pd.read_csv(again.out / "episodes.csv")
    )
    w, r = load_checkpoint(whole.checkpoint), load_checkpoint(again.checkpoint)
    for (name, a), (_, b) in zip(
        w.model.policy.state_dict().items(), r.model.policy.state_dict().items(), strict=True
    ):
        assert torch.equal(a, b), name
    if w.discriminator_state is not None:
        for name, a in w.discriminator_state.items():
            assert torch.equal(a, r.discriminator_state[name]), name
    assert again.timesteps == whole.timesteps and again.episodes == 5


def test_resume_needs_an_interrupted_run(tmp_path, expert):
    config = tiny_config(tmp_path, "sac", episodes=2)
    train(config, expert=expert)
    with pytest.raises(ConfigError, match="finished"):
        train(config, expert=expert, resume=True)
    with pytest.raises(ConfigError, match=r"no resume/state\.json"):
        train(dataclasses.replace(config, out=str(tmp_path / "none")), resume=True)


def test_an_interrupt_in_the_first_episode_leaves_nothing_to_resume(tmp_path, expert):
    config = tiny_config(tmp_path, "sac", episodes=2)
    with pytest.raises(Interrupted, match="nothing to resume"):
        train(config, expert=expert, callbacks=(InterruptAt(0, 3),))
    assert not (config.out_dir / "train.mcap").exists()
