"""A recording of the route observation says so: its config's env.observation and the names
of its observation fields, read back with the steps."""

from __future__ import annotations

import dataclasses

import numpy as np

from cathlog import constants as K
from cathlog.datasets.features import observation_meta
from cathlog.record import reader
from cathlog.record import schema as s
from cathlog.record.wrapper import RecordEpisodes
from cathlog.record.writer import Recorder
from cathlog.sim.camera import CameraConfig
from cathlog.sim.env import BifurcationNavEnv, EnvConfig


def test_a_route_recording_names_its_twenty_two_fields(tmp_path):
    config = EnvConfig(
        obs_mode="privileged", observation=K.OBS_ROUTE, camera=CameraConfig(192, 144)
    )
    path = tmp_path / "run.mcap"
    with Recorder(path, config={"env": dataclasses.asdict(config)}, seed=0) as rec:
        env = RecordEpisodes(BifurcationNavEnv(config), rec, frame_every=0)
        obs, _ = env.reset(seed=0)
        seen = []  # s_t of each step
        for _ in range(3):
            seen.append(obs)
            obs, *_ = env.step(np.array([1.0, 0.0], np.float32))
    info = reader.read_info(path)
    assert info.config["env"]["observation"] == K.OBS_ROUTE
    assert info.names[s.KEY_OBS_NAMES] == K.ROUTE_OBS_NAMES
    steps = reader.read_steps(path)
    assert "observation.route_off" in steps.columns and "observation.bend_side" in steps.columns
    remaining = K.ROUTE_OBS_NAMES.index("route_remaining")
    assert steps["observation.route_remaining"].tolist() == [float(o[remaining]) for o in seen]
    assert observation_meta(info.names[s.KEY_OBS_NAMES])["obs_version"] == K.OBS_ROUTE


def test_a_recording_without_a_version_keeps_the_papers_names(tmp_path):
    path = tmp_path / "run.mcap"
    with Recorder(path, config={"env": {"phantom": "renal"}}, seed=0):
        pass
    names = reader.read_info(path).names[s.KEY_OBS_NAMES]
    assert names == K.OBS_NAMES and observation_meta(names)["obs_version"] == K.OBS_PAPER12
