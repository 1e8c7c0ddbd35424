"""A full disk while recording, for every frame format and for a training-style run: one clear
error naming the file, and ``cathlog recover`` keeps every episode that had ended.

The disk fills by a file-size limit on the recording process (RLIMIT_FSIZE, inherited by its
writer process), with SIGXFSZ ignored so that the write fails with EFBIG, as a full disk
fails with ENOSPC: both are an OSError of the write.
"""

from __future__ import annotations

import os
import re
import resource
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from cathlog.cli import main
from cathlog.progress import ENV_EVERY_S
from cathlog.record import reader

pytestmark = pytest.mark.slow

# about 3.5 of the heuristic policy's episodes (~9.6 frames each) in each format, bytes
LIMITS = {
    "raw": 23_000_000,
    "png": 15_000_000,
    "jpeg": 2_600_000,
    "video": 4_400_000,
    "none": 28_000,
}


def _limited(limit: int):
    def preexec() -> None:
        hard = resource.getrlimit(resource.RLIMIT_FSIZE)[1]
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, hard))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG, not a signal that kills

    return preexec


def _run(args: list[str], limit: int) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, *args],
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
        preexec_fn=_limited(limit),
        env={**os.environ, "PYTHONPATH": os.getcwd(), ENV_EVERY_S: "0"},
    )


def _recover(path: Path, tmp_path: Path) -> Path:
    out = tmp_path / "recovered.mcap"
    assert main(["recover", str(path), "-o", str(out)]) == 0
    return out


def _check_recovered(out: Path, ended: int, frames: bool) -> None:
    episodes = reader.read_episodes(out)
    assert ended >= 1 and episodes.episode.tolist() == list(range(ended))
    steps = reader.read_steps(out)
    assert len(steps) == episodes.length.sum()
    decoded = list(reader.iter_frames(out))
    # a frame every state: every step's and each episode's last
    assert len(decoded) == (episodes.length.sum() + ended if frames else 0)
    assert all(f.image.shape == (720, 960) for f in decoded)


@pytest.mark.parametrize("fmt", list(LIMITS))
def test_cathlog_record_on_a_full_disk(tmp_path, fmt):
    out = tmp_path / "run"
    args = ["-m", "cathlog.cli", "record", "--episodes", "60", "--frames", fmt, "--out", str(out)]
    done = _run(args, LIMITS[fmt])
    path = out / "run.mcap"
    assert done.returncode == 2, done.stderr
    errors = [line for line in done.stderr.splitlines() if "error" in line]
    assert errors == [
        f"cathlog record: error: cannot write recording {path}: File too large; free disk "
        f"space or choose another --out (`cathlog recover {path}` keeps the episodes written "
        "so far)"
    ], done.stderr
    # the progress lines say how many episodes had ended: exactly those are kept
    ended = max(int(n) for n in re.findall(r"^record: (\d+)/60", done.stderr, re.M))
    _check_recovered(_recover(path, tmp_path), ended, frames=fmt != "none")


TRAINING = textwrap.dedent(
    """
    import sys
    import numpy as np
    from cathlog.control.demonstrator import make_demonstrator
    from cathlog.control.rollout import run_episode
    from cathlog.record import FrameConfig
    from cathlog.record.wrapper import RecordEpisodes
    from cathlog.record.writer import Recorder
    from cathlog.sim.env import BifurcationNavEnv

    # as a trainer records: every episode, the training preset, expert corrections inside
    expert_env, policy = make_demonstrator(BifurcationNavEnv())
    run = {"kind": "train", "algorithm": "sac-eil", "seed": 0}
    with Recorder(sys.argv[1], frames=FrameConfig.TRAINING, run=run, seed=0) as rec:
        env = RecordEpisodes(expert_env, rec)
        for i in range(100):
            run_episode(env, policy, i, i)
            print("ended", i + 1, flush=True)
    """
)


def test_a_training_run_on_a_full_disk(tmp_path):
    path = tmp_path / "train.mcap"
    done = _run(["-c", TRAINING, str(path)], 1_800_000)  # ~3 demonstrator episodes
    assert done.returncode == 1
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith(f"cathlog.errors.RecordingError: cannot write recording {path}: File")
    assert f"cathlog recover {path}" in last
    ended = max(int(n) for n in re.findall(r"^ended (\d+)", done.stdout, re.M))
    out = _recover(path, tmp_path)
    _check_recovered(out, ended, frames=True)
    corrections = reader.read_corrections(out)
    assert len(corrections) >= ended  # the demonstrator corrects at every junction
    info = reader.read_info(out)
    assert info.metadata["run"]["kind"] == "train"
    assert info.metadata["frames"]["quality"] == "40"
    assert sum(name.endswith(".jpg") for name in info.attachments) >= len(corrections)
