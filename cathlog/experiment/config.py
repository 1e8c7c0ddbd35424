"""The typed config of one study (``cathlog experiment``) and its two profiles.

A study is: expert demonstrations recorded to MCAP, converted to a LeRobot dataset, every
algorithm x seed trained (every episode recorded), each final policy evaluated alone on the
training phantom and the other phantoms, and the report. :class:`ExperimentConfig` says all of
it; :func:`profile_config` fills it from a profile and the flags given.

Fields split in two. The *plan* fields decide what is computed (algorithms, seeds, episodes,
phantoms, every training and env setting): they go into ``plan.json`` and its hash, and a
study folder only resumes under the same plan. The *runtime* fields decide how (workers,
backend, Ray address, retries, progress) and may change between a run and its resumption.
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cathlog import constants as K
from cathlog.errors import CathlogError, ConfigError
from cathlog.sim.catalog import load_phantom
from cathlog.train.algorithms import ALGORITHMS
from cathlog.train.config import FRAME_CHOICES, REPLAY_PREFIX, check_expert

BACKENDS = ("local", "ray")
# the phantoms every final policy is evaluated on (the training phantom is put first)
EVAL_PHANTOMS = ("renal", "arch", "tortuous")
# the expert demonstrations' seeds lie beyond every training reset (seed S * 100,000 + i)
# and below the evaluation's (2,000,000,000 + i), so no episode is played twice
EXPERT_SEED = 5_000_000
# the paper's schedule at its 300 episodes: 50 pure-SAC episodes, corrections from episode 50,
# k = 0.04 (cathlog.train.TrainConfig's defaults)
PAPER_EPISODES = 300

PROFILES: dict[str, dict[str, Any]] = {
    # `make demo`: every registered configuration, 2 seeds x 80 episodes; <= 10 minutes of 2 cores
    # (README "Measured"). 80 episodes are enough for the EIL variants to pull ahead of plain
    # SAC and TD3 once the schedule is scaled to the run's length (scale_schedule).
    "quick": {
        "seeds": 2,
        "episodes": 80,
        "eval_episodes": 20,
        "expert_episodes": 20,
    },
    # the paper's protocol (300 episodes) with 10 seeds, evaluated on renal, arch, tortuous
    "paper": {
        "seeds": 10,
        "episodes": PAPER_EPISODES,
        "eval_episodes": 50,
        "expert_episodes": 50,
    },
}
# the fields that decide how a study runs, not what it computes (not in the plan's hash)
RUNTIME_FIELDS = (
    "profile",
    "workers",
    "backend",
    "ray_address",
    "retries",
    "out",
    "overwrite",
    "progress",
    "report",
    "views",
    "view_episodes",
)


def _all_algorithms() -> tuple[str, ...]:
    return tuple(ALGORITHMS)


@dataclass(frozen=True)
class ExperimentConfig:
    """One study. The defaults are the ``quick`` profile's."""

    profile: str = "quick"  # the profile the values came from (display only)
    algos: tuple[str, ...] = field(default_factory=_all_algorithms)  # cathlog.train.ALGORITHMS
    seeds: int = 2  # training seeds first_seed .. first_seed + seeds - 1 per algorithm
    first_seed: int = 0  # tune on seeds >= 1000; report 0..9 (cathlog.train's advice)
    episodes: int = 80  # training episodes per run
    phantom: str = K.DEFAULT_PHANTOM  # training phantom: built-in name, JSON path, family:NAME
    eval_phantoms: tuple[str, ...] = EVAL_PHANTOMS  # every final policy alone on each
    eval_episodes: int = 20  # per policy and phantom; 0: no evaluation
    eval_seed: int = 2_000_000_000  # evaluation episode i is reset with eval_seed + i
    expert_episodes: int = 20  # the demonstrator's episodes (GAIL's data, the warm start)
    expert_seed: int = EXPERT_SEED  # demonstration episode i is reset with expert_seed + i
    # camera frames of the demonstrations (1: every state, 0: none): the study's one recording
    # with images to watch in rerun; the dataset is converted without images (--images none:
    # training reads the 12-float observations only)
    expert_frame_every: int = 1
    # how they are stored (cathlog record --frames): JPEG q75, key frames q90 (70 kB a step
    # against 728 kB raw; the recording branch's measure), enough to watch
    expert_frames: str = "jpeg"
    # how the evaluations record camera frames (cathlog eval --frames): none by default, so a
    # paper-profile study fits the recording issue's 10 GB (with TRAINING frames every state
    # the 9,000 evaluation episodes took 3.7 GB; without, ~0.1 GB: every state, pose,
    # perception and crossing is still recorded). "training" to watch them with images
    eval_frames: str = "none"
    # scale the paper's schedule to the run's length: warmup and correction start at
    # episodes x 50/300, k = 0.04 x 300/episodes; at 300 episodes these are the paper's
    # 50, 50 and 0.04. Off: cathlog.train's fixed defaults. --set overrides either way.
    scale_schedule: bool = True
    train_set: tuple[str, ...] = ()  # NAME=VALUE of cathlog.train.TrainConfig fields
    # who designates the poses in the EIL runs (cathlog.train.TrainConfig.expert): oracle,
    # human or human:web (a person: one run at a time, --workers 1), human:scripted or replay:REC
    expert: str = "oracle"
    env_set: tuple[str, ...] = ()  # NAME=VALUE of cathlog.sim.EnvConfig fields
    # --- runtime: how, not what (not in the plan) ---
    workers: int = 0  # parallel runs; 0: every core here (local) or every CPU of the cluster
    backend: str = "local"  # local: worker processes here | ray: one Ray task per run
    ray_address: str = ""  # --backend ray: "" starts a local Ray instance; else the cluster's
    retries: int = 1  # a run whose worker process died is redone this many times
    out: str = ""  # the study folder; "" = recordings/experiment-<profile>
    overwrite: bool = False  # replace a study of another plan in `out`
    progress: bool = True
    report: bool = True  # write the report (report.html, study.rrd) at the end
    views: bool = True  # write a rerun .rrd per algorithm (first seed) and of the expert
    # the last N training episodes in each algorithm's view (0: all; 300 episodes with frames
    # are ~200 MB of .rrd each, 1.5 GB for a paper study's seven views)
    view_episodes: int = 30

    def __post_init__(self) -> None:
        object.__setattr__(self, "algos", _tuple(self.algos))
        # a phantom file by its absolute path: the workers (a Ray node too) may run elsewhere
        object.__setattr__(self, "phantom", _absolute(str(self.phantom)))
        object.__setattr__(
            self, "eval_phantoms", tuple(_absolute(p) for p in _tuple(self.eval_phantoms))
        )
        object.__setattr__(self, "train_set", _tuple(self.train_set))
        object.__setattr__(self, "env_set", _tuple(self.env_set))
        if self.profile not in PROFILES:
            raise ConfigError(
                f"--profile must be one of {', '.join(PROFILES)}, got {self.profile!r}"
            )
        if not self.algos:
            raise ConfigError("--algos names no algorithm; give one or more, comma-separated")
        known = _all_algorithms()
        for algo in self.algos:
            if algo not in known:
                raise ConfigError(
                    f"--algos: {algo!r} is not a registered algorithm; choose from "
                    f"{', '.join(known)}"
                )

        if self.eval_frames not in FRAME_CHOICES:
            raise ConfigError(
                f"--eval-frames must be one of {', '.join(FRAME_CHOICES)}, got {self.eval_frames!r}"
            )
        if len(set(self.algos)) != len(self.algos):
            raise ConfigError(f"--algos names an algorithm twice: {','.join(self.algos)}")
        for name, flag, low in (
            ("seeds", "--seeds", 1),
            ("first_seed", "--first-seed", 0),
            ("episodes", "--episodes", 1),
            ("eval_episodes", "--eval-episodes", 0),
            ("eval_seed", "--eval-seed", 0),
            ("expert_episodes", "--expert-episodes", 1),
            ("expert_seed", "--expert-seed", 0),
            ("expert_frame_every", "--expert-frame-every", 0),
            ("workers", "--workers", 0),
            ("retries", "--retries", 0),
            ("view_episodes", "--view-episodes", 0),
        ):
            value = getattr(self, name)
            if not isinstance(value, int) or value < low:
                raise ConfigError(f"{flag} must be a whole number >= {low}, got {value!r}")
        if len(set(self.eval_phantoms)) != len(self.eval_phantoms):
            raise ConfigError(
                f"--eval-phantoms names a phantom twice: {','.join(self.eval_phantoms)}"
            )
        if self.backend not in BACKENDS:
            raise ConfigError(
                f"--backend must be one of {', '.join(BACKENDS)}, got {self.backend!r}"
            )
        if self.ray_address and self.backend != "ray":
            raise ConfigError(
                f"--ray-address {self.ray_address!r} needs --backend ray (the local backend "
                "runs worker processes on this machine)"
            )
        if not str(self.phantom):
            raise ConfigError("--phantom is empty; give a built-in name or a phantom file")

        check_expert(self.expert)
        if self.expert in ("human", "human:web") and (self.workers != 1 or self.backend != "local"):
            raise ConfigError(
                "--expert human needs one run at a time on this machine (a person answers at "
                "this terminal): pass --workers 1 (and the local backend)"
            )
        if self.expert.startswith(REPLAY_PREFIX):  # the workers (a Ray node too) may run elsewhere
            rec = Path(self.expert[len(REPLAY_PREFIX) :]).expanduser()
            if not rec.exists():
                raise ConfigError(f"--expert {self.expert}: no such recording or run folder")
            object.__setattr__(self, "expert", REPLAY_PREFIX + str(rec.resolve()))

    # --- what the plan is made of ----------------------------------------------------------

    @property
    def seed_list(self) -> tuple[int, ...]:
        return tuple(range(self.first_seed, self.first_seed + self.seeds))

    @property
    def eval_list(self) -> tuple[str, ...]:
        """The evaluation phantoms: the training phantom first, then the others."""
        if not self.eval_episodes:
            return ()
        rest = tuple(p for p in self.eval_phantoms if p != self.phantom)
        return (self.phantom, *rest)

    @property
    def out_dir(self) -> Path:
        return Path(self.out or f"recordings/experiment-{self.profile}")

    @property
    def worker_count(self) -> int:
        """Parallel runs of the local backend (``workers`` or every core here)."""
        return self.workers or os.cpu_count() or 1

    def plan_fields(self) -> dict[str, Any]:
        """The fields that decide what the study computes (see the module docstring)."""
        data = dataclasses.asdict(self)
        for name in RUNTIME_FIELDS:
            data.pop(name)
        return json.loads(json.dumps(data))  # tuples as lists, as plan.json holds them

    def to_dict(self) -> dict[str, Any]:
        return json.loads(json.dumps(dataclasses.asdict(self)))


def _absolute(phantom: str) -> str:
    path = Path(phantom)
    return str(path.resolve()) if phantom and path.is_file() else phantom


def _tuple(value: Any) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [v for v in value.split(",") if v.strip()]
    return tuple(str(v).strip() for v in value)


def profile_config(profile: str = "quick", **overrides: Any) -> ExperimentConfig:
    """The ``profile``'s config with ``overrides`` (config fields; None values are ignored,
    so that unset command-line flags keep the profile's values)."""
    if profile not in PROFILES:
        raise ConfigError(f"--profile must be one of {', '.join(PROFILES)}, got {profile!r}")
    names = {f.name for f in dataclasses.fields(ExperimentConfig)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ConfigError(f"unknown experiment setting(s) {unknown}; known: {sorted(names)}")
    values = {**PROFILES[profile], **{k: v for k, v in overrides.items() if v is not None}}
    return ExperimentConfig(profile=profile, **values)


def parse_assignments(items: tuple[str, ...], flag: str, known: set[str]) -> dict[str, Any]:
    """``NAME=VALUE`` items (JSON values, else the bare string) as a dict; one error naming
    ``flag`` for an item without ``=`` or a name outside ``known``."""
    out: dict[str, Any] = {}
    for item in items:
        name, sep, raw = item.partition("=")
        name = name.strip().replace("-", "_")
        if not sep or name not in known:
            raise ConfigError(
                f"{flag} {item!r}: expected NAME=VALUE with NAME one of {', '.join(sorted(known))}"
            )
        try:
            out[name] = json.loads(raw)
        except json.JSONDecodeError:
            out[name] = raw
    return out


def train_defaults(config: ExperimentConfig) -> dict[str, Any]:
    """TrainConfig fields the study sets for every run, before ``--set``."""
    values: dict[str, Any] = {"progress": False}
    if config.expert != "oracle":
        values["expert"] = config.expert
    if config.scale_schedule:
        scale = config.episodes / PAPER_EPISODES
        start = max(1, round(50 * scale)) if config.episodes > 1 else 0
        values.update(
            warmup_episodes=start,
            correction_start=start,
            schedule_k=round(0.04 / scale, 6),
        )
    return values


def check_phantom(phantom: str, flag: str) -> None:
    """Refuse a phantom the env cannot load, before anything is written (a family name,
    ``family:NAME``, is passed through: the env checks it)."""
    if ":" in phantom and not Path(phantom).exists():
        return

    try:
        load_phantom(phantom)
    except CathlogError as err:
        raise ConfigError(f"{flag} {phantom!r}: {err}") from None
