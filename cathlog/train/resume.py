"""Sessions a person can stop: the full training state at the last complete episode, saved on
Ctrl-C and read back by ``cathlog train --resume RUN_DIR``.

**When the state is taken.** :class:`ResumePoint` (an SB3 callback) notes that an episode
ended; at the start of the next rollout (after SB3 stored that episode's last transition and
made its gradient step, before the next action is drawn) it takes a :class:`Snapshot` in
memory: every torch state SB3 saves (policy, its target networks, the optimisers, the entropy
coefficient), the discriminator and its optimiser, the replay buffer's fill level, the
random generators (numpy's and torch's global ones, Python's, the action space's, the GAIL
reward noise's), SB3's counters and the recorder's run clock. Copying ``[64, 64]`` nets and
their Adam states costs well under a millisecond an episode.

**On Ctrl-C** (``KeyboardInterrupt`` anywhere in ``learn``), :func:`write_resume` writes the
last snapshot to ``RUN_DIR/resume/``: ``state.json`` (counters, generators, the per-episode
log), ``torch.pt`` (tensors only, read back with ``weights_only=True``) and ``buffer.npz``
(the replay buffer's filled rows as plain arrays, read with ``allow_pickle=False``: SB3's
``save_replay_buffer`` pickles the buffer object, and loading a pickle runs code from the
file, which cathlog's checkpoints refuse too). The recording is cut back to the snapshot's
last complete episode (:func:`keep_episodes`), so the episode in flight is dropped and
replayed from its start on resume.

**Resuming** rebuilds the run's env and learner from ``train-config.json`` exactly as a
fresh run does, loads the state into them (:func:`restore`), and lets SB3 continue with
``reset_num_timesteps=False``: the next reset is episode ``k`` with its own seed, as it would
have been. The recording continues in ``train.resume-NNN.mcap`` beside ``train.mcap`` (the
run clock and the episode numbers continue; readers take the run folder's files in order).
"""

from __future__ import annotations

import copy
import json
import os
import random
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from cathlog.errors import ConfigError
from cathlog.record import schema as s
from cathlog.record.recover import _copy
from cathlog.train.discriminator import DiscriminatorStats

RESUME_DIR = "resume"
STATE_FILE = "state.json"
TENSOR_FILE = "torch.pt"
BUFFER_FILE = "buffer.npz"
FORMAT = "cathlog.resume/1"
RESUMED_RECORDING = "train.resume-{index:03d}.mcap"  # sorts after train.mcap
# the replay buffer's per-row arrays (SB3's and cathlog's intervention flags)
BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


@dataclass
class Snapshot:
    """The training state at an episode boundary (module docstring)."""

    episodes: int  # complete episodes
    tensors: dict[str, Any]
    generators: dict[str, Any]
    counters: dict[str, Any]
    buffer_pos: int
    buffer_full: bool
    buffer_rows: dict[str, np.ndarray] | None  # a full (wrapping) buffer's copy; else None
    last_obs: np.ndarray
    clock_ns: int  # the recorder's run clock at the next episode's reset
    file_episodes: int  # complete episodes in the recording file being written
    rows: list[dict[str, Any]] = field(default_factory=list)


def _torch_states(model: Any) -> dict[str, Any]:
    """Copies of every state dict and variable SB3 itself saves (``_get_torch_save_params``)."""
    from stable_baselines3.common.save_util import recursive_getattr

    names, variables = model._get_torch_save_params()
    out: dict[str, Any] = {}
    for name in names:
        out[f"state:{name}"] = copy.deepcopy(recursive_getattr(model, name).state_dict())
    for name in variables:
        out[f"var:{name}"] = recursive_getattr(model, name).detach().clone()
    return out


def _gail(model: Any):
    parts = getattr(model, "cathlog_parts", None)
    return parts.gail if parts is not None else None


def _relabel(model: Any):
    return getattr(model.replay_buffer, "relabel", None)


def take_snapshot(model: Any, rows: list[dict], recorder: Any, file_episodes: int) -> Snapshot:
    import torch

    tensors = _torch_states(model)
    tensors["torch_rng"] = torch.get_rng_state()
    gail = _gail(model)
    if gail is not None:
        tensors["disc"] = copy.deepcopy(gail.discriminator.state_dict())
        tensors["disc_optimizer"] = copy.deepcopy(gail.optimizer.state_dict())
    kind, keys, pos, has_gauss, cached = np.random.get_state()  # noqa: NPY002 (SB3's stream)
    generators: dict[str, Any] = {
        "numpy": {"kind": kind, "keys": np.array(keys), "pos": pos, "gauss": [has_gauss, cached]},
        "python": random.getstate(),
        "action_space": copy.deepcopy(model.action_space.np_random.bit_generator.state),
    }
    relabel = _relabel(model)
    if relabel is not None:
        generators["relabel"] = copy.deepcopy(relabel.rng.bit_generator.state)
    counters = {
        "num_timesteps": int(model.num_timesteps),
        "_n_updates": int(model._n_updates),
        "_episode_num": int(model._episode_num),
        "gail_updates": int(gail.updates) if gail is not None else 0,
        "gail_recent": [s.__dict__.copy() for s in gail.recent] if gail is not None else [],
        # SB3's logger holds the last train() call's losses until it dumps them: the
        # per-episode log (callbacks.LearnerProbe) reads them at the next step
        "logger": {
            k: float(v)
            for k, v in model.logger.name_to_value.items()
            if k.startswith("train/") and isinstance(v, int | float)
        },
    }
    buf = model.replay_buffer
    rows_copy = None
    if buf.full:  # new rows overwrite old ones: keep all of them as they are now
        rows_copy = {name: getattr(buf, name).copy() for name in (*BUFFER_ARRAYS, "interventions")}
    return Snapshot(
        episodes=len(rows),
        tensors=tensors,
        generators=generators,
        counters=counters,
        buffer_pos=int(buf.pos),
        buffer_full=bool(buf.full),
        buffer_rows=rows_copy,
        last_obs=np.array(model._last_obs),
        clock_ns=int(recorder.run_clock_ns) if recorder is not None else 0,
        file_episodes=file_episodes,
        rows=copy.deepcopy(rows),
    )


class ResumePoint(BaseCallback):
    """Takes a :class:`Snapshot` after every episode's last gradient step (module docstring).

    ``file_episodes_before``: complete episodes in the run's earlier recording files."""

    def __init__(self, rows: list[dict], recorder: Any, file_episodes_before: int = 0):
        super().__init__()
        self.rows, self.recorder, self.before = rows, recorder, file_episodes_before
        self.snapshot: Snapshot | None = None
        self._ended = False

    def _on_step(self) -> bool:
        self._ended = self._ended or bool(self.locals["dones"][0])
        return True

    def _on_rollout_start(self) -> None:
        if self._ended:
            self._ended = False
            self.snapshot = take_snapshot(
                self.model, self.rows, self.recorder, len(self.rows) - self.before
            )


# --- on disk -------------------------------------------------------------------------------


def write_resume(out: Path, snap: Snapshot, model: Any) -> Path:
    """Write ``snap`` (and the buffer rows it covers) to ``out/resume/``; returns the folder."""
    import torch

    folder = out / RESUME_DIR
    folder.mkdir(parents=True, exist_ok=True)
    buf = model.replay_buffer
    if snap.buffer_rows is not None:
        arrays = dict(snap.buffer_rows)
    else:
        n = snap.buffer_pos
        arrays = {name: getattr(buf, name)[:n] for name in (*BUFFER_ARRAYS, "interventions")}
    numpy_state = snap.generators["numpy"]
    state = {
        "format": FORMAT,
        "episodes": snap.episodes,
        "counters": snap.counters,
        "buffer": {"pos": snap.buffer_pos, "full": snap.buffer_full},
        "generators": {
            "numpy": {k: v for k, v in numpy_state.items() if k != "keys"},
            "python": [
                snap.generators["python"][0],
                list(snap.generators["python"][1]),
                snap.generators["python"][2],
            ],
            **{k: v for k, v in snap.generators.items() if k not in ("numpy", "python")},
        },
        "clock_ns": snap.clock_ns,
        "file_episodes": snap.file_episodes,
        "rows": snap.rows,
    }
    _atomic(
        folder / BUFFER_FILE,
        lambda f: np.savez(f, **arrays, last_obs=snap.last_obs, numpy_keys=numpy_state["keys"]),
    )
    _atomic(folder / TENSOR_FILE, lambda f: torch.save(snap.tensors, f))
    # state.json last: its presence says the folder is complete
    _atomic(folder / STATE_FILE, lambda f: f.write(json.dumps(state, default=float).encode()))
    return folder


def _atomic(path: Path, write) -> None:
    tmp = path.with_name(f".{path.name}.partial")
    with open(tmp, "wb") as f:
        write(f)
    os.replace(tmp, path)


@dataclass
class ResumeState:
    """What :func:`read_resume` read: the JSON state, the tensors and the buffer arrays."""

    state: dict[str, Any]
    tensors: dict[str, Any]
    arrays: dict[str, np.ndarray]

    @property
    def episodes(self) -> int:
        return int(self.state["episodes"])


def read_resume(run_dir: Path) -> ResumeState:
    """The saved state of an interrupted run; a :class:`ConfigError` naming what is missing."""
    import torch

    folder = Path(run_dir) / RESUME_DIR
    if not (folder / STATE_FILE).is_file():
        raise ConfigError(
            f"--resume {str(run_dir)!r}: no {RESUME_DIR}/{STATE_FILE}; only a run stopped with "
            "Ctrl-C after its first episode can be resumed (start it again with --overwrite)"
        )
    try:
        state = json.loads((folder / STATE_FILE).read_text())
        tensors = torch.load(folder / TENSOR_FILE, weights_only=True)
        with np.load(folder / BUFFER_FILE, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, RuntimeError, json.JSONDecodeError) as err:
        raise ConfigError(
            f"--resume {str(run_dir)!r}: the saved state is unreadable ({err})"
        ) from None
    if state.get("format") != FORMAT:
        raise ConfigError(
            f"--resume {str(run_dir)!r}: state of format {state.get('format')!r}, expected "
            f"{FORMAT!r} (written by another cathlog)"
        )
    return ResumeState(state, tensors, arrays)


def restore(model: Any, saved: ResumeState) -> None:
    """Load ``saved`` into a freshly built ``model`` (its env, buffer and parts attached)."""
    import torch
    from stable_baselines3.common.save_util import recursive_getattr

    t, st = saved.tensors, saved.state
    names, variables = model._get_torch_save_params()
    for name in names:
        recursive_getattr(model, name).load_state_dict(t[f"state:{name}"])
    for name in variables:
        with torch.no_grad():
            recursive_getattr(model, name).copy_(t[f"var:{name}"])
    gail = _gail(model)
    c = st["counters"]
    if gail is not None:
        gail.discriminator.load_state_dict(t["disc"])
        gail.optimizer.load_state_dict(t["disc_optimizer"])
        gail.updates = int(c["gail_updates"])
        gail.recent = [DiscriminatorStats(**s) for s in c["gail_recent"]]
    buf = model.replay_buffer
    a = saved.arrays
    n = len(a["observations"])
    for name in (*BUFFER_ARRAYS, "interventions"):
        getattr(buf, name)[:n] = a[name]
    buf.pos, buf.full = int(st["buffer"]["pos"]), bool(st["buffer"]["full"])
    model.num_timesteps = int(c["num_timesteps"])
    model._n_updates = int(c["_n_updates"])
    model._episode_num = int(c["_episode_num"])
    model.logger.name_to_value.update(c.get("logger", {}))
    g = st["generators"]
    torch.set_rng_state(t["torch_rng"])
    numpy_state = g["numpy"]
    np.random.set_state(  # noqa: NPY002 (SB3's stream)
        (numpy_state["kind"], a["numpy_keys"], int(numpy_state["pos"]), *numpy_state["gauss"])
    )
    version, internal, gauss_next = g["python"]
    random.setstate((version, tuple(internal), gauss_next))
    model.action_space.np_random.bit_generator.state = g["action_space"]
    relabel = _relabel(model)
    if relabel is not None:
        relabel.rng.bit_generator.state = g["relabel"]


# --- the recording -------------------------------------------------------------------------


def keep_episodes(path: Path, episodes: int) -> None:
    """Cut the recording at ``path`` back to its first ``episodes`` complete episodes (the
    messages up to the ``episodes``-th episode summary), rewritten in place through a
    temporary file; ``episodes == 0`` removes the file."""
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    if episodes == 0:
        path.unlink(missing_ok=True)
        return
    summary_channels: set[int] = set()
    keep = seen = summaries = 0
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, skip_magic=False).records:
                if isinstance(record, Channel) and record.topic == s.TOPIC_SUMMARY:
                    summary_channels.add(record.id)
                elif isinstance(record, Message):
                    seen += 1
                    if record.channel_id in summary_channels:
                        summaries += 1
                        if summaries == episodes:
                            keep = seen
                            break
        except Exception:  # a cut file ends in any of mcap's errors
            pass
    if summaries < episodes:
        raise ConfigError(f"{path}: holds {summaries} complete episodes, expected {episodes}")
    tmp = path.with_name(f".{path.name}.partial")
    with open(tmp, "wb") as out:
        _copy(path, out, keep, [], [])
    os.replace(tmp, path)


def next_recording(out: Path) -> Path:
    """The run folder's next recording file for a resumed session."""
    index = 1
    while (out / RESUMED_RECORDING.format(index=index)).exists():
        index += 1
    return out / RESUMED_RECORDING.format(index=index)
