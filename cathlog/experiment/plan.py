"""The study's plan: every run it will make, named, with its full config, written first.

``build_plan(config)`` expands an :class:`~cathlog.experiment.config.ExperimentConfig` into
tasks, each with the complete config of the cathlog call that runs it (``RecordConfig``,
``ConvertConfig``, ``TrainConfig``, ``EvalConfig`` as plain JSON) and paths relative to the
study folder, so a study folder can be moved, or mounted elsewhere on a cluster node::

    expert                                      the demonstrator's episodes (run.mcap)
    dataset                                     their LeRobot dataset (GAIL, the warm start)
    train/<phantom>/<algo>/seed<S>              one training run (train.mcap, checkpoints/)
    eval/<phantom>/<algo>/seed<S>/<phantom'>    its final policy alone on phantom'

A task's id is its folder. ``plan.json`` holds the plan and its SHA-256 (``Plan.hash``, over
the config's plan fields and every task's config, so a change of cathlog's defaults is a
change of plan too): a study folder resumes only under the same hash.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cathlog import untrusted
from cathlog.datasets import ConvertConfig
from cathlog.errors import ConfigError, ExperimentError
from cathlog.experiment.config import (
    ExperimentConfig,
    check_phantom,
    parse_assignments,
    train_defaults,
)
from cathlog.fileio import write_json_atomic
from cathlog.record.schema import FRAME_FORMATS
from cathlog.record.session import RecordConfig
from cathlog.sim.env import EnvConfig
from cathlog.train.algorithms import get_algorithm
from cathlog.train.config import EvalConfig, TrainConfig, from_dict, train_config_from_dict

FORMAT = "cathlog.experiment/1"
PLAN_FILE = "plan.json"
KINDS = ("expert", "dataset", "train", "eval")
EXPERT, DATASET = "expert", "dataset"
# expected cost of a task in training episodes, for the progress estimate (README "Measured":
# a demonstrator episode corrects at every junction; an evaluation episode has no gradient
# steps; a conversion is mostly LeRobot's import)
WEIGHT_EXPERT_EPISODE = 2.0
WEIGHT_EVAL_EPISODE = 0.3
WEIGHT_DATASET = 20.0


@dataclass(frozen=True)
class Task:
    """One run of the study. ``config`` is the JSON of the config its kind's call takes, with
    paths relative to the study folder."""

    id: str  # also its folder, relative to the study folder
    kind: str  # expert | dataset | train | eval
    config: dict[str, Any]
    deps: tuple[str, ...] = ()  # tasks that must be complete first
    labels: dict[str, Any] = field(default_factory=dict)  # algorithm, seed, phantom (display)
    weight: int = 1  # expected cost, training episodes (progress estimates only)

    @property
    def slug(self) -> str:
        """The id as one file name (for logs)."""
        return self.id.replace("/", "__")

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "kind": self.kind,
            "deps": list(self.deps),
            "labels": self.labels,
            "weight": self.weight,
            "config": self.config,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Task:
        return cls(
            id=data["id"],
            kind=data["kind"],
            config=data["config"],
            deps=tuple(data.get("deps", ())),
            labels=dict(data.get("labels", {})),
            weight=int(data.get("weight", 1)),
        )


@dataclass(frozen=True)
class Plan:
    fields: dict[str, Any]  # ExperimentConfig.plan_fields()
    tasks: tuple[Task, ...]

    @property
    def hash(self) -> str:
        # what is computed: the fields and each task's id, kind, deps and config (its labels
        # and weight are for display)
        tasks = [[t.id, t.kind, list(t.deps), t.config] for t in self.tasks]
        body = {"format": FORMAT, "fields": self.fields, "tasks": tasks}
        text = json.dumps(body, sort_keys=True, separators=(",", ":"), default=str)
        return hashlib.sha256(text.encode()).hexdigest()

    def task(self, task_id: str) -> Task:
        for t in self.tasks:
            if t.id == task_id:
                return t
        raise KeyError(task_id)

    def of_kind(self, kind: str) -> list[Task]:
        return [t for t in self.tasks if t.kind == kind]

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "hash": self.hash,
            "fields": self.fields,
            "tasks": [t.to_dict() for t in self.tasks],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Plan:
        return cls(fields=data["fields"], tasks=tuple(Task.from_dict(t) for t in data["tasks"]))


def label(phantom: str) -> str:
    """A folder-safe name of a ``--phantom`` value: ``renal``, ``path/my.json`` -> ``my``,
    ``family:renal?pool=50`` -> ``family-renal-pool-50``."""
    text = Path(phantom).stem if ":" not in phantom else phantom
    return re.sub(r"[^A-Za-z0-9_.]+", "-", text).strip("-.") or "phantom"


def _env_config(config: ExperimentConfig):
    known = {f.name for f in dataclasses.fields(EnvConfig)} - {"phantom"}
    values = parse_assignments(config.env_set, "--env-set", known)
    try:
        return from_dict(EnvConfig, {"phantom": config.phantom, **values}, where="--env-set")
    except (TypeError, ValueError) as err:
        raise ConfigError(f"--env-set: {err}") from None


def _train_config(config: ExperimentConfig, env, algo: str, seed: int, out: str):
    known = {f.name for f in dataclasses.fields(TrainConfig)} - {
        "algo",
        "seed",
        "episodes",
        "env",
        "out",
        "expert_data",
        "overwrite",
    }
    values = {**train_defaults(config), **parse_assignments(config.train_set, "--set", known)}
    # an observation given with --env-set is every run's; else each configuration's own
    # (TrainConfig.observation: paper12, sac-hil route)
    if any(item.partition("=")[0].strip() == "observation" for item in config.env_set):
        values.setdefault("observation", env.observation)
    if not get_algorithm(algo).eil:
        values.pop("expert", None)  # --expert is the EIL runs' (the others have no expert)
    base = TrainConfig(
        algo=algo,
        episodes=config.episodes,
        seed=seed,
        env=env,
        expert_data=DATASET if get_algorithm(algo).needs_expert_data else "",
        out=out,
    ).to_dict()
    try:
        return train_config_from_dict({**base, **values})
    except ConfigError as err:
        raise ConfigError(f"--set: {err}") from None
    except (TypeError, ValueError) as err:
        raise ConfigError(f"--set: {err}") from None


def build_plan(config: ExperimentConfig) -> Plan:
    """Every task of the study, in a fixed order (module docstring); checks the phantoms and
    every run's config before anything is written."""
    check_phantom(config.phantom, "--phantom")
    for phantom in config.eval_list:
        check_phantom(phantom, "--eval-phantoms")
    labels = [label(p) for p in config.eval_list]
    if len(set(labels)) != len(labels):
        raise ConfigError(
            f"--eval-phantoms: {', '.join(config.eval_list)} give the folder names "
            f"{', '.join(labels)} twice; rename one of the files"
        )
    if config.expert_frames not in FRAME_FORMATS:
        raise ConfigError(
            f"--expert-frames must be one of {', '.join(FRAME_FORMATS)}, "
            f"got {config.expert_frames!r}"
        )
    env = _env_config(config)
    home = label(config.phantom)
    tasks: list[Task] = []
    needs_expert = any(get_algorithm(a).needs_expert_data for a in config.algos)
    if needs_expert:
        record = RecordConfig(
            policy="expert",
            episodes=config.expert_episodes,
            phantom=config.phantom,
            # GAIL's positives must hold the fields the runs observe (checked by name)
            observation=env.observation,
            seed=config.expert_seed,
            out=EXPERT,
            frame_every=config.expert_frame_every,
            frames=config.expert_frames,
        )
        tasks.append(
            Task(
                EXPERT,
                "expert",
                _jsonable(dataclasses.asdict(record)),
                labels={"phantom": config.phantom, "episodes": config.expert_episodes},
                weight=_weight(WEIGHT_EXPERT_EPISODE * config.expert_episodes),
            )
        )
        convert = ConvertConfig(
            sources=(EXPERT,),
            out=DATASET,
            repo_id=f"local/expert-{home}",
            images="none",  # training reads the 12 observation floats only
            progress=False,
        )
        tasks.append(
            Task(
                DATASET,
                "dataset",
                _jsonable(dataclasses.asdict(convert)),
                deps=(EXPERT,),
                weight=_weight(WEIGHT_DATASET),
            )
        )
    trains: list[Task] = []
    evals: list[Task] = []
    for algo in config.algos:
        for seed in config.seed_list:
            run_id = f"train/{home}/{algo}/seed{seed}"
            train = _train_config(config, env, algo, seed, run_id)
            deps = (DATASET,) if train.expert_data else ()
            trains.append(
                Task(
                    run_id,
                    "train",
                    _jsonable(train.to_dict()),
                    deps=deps,
                    labels={"algorithm": algo, "seed": seed, "phantom": config.phantom},
                    weight=config.episodes,
                )
            )
            for phantom in config.eval_list:
                ev = EvalConfig(
                    checkpoint=run_id,
                    phantom=phantom,
                    episodes=config.eval_episodes,
                    seed=config.eval_seed,
                    out=f"eval/{home}/{algo}/seed{seed}/{label(phantom)}",
                    frames=config.eval_frames,
                    progress=False,
                )
                evals.append(
                    Task(
                        ev.out,
                        "eval",
                        _jsonable(ev.to_dict()),
                        deps=(run_id,),
                        labels={
                            "algorithm": algo,
                            "seed": seed,
                            "phantom": phantom,
                            "train_phantom": config.phantom,
                        },
                        weight=_weight(WEIGHT_EVAL_EPISODE * config.eval_episodes),
                    )
                )
    return Plan(fields=config.plan_fields(), tasks=(*tasks, *trains, *evals))


def _weight(cost: float) -> int:
    return max(1, round(cost))


def _jsonable(data: Any) -> Any:
    return json.loads(json.dumps(data, default=str))


# --- plan.json -----------------------------------------------------------------------------------


def write_plan(root: Path, plan: Plan) -> Path:
    path = root / PLAN_FILE
    write_json_atomic(path, plan.to_dict())
    return path


def read_plan(root: Path) -> tuple[Plan, str]:
    """The plan in ``root`` and the hash recorded with it (not the hash of its content when
    the file was edited, or written by a cathlog that hashed otherwise)."""
    path = root / PLAN_FILE
    try:
        data = untrusted.read_json_object(path, error=ExperimentError, what="study plan")
        if data.get("format") != FORMAT:
            raise ValueError(f"format {data.get('format')!r}, expected {FORMAT!r}")
        return Plan.from_dict(data), str(data.get("hash", ""))
    except (ExperimentError, ValueError, KeyError, TypeError, AttributeError) as err:
        raise ExperimentError(
            f"{path}: not a readable study plan ({err}); choose another --out, or delete the "
            "folder if it is a study you no longer need"
        ) from None


def plan_difference(old: Plan, new: Plan, limit: int = 4) -> str:
    """What differs between two plans, for the error message: config fields first, then
    the runs' configs (cathlog's own defaults may have changed)."""
    out = [
        f"{name}: {old.fields.get(name)!r} in the folder, {new.fields.get(name)!r} now"
        for name in sorted(set(old.fields) | set(new.fields))
        if old.fields.get(name) != new.fields.get(name)
    ]
    if not out:
        old_tasks = {t.id: t for t in old.tasks}
        for t in new.tasks:
            before = old_tasks.get(t.id)
            if before is None:
                out.append(f"run {t.id} is new")
                continue
            for key, value in _flat(t.config).items():
                was = _flat(before.config).get(key)
                if was != value:
                    out.append(f"{t.id} {key}: {was!r} in the folder, {value!r} now")
                    break
            if len(out) >= limit:
                break
    more = f" (and {len(out) - limit} more)" if len(out) > limit else ""
    return (
        "; ".join(out[:limit]) + more
        if out
        else "plan.json was edited or written by another cathlog version"
    )


def _flat(data: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(data, dict):
        return {prefix: data}
    out: dict[str, Any] = {}
    for key, value in data.items():
        out.update(_flat(value, f"{prefix}.{key}" if prefix else str(key)))
    return out
