"""Load a cathlog LeRobot dataset into the transitions that training needs.

::

    t = load_transitions("datasets/expert")              # every step, numpy
    t = load_transitions("datasets/eil", select="expert", as_torch=True)  # intervention steps
    demo = load_expert_transitions("datasets/expert")    # what GAIL's discriminator reads

The dataset is opened with LeRobot's ``LeRobotDataset(repo_id, root=..., video_backend="pyav")``
offline; only the vector columns are read (no image or video is decoded), so loading a
dataset is quick whatever its images.

Which data is expert data. A dataset converted from ``cathlog record --policy expert``
recordings is a demonstration: every step of it (the demonstrator's pushes between
junctions and the fuzzy controller's corrections at them) is expert data, and
``dataset_info(root)["expert"]["demonstration"]`` is True (every source run's ``run`` record
names ``policy = expert``). In any other dataset (a policy's run with expert-in-the-loop
corrections) only the intervention steps are. :func:`load_expert_transitions` returns
exactly that selection and refuses a dataset that has none.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from cathlog import constants as K
from cathlog import untrusted
from cathlog.datasets.convert import CATHLOG_FORMAT, CATHLOG_META
from cathlog.errors import ConfigError, DatasetError

LOAD_SELECTS = ("all", "expert")
EXPERT_POLICY = "expert"  # the `run` record's policy of `cathlog record --policy expert`

_COLUMNS = {
    "observations": K.LR_OBS_STATE,
    "actions": K.LR_ACTION,
    "rewards": K.LR_REWARD,
    "next_observations": K.LR_NEXT_OBS_STATE,
    "terminated": K.LR_TERMINATED,
    "truncated": K.LR_TRUNCATED,
    "is_intervention": K.LR_IS_INTERVENTION,
    "policy_actions": K.LR_POLICY_ACTION,
    "episode_index": "episode_index",
}
_DTYPES = {
    "terminated": np.bool_,
    "truncated": np.bool_,
    "is_intervention": np.bool_,
    "episode_index": np.int64,
}


class Transitions(NamedTuple):
    """N transitions (s_t, a_t, r_t, s_{t+1}, ...), in dataset order (episode by episode)."""

    observations: Any  # (N, obs_dim) float32, s_t
    actions: Any  # (N, 2) float32: the EXECUTED action, the env's normalised [-1, 1] space
    rewards: Any  # (N,) float32, the env reward r_t
    next_observations: Any  # (N, obs_dim) float32, s_{t+1}; at an episode's end its final obs
    terminated: Any  # (N,) bool: ended by success or failure (no bootstrap)
    truncated: Any  # (N,) bool: the time limit (bootstrap continues)
    is_intervention: Any  # (N,) bool: the expert / fuzzy controller acted in this step
    policy_actions: Any  # (N, 2) float32: what the policy proposed (= actions off corrections)
    episode_index: Any  # (N,) int64: the dataset's episode index
    obs_names: tuple[str, ...]

    @property
    def dones(self) -> Any:
        """(N,) bool: terminated or truncated (the episode's last step)."""
        return self.terminated | self.truncated

    def select(self, mask: Any) -> Transitions:
        """The transitions where ``mask`` ((N,) bool) is true."""
        return Transitions(*(getattr(self, f)[mask] for f in _COLUMNS), self.obs_names)

    def to_torch(self) -> dict[str, Any]:
        """Every array field as a torch tensor (float32, bool, int64), on the CPU."""
        import torch

        return {f: torch.as_tensor(np.asarray(getattr(self, f))) for f in _COLUMNS}


# --- metadata ----------------------------------------------------------------------------
def _cathlog_meta(root: Path) -> dict[str, Any]:
    if not (root / "meta" / "info.json").is_file():
        raise DatasetError(
            f"{root} is not a LeRobot dataset (no meta/info.json); make one from recordings "
            "with `cathlog convert REC.mcap --out DIR`"
        )
    path = root / CATHLOG_META
    if not path.is_file():
        raise DatasetError(
            f"{root} is a LeRobot dataset but not one cathlog converted (no {CATHLOG_META}); "
            "expected the output of `cathlog convert`"
        )

    doc = untrusted.read_json_object(path, error=DatasetError, what="dataset metadata")
    if doc.get("format") != CATHLOG_FORMAT:
        raise DatasetError(
            f"{path} has format {doc.get('format')!r}; this cathlog reads {CATHLOG_FORMAT!r}: "
            "convert the recordings again"
        )
    return doc


def _expert_summary(doc: dict[str, Any]) -> dict[str, Any]:
    policies = [src.get("run", {}).get("policy", "") for src in doc["sources"]]
    demonstration = bool(policies) and all(p == EXPERT_POLICY for p in policies)
    interventions = int(doc["counts"]["intervention_frames"])
    return {
        "demonstration": demonstration,
        "policies": sorted(set(policies)),
        "intervention_frames": interventions,
        "has_expert_data": demonstration
        or interventions > 0
        or any(p == EXPERT_POLICY for p in policies),
    }


def dataset_info(root: str | os.PathLike[str]) -> dict[str, Any]:
    """What a cathlog dataset holds and where it came from.

    Keys: ``root``, ``repo_id``, ``fps``, ``episodes``, ``frames``, ``features`` (LeRobot's),
    ``obs_names``, ``action_names``, ``reward_terms``, ``images``, ``select``, ``phantom``,
    ``task``, ``counts``, ``expert`` (``demonstration``, ``policies``,
    ``intervention_frames``, ``has_expert_data``: see the module docstring), ``sources``
    (per file: ``file``, ``sha256``, ``bytes``, ``cathlog_version``, ``git_commit``,
    ``schema_version``, ``run`` (kind, algorithm, policy, phantom, seed, ...), ``config``,
    ``recovered``, ...), ``episode_sources`` (per dataset episode: its source index and
    recorded episode) and ``config`` (the convert config).
    """
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    root = Path(root)
    doc = _cathlog_meta(root)
    meta = LeRobotDatasetMetadata(doc["repo_id"], root=root)
    return {
        "root": str(root),
        "repo_id": doc["repo_id"],
        "fps": meta.fps,
        "episodes": meta.total_episodes,
        "frames": meta.total_frames,
        "features": meta.features,
        "obs_names": tuple(doc["obs_names"]),
        "action_names": tuple(doc["action_names"]),
        "reward_terms": tuple(doc["reward_terms"]),
        "images": doc["images"],
        "select": doc["select"],
        "phantom": doc["phantom"],
        "task": doc["task"],
        "counts": doc["counts"],
        "expert": _expert_summary(doc),
        "sources": doc["sources"],
        "episode_sources": doc["episodes"],
        "config": doc["config"],
    }


# --- transitions -------------------------------------------------------------------------
def _check_names(root: Path, stored: tuple[str, ...], expected: Sequence[str] | None) -> None:
    if expected is None or tuple(expected) == stored:
        return
    raise DatasetError(
        f"dataset {root} has {len(stored)} observation fields {list(stored)}, but "
        f"{len(expected)} fields {list(expected)} are expected (the env's observation); "
        "convert recordings made with this env, or pass obs_names=None to skip the check"
    )


def _read_columns(root: Path, repo_id: str) -> dict[str, np.ndarray]:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset(repo_id, root=root, video_backend="pyav")
    table = ds.hf_dataset.with_format("arrow")[:]
    out = {}
    for field, column in _COLUMNS.items():
        values = table.column(column).combine_chunks()
        if hasattr(values, "flatten"):  # a fixed-length list per row
            flat = values.flatten().to_numpy(zero_copy_only=False)
            out[field] = flat.reshape(len(values), -1)
        else:
            out[field] = values.to_numpy(zero_copy_only=False)
    return out


def load_transitions(
    root: str | os.PathLike[str],
    repo_id: str | None = None,
    *,
    select: str = "all",
    obs_names: Sequence[str] | None = K.OBS_NAMES,
    as_torch: bool = False,
) -> Transitions:
    """The transitions of a cathlog dataset: ``select="all"`` every step, ``"expert"`` the
    intervention steps. ``obs_names`` (default: the env's) must equal the dataset's names;
    None skips the check. ``as_torch`` gives torch tensors instead of numpy arrays."""
    if select not in LOAD_SELECTS:
        raise ConfigError(f"select must be one of {LOAD_SELECTS}, got {select!r}")
    root = Path(root)
    doc = _cathlog_meta(root)
    stored = tuple(doc["obs_names"])
    _check_names(root, stored, obs_names)
    columns = _read_columns(root, repo_id or doc["repo_id"])
    arrays = {}
    for field in _COLUMNS:
        values = columns[field]
        if field in ("rewards", "terminated", "truncated", "is_intervention"):
            values = values.reshape(-1)
        # a writable copy: Arrow's buffers are read-only, and torch warns about those
        arrays[field] = np.array(values, dtype=_DTYPES.get(field, np.float32))
    t = Transitions(**arrays, obs_names=stored)
    if select == "expert":
        t = t.select(t.is_intervention)
    if as_torch:
        return Transitions(**t.to_torch(), obs_names=stored)
    return t


def load_expert_transitions(
    root: str | os.PathLike[str],
    repo_id: str | None = None,
    *,
    obs_names: Sequence[str] | None = K.OBS_NAMES,
    as_torch: bool = False,
) -> Transitions:
    """The expert data of a dataset (GAIL's expert samples): every step of the episodes
    recorded with ``--policy expert``, and the intervention steps of the others.

    Raises :class:`DatasetError` when there is none."""
    root = Path(root)
    doc = _cathlog_meta(root)
    t = load_transitions(root, repo_id, obs_names=obs_names)
    policies = [src.get("run", {}).get("policy", "") for src in doc["sources"]]
    demo_episodes = [
        i for i, ep in enumerate(doc["episodes"]) if policies[ep["source"]] == EXPERT_POLICY
    ]
    mask = np.isin(t.episode_index, demo_episodes) | t.is_intervention
    if not mask.any():
        raise DatasetError(
            f"dataset {root} holds no expert data: its source runs' policies are "
            f"{sorted(set(policies))} (not {EXPERT_POLICY!r}) and none of its "
            f"{len(t.rewards)} steps is an intervention; convert recordings of "
            "`cathlog record --policy expert` (README: the expert dataset)"
        )
    t = t.select(mask)
    if as_torch:
        return Transitions(**t.to_torch(), obs_names=t.obs_names)
    return t
