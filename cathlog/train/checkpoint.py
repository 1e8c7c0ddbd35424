"""Checkpoints: an SB3 ``.zip`` with cathlog's config and discriminator inside, loaded safely.

**Format.** A checkpoint is what ``model.save`` writes (``data``: the model's attributes as
JSON; ``policy.pth``, ``*.optimizer.pth``, ``pytorch_variables.pth``: torch tensors) plus two
members SB3's loader ignores: ``cathlog-checkpoint.json`` (format, algorithm, learner, episode,
the full training config) and, for the GAIL variants, ``cathlog-discriminator.pt`` (its
``state_dict``). It is written to memory and renamed into place, so a checkpoint on disk is
always complete. ``SAC.load`` / ``TD3.load`` read it as a plain SB3 checkpoint.

**What SB3's loader executes.** ``BaseAlgorithm.load`` calls ``save_util.load_from_zip_file``:
every ``.pth`` is read with ``torch.load(weights_only=True)`` (tensors only, no code), but in
``data`` every entry that was not JSON-serialisable when saved is a base64 *cloudpickle*
(``{":type:": ..., ":serialized:": ...}``) and ``json_to_data`` unpickles it, which runs
whatever code the file names. For SAC and TD3 those entries are ``policy_class``,
``observation_space``, ``action_space``, ``lr_schedule``, ``train_freq``,
``replay_buffer_class``, ``_last_obs``, ``_last_original_obs``, ``_last_episode_starts``,
``ep_info_buffer``, ``ep_success_buffer``, and ``action_noise`` / ``policy_kwargs`` /
``replay_buffer_kwargs`` when they hold objects. ``json_to_data`` skips unpickling any key given
in ``custom_objects``.

**What cathlog does.** :func:`load_checkpoint` reads the file once into memory, parses ``data``
with ``json`` alone, and builds a ``custom_objects`` entry for *every* pickled key from trusted
code: the policy class of the learner, the spaces rebuilt from the shape, dtype and bounds
SB3 writes beside each pickle in plain JSON, a constant learning-rate schedule, no noise, no
episode buffers, a plain one-slot replay buffer. A pickled entry it has no replacement for is
refused (:class:`CheckpointError`), never unpickled; then SB3 loads the same bytes with those
``custom_objects``. Nothing from the file is unpickled and tensors load with
``weights_only=True``. ``cathlog eval``, ``cathlog record --policy PATH.zip`` and
``cathlog sim --policy PATH.zip`` all load through here.
"""

from __future__ import annotations

import io
import json
import os
import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cathlog import constants as K
from cathlog.errors import CheckpointError

META_MEMBER = "cathlog-checkpoint.json"
DISCRIMINATOR_MEMBER = "cathlog-discriminator.pt"  # not .pth: SB3's loader would take it
FORMAT = "cathlog.checkpoint/1"
FINAL_NAME = "final.zip"

_POLICY_MODULES = {
    "stable_baselines3.sac.policies": "sac",
    "stable_baselines3.td3.policies": "td3",
}
_NUMBER = re.compile(r"[-+]?(?:inf|nan|\d+\.?\d*(?:[eE][-+]?\d+)?|\.\d+(?:[eE][-+]?\d+)?)")


@dataclass(frozen=True)
class CheckpointInfo:
    """What a checkpoint says about itself (read without loading the model)."""

    path: Path
    learner: str  # sac | td3
    algorithm: str  # the registered name (td3, sac, sac-gail, ...); the learner for plain SB3
    episode: int = -1  # episodes trained when saved; -1 unknown
    config: dict[str, Any] = field(default_factory=dict)  # the TrainConfig as saved ({} if none)
    has_discriminator: bool = False
    # the observation version its policy acts on (cathlog.constants.OBS_VERSIONS); checkpoints
    # saved before versions were recorded are "paper12", the only observation there was
    observation: str = K.OBS_PAPER12

    @property
    def seed(self) -> int | None:
        return self.config.get("seed")

    @property
    def phantom(self) -> str:
        return str(self.config.get("env", {}).get("phantom", ""))


@dataclass
class Checkpoint:
    info: CheckpointInfo
    model: Any  # stable_baselines3 SAC or TD3, ready for predict()
    discriminator_state: dict[str, Any] | None = None


# --- saving --------------------------------------------------------------------------------------


def save_checkpoint(
    model: Any,
    path: str | os.PathLike[str],
    *,
    algorithm: str,
    learner: str,
    episode: int,
    config: dict[str, Any],
    discriminator: Any = None,
) -> Path:
    """Write ``model`` (+ cathlog's metadata and the discriminator) to ``path`` atomically."""
    import torch

    path = Path(path)
    buf = io.BytesIO()
    model.save(buf)
    meta = {
        "format": FORMAT,
        "algorithm": algorithm,
        "learner": learner,
        "episode": episode,
        "observation": observation_of(config),
        "config": config,
    }
    with zipfile.ZipFile(buf, mode="a") as archive:
        archive.writestr(META_MEMBER, json.dumps(meta, indent=2, default=str))
        if discriminator is not None:
            d = io.BytesIO()
            torch.save(discriminator.state_dict(), d)
            archive.writestr(DISCRIMINATOR_MEMBER, d.getvalue())
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_bytes(buf.getvalue())
    os.replace(tmp, path)
    return path


def observation_of(config: dict[str, Any]) -> str:
    """The observation version of a training config's env ("paper12" where it has none)."""
    env = config.get("env") if isinstance(config, dict) else None
    return str(env.get("observation") or K.OBS_PAPER12) if isinstance(env, dict) else K.OBS_PAPER12


def check_observation(info: CheckpointInfo, observation: str, flag: str = "--checkpoint") -> None:
    """Refuse to act with a checkpoint on another observation than the one it was trained on:
    its network would read other fields (or as many fields meaning other things)."""
    if info.observation == observation:
        return
    trained = K.OBS_VERSIONS.get(info.observation)
    fields = f"{len(trained)} fields" if trained else "fields this cathlog does not know"
    raise CheckpointError(
        f"{flag} {info.path}: trained on observation {info.observation!r} ({fields}), but this "
        f"env's observation is {observation!r} ({len(K.obs_names(observation))} fields); run it "
        f"with --observation {info.observation}, or train a checkpoint on {observation!r}"
    )


# --- reading -------------------------------------------------------------------------------------


def resolve_checkpoint(path: str | os.PathLike[str], flag: str = "--checkpoint") -> Path:
    """A checkpoint file, or a run folder's final checkpoint (``checkpoints/final.zip``);
    ``flag`` names the option the path came from in the error."""
    p = Path(path)
    if p.is_dir():
        final = p / "checkpoints" / FINAL_NAME
        if final.is_file():
            return final
        raise CheckpointError(
            f"{flag} {str(p)!r} is a folder without checkpoints/{FINAL_NAME}; give a "
            "checkpoint .zip or the folder of a finished `cathlog train` run"
        )
    if not p.is_file():
        raise CheckpointError(
            f"{flag} {str(p)!r}: no such file; give a .zip written by `cathlog train` "
            "(or by stable-baselines3's model.save) or a run folder"
        )
    return p


def _open(path: Path) -> tuple[bytes, zipfile.ZipFile]:
    raw = path.read_bytes()
    try:
        return raw, zipfile.ZipFile(io.BytesIO(raw))
    except zipfile.BadZipFile:
        raise CheckpointError(
            f"{path}: not a checkpoint (not a zip archive); it may be truncated or another "
            "file; train again or give the .zip that `cathlog train` wrote"
        ) from None


def _data(path: Path, archive: zipfile.ZipFile) -> dict[str, Any]:
    try:
        data = json.loads(archive.read("data").decode())
    except KeyError:
        raise CheckpointError(
            f"{path}: no 'data' entry: not a stable-baselines3 checkpoint, or truncated"
        ) from None
    except (zipfile.BadZipFile, UnicodeDecodeError, json.JSONDecodeError, OSError) as err:
        raise CheckpointError(f"{path}: its 'data' entry is corrupt ({err})") from None
    if not isinstance(data, dict):
        raise CheckpointError(f"{path}: its 'data' entry is not a JSON object")
    return data


def _meta(path: Path, archive: zipfile.ZipFile) -> dict[str, Any]:
    if META_MEMBER not in archive.namelist():
        return {}
    try:
        meta = json.loads(archive.read(META_MEMBER).decode())
    except (zipfile.BadZipFile, UnicodeDecodeError, json.JSONDecodeError, OSError) as err:
        raise CheckpointError(f"{path}: its {META_MEMBER} is corrupt ({err})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CheckpointError(
            f"{path}: {META_MEMBER} is not of format {FORMAT!r}; this cathlog cannot read it"
        )
    return meta


def _learner(path: Path, data: dict[str, Any], meta: dict[str, Any]) -> str:
    entry = data.get("policy_class")
    module = entry.get("__module__", "") if isinstance(entry, dict) else ""
    from_file = _POLICY_MODULES.get(module)
    learner = meta.get("learner") or from_file
    if learner not in ("sac", "td3") or (from_file and from_file != learner):
        raise CheckpointError(
            f"{path}: not a SAC or TD3 checkpoint (policy module {module!r}); cathlog acts "
            "with stable-baselines3 SAC and TD3 policies"
        )
    return learner


def read_checkpoint_info(
    path: str | os.PathLike[str], flag: str = "--checkpoint"
) -> CheckpointInfo:
    """The checkpoint's learner, algorithm, episode and config, from JSON only."""
    p = resolve_checkpoint(path, flag)
    _raw, archive = _open(p)
    with archive:
        data, meta = _data(p, archive), _meta(p, archive)
        learner = _learner(p, data, meta)
        return CheckpointInfo(
            path=p,
            learner=learner,
            algorithm=str(meta.get("algorithm") or learner),
            episode=int(meta.get("episode", -1)),
            config=dict(meta.get("config") or {}),
            has_discriminator=DISCRIMINATOR_MEMBER in archive.namelist(),
            observation=str(meta.get("observation") or K.OBS_PAPER12),
        )


def load_checkpoint(
    path: str | os.PathLike[str], *, device: str = "cpu", flag: str = "--checkpoint"
) -> Checkpoint:
    """Load a SAC or TD3 checkpoint without unpickling anything from it (module docstring)."""
    import torch
    from stable_baselines3 import SAC, TD3

    p = resolve_checkpoint(path, flag)
    raw, archive = _open(p)
    with archive:
        data, meta = _data(p, archive), _meta(p, archive)
        learner = _learner(p, data, meta)
        custom = safe_objects(p, data, learner)
        disc_state = None
        if DISCRIMINATOR_MEMBER in archive.namelist():
            try:
                disc_state = torch.load(
                    io.BytesIO(archive.read(DISCRIMINATOR_MEMBER)), weights_only=True
                )
            except Exception as err:  # torch raises many types for a bad file
                raise CheckpointError(f"{p}: the discriminator is corrupt ({err})") from None
    cls = {"sac": SAC, "td3": TD3}[learner]
    try:
        model = cls.load(io.BytesIO(raw), custom_objects=custom, device=device)
    except CheckpointError:
        raise
    except Exception as err:  # SB3 raises KeyError, ValueError, RuntimeError, zip errors
        raise CheckpointError(
            f"{p}: cannot load as a {learner.upper()} checkpoint ({type(err).__name__}: "
            f"{str(err)[:300]}); it may be corrupt or from another stable-baselines3 version"
        ) from None
    info = CheckpointInfo(
        path=p,
        learner=learner,
        algorithm=str(meta.get("algorithm") or learner),
        episode=int(meta.get("episode", -1)),
        config=dict(meta.get("config") or {}),
        has_discriminator=disc_state is not None,
        observation=str(meta.get("observation") or K.OBS_PAPER12),
    )
    return Checkpoint(info=info, model=model, discriminator_state=disc_state)


# --- the replacements for every pickled entry -----------------------------------------------


def _pickled(entry: Any) -> bool:
    return isinstance(entry, dict) and ":serialized:" in entry


def safe_objects(path: Path, data: dict[str, Any], learner: str) -> dict[str, Any]:
    """``custom_objects`` replacing every cloudpickled entry of ``data`` with trusted objects;
    a :class:`CheckpointError` for a pickled entry cathlog cannot replace."""
    from stable_baselines3.common.buffers import ReplayBuffer
    from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit
    from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule
    from stable_baselines3.sac.policies import SACPolicy
    from stable_baselines3.td3.policies import TD3Policy

    lr = data.get("learning_rate")
    lr = float(lr) if isinstance(lr, int | float) else 0.0  # inference only: never stepped
    custom: dict[str, Any] = {
        "policy_class": {"sac": SACPolicy, "td3": TD3Policy}[learner],
        "lr_schedule": FloatSchedule(ConstantSchedule(lr)),
        "train_freq": TrainFreq(1, TrainFrequencyUnit.STEP),
        "replay_buffer_class": ReplayBuffer,
        "replay_buffer_kwargs": {},
        "buffer_size": 1,  # a loaded policy acts; it does not need SB3 to allocate a buffer
        "action_noise": None,
        "_last_obs": None,
        "_last_original_obs": None,
        "_last_episode_starts": None,
        "ep_info_buffer": None,
        "ep_success_buffer": None,
    }
    for key in ("observation_space", "action_space"):
        custom[key] = _box(path, key, data.get(key))
    if _pickled(data.get("policy_kwargs")):
        custom["policy_kwargs"] = _policy_kwargs(path, data["policy_kwargs"])
    unknown = sorted(k for k, v in data.items() if _pickled(v) and k not in custom)
    if unknown:
        raise CheckpointError(
            f"{path}: its 'data' holds pickled entries cathlog has no safe replacement for "
            f"({', '.join(unknown)}); they would run code from the file when loaded, so the "
            "checkpoint is refused. Was it written by `cathlog train`, or altered since?"
        )
    return custom


def _box(path: Path, key: str, entry: Any):
    """A gymnasium Box from the plain-JSON fields SB3 writes beside a pickled space."""
    import gymnasium as gym

    if not isinstance(entry, dict):
        raise CheckpointError(f"{path}: no {key} in 'data'; not a stable-baselines3 checkpoint")
    if not str(entry.get(":type:", "")).endswith("spaces.box.Box'>"):
        raise CheckpointError(
            f"{path}: {key} is {entry.get(':type:')!r}; cathlog's policies act in Box spaces"
        )
    try:
        shape = tuple(int(n) for n in entry["_shape"])
        dtype = np.dtype(str(entry.get("dtype", "float32")))
        low = _numbers(entry["low"], shape).astype(dtype)
        high = _numbers(entry["high"], shape).astype(dtype)
    except (KeyError, TypeError, ValueError) as err:
        raise CheckpointError(
            f"{path}: {key} has no readable shape and bounds ({err}); cannot rebuild it safely"
        ) from None
    return gym.spaces.Box(low=low, high=high, shape=shape, dtype=dtype)


def _numbers(text: Any, shape: tuple[int, ...]) -> np.ndarray:
    """numpy's printed array (``'[-1. -1.]'``) back to an array of ``shape``."""
    values = [float(x) for x in _NUMBER.findall(str(text))]
    n = int(np.prod(shape))
    if len(values) != n:
        raise ValueError(f"expected {n} numbers, read {len(values)} from {str(text)[:60]!r}")
    return np.array(values, np.float64).reshape(shape)


_ACTIVATIONS = ("ReLU", "Tanh", "ELU", "LeakyReLU", "SiLU", "GELU", "Sigmoid")


def _policy_kwargs(path: Path, entry: dict[str, Any]) -> dict[str, Any]:
    """policy_kwargs pickled because of an activation class: rebuilt from its JSON fields."""
    from torch import nn

    out: dict[str, Any] = {}
    for key, value in entry.items():
        if key.startswith(":"):
            continue
        if key == "activation_fn":
            name = str(value).rsplit(".", 1)[-1].rstrip("'>")
            if name not in _ACTIVATIONS:
                raise CheckpointError(f"{path}: policy_kwargs.activation_fn {value!r} unknown")
            out[key] = getattr(nn, name)
        elif key in (
            "net_arch",
            "use_sde",
            "log_std_init",
            "n_critics",
            "share_features_extractor",
        ):
            out[key] = value
        else:
            raise CheckpointError(
                f"{path}: policy_kwargs.{key} = {str(value)[:60]!r} cannot be rebuilt without "
                "unpickling it; the checkpoint is refused"
            )
    return out
