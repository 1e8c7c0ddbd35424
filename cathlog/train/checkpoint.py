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

**An allowlist of ``data`` keys.** SB3's ``load`` copies every ``data`` entry onto the model
(``model.__dict__.update(data)``) and, when no env is passed, calls ``gym.make`` on a plain
``data["env"]`` string: a file naming ``"env": "this:CartPole-v1"`` would import the module
``this``. So only the keys SB3 2.x writes for SAC and TD3 (:data:`DATA_KEYS`) may appear,
``env`` is always replaced by None, and containers may appear only where SB3 writes them;
anything else is refused before SB3 sees the file. The file's size, its members' unpacked
size and the JSON depth of ``data`` and ``cathlog-checkpoint.json`` are bounded by
:mod:`cathlog.untrusted` (``--limit checkpoint_bytes=...``).

**The phantom.** A checkpoint trained on a phantom file carries that file's text as the member
``cathlog-phantom.json`` (its SHA-256 in ``cathlog-checkpoint.json``): :func:`checkpoint_phantom`
returns it, checked, and never opens a path the checkpoint names.
"""

from __future__ import annotations

import hashlib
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
from cathlog import untrusted
from cathlog.errors import CheckpointError
from cathlog.sim.families import is_family
from cathlog.sim.phantom import builtin_names, load_phantom

META_MEMBER = "cathlog-checkpoint.json"
DISCRIMINATOR_MEMBER = "cathlog-discriminator.pt"  # not .pth: SB3's loader would take it
PHANTOM_MEMBER = (
    "cathlog-phantom.json"  # the phantom file trained on (not a built-in, not a family)
)
FORMAT = "cathlog.checkpoint/1"
FINAL_NAME = "final.zip"

_POLICY_MODULES = {
    "stable_baselines3.sac.policies": "sac",
    "stable_baselines3.td3.policies": "td3",
    # cathlog's policies (critic_layer_norm); SAC and TD3 both: the learner from the metadata
    "cathlog.train.learners": "",
}
# every key SB3 2.x writes into ``data`` for SAC and TD3 (``model.save``); nothing else passes
DATA_KEYS = frozenset(
    {
        *("_current_progress_remaining", "_episode_num", "_last_episode_starts", "_last_obs"),
        *("_last_original_obs", "_n_updates", "_num_timesteps_at_start", "_stats_window_size"),
        *("_total_timesteps", "action_noise", "action_space", "batch_size", "buffer_size"),
        *("ep_info_buffer", "ep_success_buffer", "gamma", "gradient_steps", "learning_rate"),
        *("learning_starts", "lr_schedule", "n_envs", "n_steps", "num_timesteps"),
        *("observation_space", "optimize_memory_usage", "policy_class", "policy_kwargs"),
        *("replay_buffer_class", "replay_buffer_kwargs", "sde_sample_freq", "seed"),
        *("start_time", "tau", "tensorboard_log", "train_freq", "use_sde", "use_sde_at_warmup"),
        "verbose",
        # SAC
        *("ent_coef", "target_entropy", "target_update_interval"),
        *("batch_norm_stats", "batch_norm_stats_target"),
        # TD3
        *("policy_delay", "target_noise_clip", "target_policy_noise"),
        *("actor_batch_norm_stats", "actor_batch_norm_stats_target"),
        *("critic_batch_norm_stats", "critic_batch_norm_stats_target"),
        "env",  # written by older SB3 versions; always replaced by None (module docstring)
    }
)
# keys whose plain-JSON value may be a list or an object (every other plain value is a scalar)
_CONTAINER_KEYS = frozenset(
    {
        "policy_kwargs",
        "replay_buffer_kwargs",
        "batch_norm_stats",
        "batch_norm_stats_target",
        "actor_batch_norm_stats",
        "actor_batch_norm_stats_target",
        "critic_batch_norm_stats",
        "critic_batch_norm_stats_target",
    }
)
_POLICY_KWARGS = (
    *("net_arch", "use_sde", "log_std_init", "n_critics", "share_features_extractor"),
    "critic_layer_norm",  # cathlog.train.learners' policies
)
_POLICY_KWARG_TYPES: dict[str, tuple[type, ...]] = {
    "use_sde": (bool,),
    "share_features_extractor": (bool,),
    "critic_layer_norm": (bool,),
    "n_critics": (int,),
    "log_std_init": (int, float),
}


def _check_policy_kwargs(path: Path, kwargs: dict[str, Any]) -> None:
    """The rebuildable policy_kwargs have the types SB3 and cathlog write: a string where a
    flag belongs would be taken as true, a malformed net_arch fails deep in torch."""
    for key, kinds in _POLICY_KWARG_TYPES.items():
        value = kwargs.get(key)
        wrong = isinstance(value, bool) and bool not in kinds
        if value is not None and (wrong or not isinstance(value, kinds)):
            raise CheckpointError(
                f"{path}: policy_kwargs.{key} is {untrusted.printable(repr(value), 40)}, expected "
                f"{' or '.join(k.__name__ for k in kinds)}; the checkpoint was altered or damaged"
            )
    arch = kwargs.get("net_arch")
    layers = list(arch.values()) if isinstance(arch, dict) else [arch]
    if arch is not None and not all(
        isinstance(a, list)
        and all(isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in a)
        for a in layers
    ):
        raise CheckpointError(
            f"{path}: policy_kwargs.net_arch is {untrusted.printable(repr(arch), 60)}, expected "
            "a list of positive layer widths (or SB3's dict of them); the checkpoint was altered "
            "or damaged"
        )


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
    phantom_text: str | None = None  # the attached phantom file, checked by its SHA-256

    @property
    def seed(self) -> int | None:
        return self.config.get("seed")

    @property
    def phantom(self) -> str:
        env = self.config.get("env")
        return str(env.get("phantom", "")) if isinstance(env, dict) else ""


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
    phantom_text = _phantom_text(config)
    if phantom_text is not None:
        meta["phantom_sha256"] = hashlib.sha256(phantom_text.encode()).hexdigest()
    with zipfile.ZipFile(buf, mode="a") as archive:
        archive.writestr(META_MEMBER, json.dumps(meta, indent=2, default=str))
        if phantom_text is not None:
            archive.writestr(PHANTOM_MEMBER, phantom_text)
        if discriminator is not None:
            d = io.BytesIO()
            # CPU tensors whatever the training device, so the file loads anywhere
            torch.save({k: v.cpu() for k, v in discriminator.state_dict().items()}, d)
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


def _phantom_text(config: dict[str, Any]) -> str | None:
    """The text of the phantom file a run trained on; None for a built-in or a family (those
    are cathlog's own: a name is enough)."""

    name = str((config.get("env") or {}).get("phantom", ""))
    if not name or is_family(name) or name.removeprefix("builtin:") in builtin_names():
        return None
    return load_phantom(name).source


def checkpoint_phantom(info: CheckpointInfo) -> tuple[str, str | None]:
    """(name, text) of the phantom a checkpoint trained on: a built-in or a family by name
    (text None), else the text of its attached phantom, checked by its SHA-256. A checkpoint
    naming a phantom file it does not carry is refused: a path inside a checkpoint is never
    opened (it could name ``/dev/zero`` or another user's file)."""

    name = info.phantom
    if not name or is_family(name) or name.removeprefix("builtin:") in builtin_names():
        return name, None
    shown = untrusted.printable(repr(name), 120)
    if info.phantom_text is None:
        raise CheckpointError(
            f"{info.path}: trained on the phantom file {shown}, which it does not carry "
            f"(no {PHANTOM_MEMBER}); cathlog does not open paths named inside a checkpoint: "
            "pass --phantom PATH with the phantom file if you trust it"
        )
    return name, info.phantom_text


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
    raw = untrusted.read_bytes(
        path, limit="checkpoint_bytes", error=CheckpointError, what="checkpoint"
    )
    try:
        archive = zipfile.ZipFile(io.BytesIO(raw))
    except (zipfile.BadZipFile, ValueError, OSError):  # ValueError, OSError: damaged headers
        raise CheckpointError(
            f"{path}: not a checkpoint (not a zip archive); it may be truncated or another "
            "file; train again or give the .zip that `cathlog train` wrote"
        ) from None
    unpacked = sum(item.file_size for item in archive.infolist())
    if unpacked > untrusted.limits().checkpoint_unpacked_bytes:
        archive.close()
        raise untrusted.over_limit(
            CheckpointError,
            path,
            "members",
            f"{unpacked} bytes unpacked",
            "checkpoint_unpacked_bytes",
        )
    return raw, archive


def _member_json(path: Path, archive: zipfile.ZipFile, name: str) -> Any:
    try:
        blob = archive.read(name)
    except KeyError:
        raise
    except Exception as err:  # zipfile, zlib and lzma raise many kinds for a damaged member
        raise CheckpointError(f"{path}: its {name!r} entry is corrupt ({err})") from None
    return untrusted.loads(blob, f"{path}: entry {name!r}", error=CheckpointError)


def _data(path: Path, archive: zipfile.ZipFile) -> dict[str, Any]:
    try:
        data = _member_json(path, archive, "data")
    except KeyError:
        raise CheckpointError(
            f"{path}: no 'data' entry: not a stable-baselines3 checkpoint, or truncated"
        ) from None
    if not isinstance(data, dict):
        raise CheckpointError(f"{path}: its 'data' entry is not a JSON object")
    _check_keys(path, data)
    return data


def _check_keys(path: Path, data: dict[str, Any]) -> None:
    """Only the keys SB3 writes, with plain values of the kinds it writes (module docstring)."""
    unknown = sorted(k for k in data if k not in DATA_KEYS)
    if unknown:
        shown = ", ".join(untrusted.printable(repr(k), 40) for k in unknown[:8])
        raise CheckpointError(
            f"{path}: its 'data' holds keys a SAC or TD3 checkpoint does not have ({shown}); "
            "stable-baselines3 would set them on the model (and import the module a plain "
            "'env' names), so the checkpoint is refused. Was it altered since it was written?"
        )
    for key, value in data.items():
        if key in _CONTAINER_KEYS or _pickled(value) or key == "env":
            continue
        if isinstance(value, dict | list):
            raise CheckpointError(
                f"{path}: its 'data' entry {key!r} is a {type(value).__name__}; "
                "stable-baselines3 writes a plain number, string or null there: refused"
            )
    kwargs = data.get("policy_kwargs")
    if isinstance(kwargs, dict) and not _pickled(kwargs):
        extra = sorted(k for k in kwargs if k not in _POLICY_KWARGS)
        if extra:
            raise CheckpointError(
                f"{path}: policy_kwargs holds {', '.join(map(repr, extra[:8]))}; cathlog "
                f"rebuilds policies from {', '.join(_POLICY_KWARGS)} only: refused"
            )
        _check_policy_kwargs(path, kwargs)


def _meta(path: Path, archive: zipfile.ZipFile) -> dict[str, Any]:
    if META_MEMBER not in archive.namelist():
        return {}
    meta = _member_json(path, archive, META_MEMBER)
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CheckpointError(
            f"{path}: {META_MEMBER} is not of format {FORMAT!r}; this cathlog cannot read it"
        )
    kinds = {"algorithm": str, "learner": str, "episode": int, "config": dict}
    for key, kind in kinds.items():
        value = meta.get(key)
        if value is not None and (not isinstance(value, kind) or isinstance(value, bool)):
            raise CheckpointError(
                f"{path}: {META_MEMBER} field {key!r} is {type(value).__name__}, expected "
                f"{kind.__name__}; the checkpoint was altered or damaged"
            )
    return meta


def _attached_phantom(path: Path, archive: zipfile.ZipFile, meta: dict[str, Any]) -> str | None:
    """The text of the attached phantom, checked by the SHA-256 its metadata holds."""
    if PHANTOM_MEMBER not in archive.namelist():
        return None
    try:
        blob = archive.read(PHANTOM_MEMBER)
    except Exception as err:  # zipfile, zlib and lzma raise many kinds for a damaged member
        raise CheckpointError(f"{path}: its {PHANTOM_MEMBER} is corrupt ({err})") from None
    origin = f"{path}: entry {PHANTOM_MEMBER!r}"
    untrusted.check_size(blob, origin, limit="phantom_bytes", error=CheckpointError)
    if hashlib.sha256(blob).hexdigest() != meta.get("phantom_sha256"):
        raise CheckpointError(
            f"{origin}: its SHA-256 differs from the one {META_MEMBER} records; the "
            "checkpoint was altered or damaged: refused"
        )
    try:
        return blob.decode("utf-8")
    except UnicodeDecodeError:
        raise CheckpointError(f"{origin}: not UTF-8 text") from None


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
            phantom_text=_attached_phantom(p, archive, meta),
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
        phantom_text = _attached_phantom(p, archive, meta)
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
        phantom_text=phantom_text,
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

    # SB3's SACPolicy / TD3Policy, which also build a layer-normed critic (critic_layer_norm)
    from cathlog.train.learners import POLICY_CLASSES

    lr = data.get("learning_rate")
    lr = float(lr) if isinstance(lr, int | float) else 0.0  # inference only: never stepped
    custom: dict[str, Any] = {
        "policy_class": POLICY_CLASSES[learner],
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
        "env": None,  # never the file's: SB3 would gym.make a plain string (module docstring)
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
        elif key in _POLICY_KWARGS:
            out[key] = value
        else:
            raise CheckpointError(
                f"{path}: policy_kwargs.{key} = {str(value)[:60]!r} cannot be rebuilt without "
                "unpickling it; the checkpoint is refused"
            )
    _check_policy_kwargs(path, out)
    return out
