"""RecordEpisodes over the real env; a SIGKILLed recording process recovers its episodes."""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from cathlog import constants as K
from cathlog.record import reader
from cathlog.record.recover import recover
from cathlog.record.wrapper import RecordEpisodes
from cathlog.record.writer import Recorder

BifurcationNavEnv = pytest.importorskip("cathlog.sim.env").BifurcationNavEnv


def _run(env, episodes: int, seed: int = 0) -> list[dict]:
    rng = np.random.default_rng(seed)
    infos = []
    for i in range(episodes):
        env.reset(seed=seed + i)
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 2))
            infos.append(info)
            done = terminated or truncated
    return infos


def test_every_step_frame_and_episode_is_recorded(tmp_path):
    path = tmp_path / "run.mcap"
    with Recorder(path, seed=0) as rec:
        env = RecordEpisodes(BifurcationNavEnv(), rec, frame_every=2)
        infos = _run(env, episodes=2)
    steps = reader.read_steps(path)
    episodes = reader.read_episodes(path)
    assert len(steps) == len(infos) and episodes.length.sum() == len(infos)
    assert steps.reward.tolist() == pytest.approx(
        [sum(i[f"reward_{t}"] for t in K.REWARD_TERMS) for i in infos]
    )
    assert steps.reward_failure.tolist() == [i["reward_failure"] for i in infos]
    assert episodes.has_seed.all() and episodes.seed.tolist() == [0, 1]
    assert (steps.source == K.SOURCE_POLICY).all() and not steps.is_intervention.any()
    # observation s_t: the first of an episode is the reset observation (no previous action)
    first = steps[steps.step == 0]
    assert (first["observation.prev_translation"] == 0).all()
    frames = list(reader.iter_frames(path, episode=1))
    length = int(episodes.length[1])
    # every 2nd state, and the last (a key frame) whatever its parity
    assert [f.step for f in frames] == sorted({*range(0, length + 1, 2), length})
    assert frames[0].image.shape == (720, 960) and frames[0].image.dtype == np.uint8


@pytest.mark.parametrize("key_frames", [True, False])
def test_key_frames_at_corrections_and_episode_ends(tmp_path, key_frames):
    from cathlog.control.demonstrator import make_demonstrator
    from cathlog.control.rollout import run_episode
    from cathlog.record.frames import FrameConfig

    path = tmp_path / "run.mcap"
    frames = FrameConfig(format="jpeg", every=100, key_frames=key_frames, quality=30)
    expert_env, policy = make_demonstrator(BifurcationNavEnv())
    with Recorder(path, frames=frames) as rec:
        env = RecordEpisodes(expert_env, rec)  # frame_every from the recorder: 100
        for i in range(2):
            run_episode(env, policy, i, i)
    corrections = reader.read_corrections(path)
    episodes = reader.read_episodes(path)
    assert len(corrections) >= 2
    for e, length in zip(episodes.episode, episodes.length, strict=True):
        steps = [f.step for f in reader.iter_frames(path, episode=e)]
        corrected = set(corrections[corrections.episode == e].step)
        assert steps == (sorted({0, *corrected, length}) if key_frames else [0])


def test_recording_does_not_change_the_episodes(tmp_path):
    bare = _run(BifurcationNavEnv(), episodes=2)
    with Recorder(tmp_path / "run.mcap") as rec:
        recorded = _run(RecordEpisodes(BifurcationNavEnv(), rec), episodes=2)
    assert [i[K.INFO_SIM_TIME_S] for i in bare] == [i[K.INFO_SIM_TIME_S] for i in recorded]
    assert [i[K.INFO_TIP_PX].tolist() for i in bare] == [
        i[K.INFO_TIP_PX].tolist() for i in recorded
    ]


def test_record_verb_writes_run_and_config_and_refuses_to_overwrite(tmp_path, capsys):
    from cathlog.commands import record as cli
    from cathlog.errors import RecordingError

    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    argv = ["--episodes", "2", "--out", str(tmp_path), "--frame-every", "0", "--seed", "3"]
    assert cli.main(parser.parse_args(argv)) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.startswith("recorded 2 episodes, success rate") and "run.mcap" in line
    info = reader.read_info(tmp_path / "run.mcap")
    assert info.config["record"]["seed"] == 3 and info.metadata["cathlog"]["phantom_name"]
    assert (tmp_path / "record-config.json").exists()
    with pytest.raises(RecordingError, match=r"--overwrite"):
        cli.main(parser.parse_args(argv))


CHILD = textwrap.dedent(
    """
    import sys, numpy as np
    from cathlog.record.wrapper import RecordEpisodes
    from cathlog.record.writer import Recorder
    from cathlog.sim.env import BifurcationNavEnv
    rec = Recorder(sys.argv[1], seed=0, compression="none")
    print("writer", rec._sink.pid, flush=True)
    env = RecordEpisodes(BifurcationNavEnv(), rec)
    rng = np.random.default_rng(0)
    for i in range(100000):
        env.reset(seed=i)
        done = False
        while not done:
            *_, terminated, truncated, info = env.step(rng.uniform(-1, 1, 2))
            done = terminated or truncated
        print("episode", i, flush=True)
    """
)


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, ended but not yet reaped, does not)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except FileNotFoundError:
        return False


@pytest.mark.slow
def test_sigkilled_recording_recovers_its_complete_episodes(tmp_path):
    path = tmp_path / "run.mcap"
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(path)],
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": os.getcwd()},
    )
    try:
        writer = int(child.stdout.readline().split()[1])
        for _ in range(3):
            assert child.stdout.readline().startswith("episode"), "the child died early"
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=30)
        child.stdout.close()
    # the writer process writes what it was handed, closes the file and ends with its parent
    # the event is the pipe's end (no clock); the deadline only guards a writer that hangs
    deadline = time.monotonic() + 120
    while _alive(writer):
        assert time.monotonic() < deadline, "the writer process outlived its parent"
        time.sleep(0.05)
    with pytest.raises(reader.RecordingError, match="cathlog recover"):
        reader.read_episodes(path)
    report = recover(path)
    assert report.episodes_kept >= 3
    episodes = reader.read_episodes(report.destination)
    assert episodes.episode.tolist() == list(range(report.episodes_kept))
    steps = reader.read_steps(report.destination)
    assert len(steps) == episodes.length.sum()


def test_each_episode_names_its_anatomy_and_a_generated_one_is_attached(tmp_path):
    from cathlog.sim.families import generate

    path = tmp_path / "run.mcap"
    with Recorder(path, seed=0) as rec:
        env = RecordEpisodes(BifurcationNavEnv(phantom="family:renal", obs_mode="privileged"), rec)
        _run(env, episodes=3, seed=5)
        env.reset(seed=5)  # the same anatomy again: attached once
        env.step(np.array([1.0, 0.0]))
    episodes = reader.read_episodes(path)
    assert episodes.phantom.tolist()[:3] == ["renal-5", "renal-6", "renal-7"]
    assert episodes.phantom_family.tolist()[:3] == ["renal"] * 3
    assert episodes.phantom_seed.tolist()[:3] == [5, 6, 7]
    assert (episodes.phantom_attempt >= 0).all() and episodes.phantom_generator.str.len().all()
    attached = [a for a in reader.read_info(path).attachments if a.startswith("phantoms/")]
    assert attached == ["phantoms/renal-5.json", "phantoms/renal-6.json", "phantoms/renal-7.json"]
    assert reader.read_episode_phantom(path, 1) == generate("renal", 6).text


def test_a_hand_made_phantom_is_named_by_its_hash(tmp_path):
    import hashlib

    from cathlog.sim.catalog import load_phantom

    path = tmp_path / "run.mcap"
    with Recorder(path, seed=0) as rec:
        _run(RecordEpisodes(BifurcationNavEnv(obs_mode="privileged"), rec), episodes=1)
    e = reader.read_episodes(path)
    text = load_phantom("renal").source
    assert e.phantom[0] == "renal" and e.phantom_family[0] == "" and e.phantom_seed[0] == -1
    assert e.phantom_sha256[0] == hashlib.sha256(text.encode()).hexdigest()


def test_a_written_correction_record_is_shared_by_a_deep_copy_of_the_info():
    # SB3's DummyVecEnv deep-copies every step's infos; a correction's record is large
    import copy

    from cathlog.record.wrapper import RecordedInfo

    record = RecordedInfo({"steps": [{"memberships": [0.1, 0.9]}]})
    info = {"correction": record, "reward_progress": 1.0}
    copied = copy.deepcopy(info)
    assert copied["correction"] is record and copied is not info
    assert copied["correction"]["steps"][0]["memberships"] == [0.1, 0.9]
