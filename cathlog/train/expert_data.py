"""The expert dataset as the trainer uses it: arrays of (s, a, r, s', done), checked once.

GAIL's discriminator takes its positives from here, and ``sac-eil-gail-pre`` its warm start.
The dataset is a LeRobot dataset written by ``cathlog convert`` from recordings of the expert
demonstrator (``cathlog record --policy expert``); :func:`load_expert_data` reads it with
``cathlog.datasets.load_expert_transitions`` and refuses, with one error naming ``--expert-data``, a
folder that is missing, whose observations are not this env's (size or names), or that holds
no expert episode.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from cathlog import constants as K
from cathlog import datasets
from cathlog.errors import DatasetError, ExpertDataError


class ExpertData(NamedTuple):
    """Expert transitions in the env's spaces (actions executed, normalised to [-1, 1])."""

    observations: np.ndarray  # (N, obs_dim) float32
    actions: np.ndarray  # (N, act_dim) float32
    rewards: np.ndarray  # (N,) float32, the env reward r_env
    next_observations: np.ndarray  # (N, obs_dim) float32
    dones: np.ndarray  # (N,) float32: 1 where the episode terminated (not truncated)
    is_intervention: np.ndarray  # (N,) bool: the step was an expert correction
    episodes: int  # how many episodes the transitions come from
    source: str = ""  # where they were read from

    @property
    def size(self) -> int:
        """The number of transitions (``len()`` of a NamedTuple counts its fields)."""
        return int(self.observations.shape[0])


def from_transitions(t: Any, source: str = "") -> ExpertData:
    """An :class:`ExpertData` from ``cathlog.datasets.Transitions`` (numpy arrays)."""
    obs = np.asarray(t.observations, np.float32)
    n = obs.shape[0]
    episodes = len(np.unique(np.asarray(t.episode_index))) if n else 0
    return ExpertData(
        observations=obs,
        actions=np.asarray(t.actions, np.float32).reshape(n, -1),
        rewards=np.asarray(t.rewards, np.float32).reshape(n),
        next_observations=np.asarray(t.next_observations, np.float32).reshape(n, -1),
        dones=np.asarray(t.terminated, np.float32).reshape(n),
        is_intervention=np.asarray(t.is_intervention, bool).reshape(n),
        episodes=episodes,
        source=source,
    )


def check_expert_data(
    data: ExpertData,
    obs_names: tuple[str, ...] = K.OBS_NAMES,
    act_dim: int = len(K.ACTION_NAMES),
    names: tuple[str, ...] | None = None,
) -> ExpertData:
    """Refuse data that does not fit the env: observation names or size, action size, no
    transitions, non-finite values. ``names``: the dataset's observation names, if known."""
    where = f"--expert-data {data.source}" if data.source else "the expert data"
    if names is not None and tuple(names) != tuple(obs_names):
        raise ExpertDataError(
            f"{where}: observation names {list(names)} are not this env's {list(obs_names)}; "
            "convert a recording made with this version of cathlog (cathlog record --policy "
            "expert, then cathlog convert)"
        )
    if data.size == 0:
        raise ExpertDataError(
            f"{where}: no expert transitions; record the demonstrator with `cathlog record "
            "--policy expert --episodes N` and convert it with `--select all`"
        )
    if data.observations.shape[1] != len(obs_names):
        raise ExpertDataError(
            f"{where}: observations have {data.observations.shape[1]} values, this env's have "
            f"{len(obs_names)} ({', '.join(obs_names)}); convert a recording of this env"
        )
    if data.actions.shape[1] != act_dim:
        raise ExpertDataError(
            f"{where}: actions have {data.actions.shape[1]} values, expected {act_dim} "
            f"({', '.join(K.ACTION_NAMES)})"
        )
    arrays = (data.observations, data.actions, data.rewards, data.next_observations)
    if not all(np.isfinite(a).all() for a in arrays):
        raise ExpertDataError(f"{where}: holds NaN or infinite values; convert it again")
    return data


def load_expert_data(root: str | Path, obs_names: tuple[str, ...] = K.OBS_NAMES) -> ExpertData:
    """The expert data of the LeRobot dataset at ``root``, checked against this env: every
    step of its demonstrator episodes and the corrections of any other episode
    (``cathlog.datasets.load_expert_transitions``)."""
    root = Path(root)
    if not root.is_dir():
        raise ExpertDataError(
            f"--expert-data {str(root)!r}: no such dataset folder; make one with `cathlog "
            "record --policy expert --episodes N` and `cathlog convert`"
        )

    try:
        names = tuple(datasets.dataset_info(root)["obs_names"])
        if names != tuple(obs_names):
            raise ExpertDataError(
                f"--expert-data {root}: observation names {list(names)} are not this env's "
                f"{list(obs_names)}; convert a recording made with this version of cathlog"
            )
        t = datasets.load_expert_transitions(root, obs_names=tuple(obs_names))
    except ExpertDataError:
        raise
    except DatasetError as err:
        raise ExpertDataError(f"--expert-data {root}: {err}") from None
    return check_expert_data(from_transitions(t, str(root)), obs_names, names=names)
