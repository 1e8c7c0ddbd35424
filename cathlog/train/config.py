"""Typed configs of one training run and one evaluation, validated on construction.

A run is a pure function of its :class:`TrainConfig` (and of the expert dataset it names): the
same config and seed give the same recording on the CPU. Every field is saved with the run
(``train-config.json`` beside the recording, the recording's ``config`` metadata and every
checkpoint), so a run can be read, repeated or evaluated from what it wrote.

Choices where the paper is silent are fields here, with the value used and why in the comment.
Messages name the flag to fix: fields without a flag of their own are set with
``cathlog train --set NAME=VALUE``.
"""

from __future__ import annotations

import dataclasses
import json
import re
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cathlog import constants as K
from cathlog.errors import ConfigError
from cathlog.record.frames import FrameConfig
from cathlog.sim.env import EnvConfig
from cathlog.sim.families import phantom_label
from cathlog.train.algorithms import get_algorithm

# Training episode i of the run with seed S is reset with seed S * TRAIN_SEED_STRIDE + i, so
# two seeds never share an episode (with seed + i, seed 1 would replay seed 0's episodes
# shifted by one and the seeds would not be independent units).
TRAIN_SEED_STRIDE = 100_000
# Evaluation episode i is reset with seed --seed + i; the default lies beyond every training
# reset of seeds < 20,000, so a policy is never evaluated on the episodes it trained on.
DEFAULT_EVAL_SEED = 2_000_000_000
PRETRAIN_MODES = ("rlpd", "bc", "bc+rlpd")
DETECTORS = ("info", "zone")  # ExpertInTheLoop's junction detection: env info / simulator zone
# how camera frames are recorded: "training" is FrameConfig.TRAINING (JPEG q40, key frames
# q75: ~30 kB a step, so a paper-profile study fits in 10 GB); the others as `cathlog record`
FRAME_CHOICES = ("training", "raw", "jpeg", "png", "video", "none")
CROSSING_CHOICES = ("designated", "last_state", "off")  # MeasureCrossings' compare_at, or none
# who designates the pose at a junction in the EIL variants (TrainConfig.expert): the scripted
# oracle; a person at the terminal; a script answering through the person's input path (the
# candidate nearest the oracle's pose); or replay:REC, a recorded person's designations
EXPERT_CHOICES = ("oracle", "human", "human:scripted", "human:web", "replay:REC")
REPLAY_PREFIX = "replay:"


def check_expert(expert: str, flag: str = "--expert") -> None:
    """Refuse an ``expert`` that is none of EXPERT_CHOICES (with the fix in the message)."""
    if expert in EXPERT_CHOICES[:4]:
        return
    if expert.startswith(REPLAY_PREFIX) and expert[len(REPLAY_PREFIX) :]:
        return
    raise ConfigError(
        f"{flag} must be oracle, human, human:scripted, human:web or replay:REC (REC a "
        f"recording or a run folder of corrections), got {expert!r}"
    )


DEMO_SOURCES = ("interventions", "interventions+data")  # sac-hil's second buffer
HIL_EXPERTS = ("heuristic", "fuzzy")  # sac-hil's selective expert


def frame_config(frames: str, every: int):
    """The recorder's :class:`~cathlog.record.frames.FrameConfig` for ``--frames`` and
    ``--frame-every`` (the preset's qualities, the given cadence)."""
    if frames == "training":
        return dataclasses.replace(FrameConfig.TRAINING, every=every)
    return FrameConfig(format=frames, every=every)


def _check_recording(frames: str, frame_every: int, bifurcation_error: str) -> None:
    if frames not in FRAME_CHOICES:
        raise ConfigError(f"--frames must be one of {', '.join(FRAME_CHOICES)}, got {frames!r}")
    if frame_every < 0:
        raise ConfigError(f"--frame-every must be >= 0 (0: no frames), got {frame_every}")
    if bifurcation_error not in CROSSING_CHOICES:
        raise ConfigError(
            f"--bifurcation-error must be one of {', '.join(CROSSING_CHOICES)}, "
            f"got {bifurcation_error!r}"
        )


def check_device(device: str) -> None:
    """Refuse a ``device`` torch cannot train on here, with what to pass instead."""
    if device == "cpu":
        return
    if not re.fullmatch(r"cuda(:\d+)?", device):
        raise ConfigError(f"{_flag('device')} must be cpu, cuda or cuda:N, got {device!r}")
    import torch  # only for a GPU request: the CPU default costs no import

    if not torch.cuda.is_available():
        raise ConfigError(
            f"{_flag('device')} {device!r}: torch sees no CUDA GPU on this machine "
            f"(torch {torch.__version__}, torch.cuda.is_available() is False); "
            "train with --device cpu (the default)"
        )
    index = int(device.partition(":")[2] or 0)
    if index >= torch.cuda.device_count():
        raise ConfigError(
            f"{_flag('device')} {device!r}: torch sees {torch.cuda.device_count()} GPU(s) "
            f"(cuda:0..cuda:{torch.cuda.device_count() - 1})"
        )


def _flag(name: str) -> str:
    """The command-line spelling that sets field ``name``."""
    return FLAGS.get(name, f"--set {name}=...")


@dataclass(frozen=True)
class TrainConfig:
    """One training run: an algorithm, a seed, a phantom; everything else has a default."""

    algo: str = "sac"  # a name of cathlog.train.ALGORITHMS
    episodes: int = 300  # the paper's 300 training episodes
    seed: int = 0  # torch, numpy and the episodes' resets (S * TRAIN_SEED_STRIDE + i)
    env: EnvConfig = field(default_factory=EnvConfig)  # phantom, observation mode, rewards
    # the env's observation (cathlog.constants.OBS_VERSIONS), written into ``env`` on
    # construction. "": the configuration's own (AlgorithmSpec.observation: paper12, sac-hil
    # route), unless ``env`` was given another observation than the paper's
    observation: str = ""
    expert_data: str = ""  # LeRobot dataset root (GAIL's positives, the warm start)
    out: str = ""  # run folder; "" = recordings/train/<phantom>/<algo>/seed<seed>
    overwrite: bool = False  # replace an existing run folder's contents

    # --- the learner (SB3). Small networks: [64, 64] runs ~4x the gradient steps/s of SB3's
    # default [256, 256] on one CPU thread (see README "Measured") ---
    net_arch: tuple[int, ...] = (64, 64)  # actor and critic hidden layers
    learning_rate: float = 3e-4
    batch_size: int = 256
    buffer_size: int = 100_000  # transitions; a 300-episode run has at most 6,000
    learning_starts: int = 100  # env steps of uniform random actions before learning
    # gradient steps per env step, and a LayerNorm after every hidden layer of the critics
    # (RLPD, DroQ: what keeps several gradient steps per env step stable;
    # cathlog.train.learners.CathlogSACPolicy). The shared learner of every configuration:
    # on tuning seeds, plain sac converged in 3 of 3 runs with both, 1 of 3 with either
    # alone, 0 of 3 with neither (SB3's 1, plain critics; docs/learning.md section 2)
    gradient_steps: int = 4
    critic_layer_norm: bool = True
    gamma: float = 0.99
    tau: float = 0.005
    td3_noise_std: float = 0.1  # TD3's Gaussian action noise (SB3's default is none)
    # where the learner's and the discriminator's tensors live: cpu, or cuda / cuda:N where
    # torch sees a GPU (refused otherwise); the env, perception and recording stay on the CPU
    device: str = "cpu"
    # SAC's entropy coefficient alpha at the start, then tuned to SB3's target entropy (-2):
    # SB3's default is 1.0, made for runs of 10^6 steps; its log moves about 3e-4 per gradient
    # step, so in a 300-episode run (~5,000 steps) it stays above ~0.2 (docs/learning.md)
    ent_coef_init: float = 1.0
    # every learner's rewards are multiplied by this when a batch is drawn (after the hybrid
    # relabelling); 1 = the paper's reward as it is (docs/learning.md)
    reward_scale: float = 1.0
    # the policy and critics see the last N observations (gymnasium's FrameStackObservation,
    # flattened); 1 = the env's observation. The bend offset D and the heading are even in the
    # bend's orientation, so one observation cannot say which way to rotate; two can (the
    # previous D beside the previous rotation). Not with GAIL or the warm start: the expert
    # dataset holds single observations. 0: the configuration's own (AlgorithmSpec.obs_history:
    # 1, sac-hil 2), resolved on construction, so the recorded config holds the value used
    obs_history: int = 0
    # the 20-step limit: False = the episode ends there for the critic, as the paper's robot
    # sees it (III-A: "terminated with a penalty of -150 when ... step count exceeded 20");
    # True = a time-limit truncation that bootstraps (SB3's handle_timeout_termination). True
    # is wrong here: no transition starts from a state with step fraction 1.0, so V(s_20) is
    # the critic's extrapolation of s_19, and -150 + gamma V(s_20) either feeds on itself
    # (td3, tuning seed 1000: Q(s_19) ~ Q(s_20) ~ -2,350 against an earned -136) or cancels
    # the penalty (sac-hil: Q(s_19) = +83 one step before a -160 time limit); docs/learning.md
    # section 6. The shared learner of every configuration
    time_limit_bootstrap: bool = False

    # --- the hybrid reward, paper eq. 3 and 14-16: R = w_SAC r_env + w_GAIL r_GAIL + eps ---
    warmup_episodes: int = 50  # Algorithm 1: episodes < 50 are pure SAC (R = r_env)
    schedule_k: float = 0.04  # k of alpha(t) = 1/(1+exp(-k(t - T/2))); the paper gives none
    schedule_episodes: int = 0  # T; 0 = ``episodes``
    reward_noise: float = 0.1  # delta of eps ~ U(-delta, delta); the paper gives none
    gail_reward_scale: float = 1.0  # r_GAIL = scale * -log(1 - D); 1 is the paper's

    # --- the discriminator D(s, a) (cathlog.train.discriminator) ---
    disc_net_arch: tuple[int, ...] = (64, 64)
    disc_learning_rate: float = 3e-4
    disc_batch_size: int = 128  # expert and policy samples each
    disc_updates: int = 1  # D updates per env step (with the learner's gradient steps)
    # D is updated at one env step in disc_every (disc_updates each time): 1, every step, is
    # what every result so far was measured with; > 1 costs less CPU and changes learning
    disc_every: int = 1
    disc_grad_penalty: float = 10.0  # zero-centred gradient penalty on expert samples (DAC)

    # --- expert in the loop (cathlog.control.ExpertInTheLoop) ---
    correction_start: int = 50  # Algorithm 1: the expert corrects from episode 50 on
    # the expert watches this far (mm) ahead of a branch point, from the perceived pose in
    # image mode: the reach of one full push, so no step crosses a junction unseen (README);
    # 0: the env's own at_bifurcation (10 mm), or the simulator's zone with eil_detect=zone
    eil_zone_mm: float = 15.0
    eil_detect: str = "info"  # with eil_zone_mm=0: info (the env's at_bifurcation) | zone
    # the chance that the expert takes a junction, falling linearly from 1 at correction_start
    # to this at the last episode (drawn per junction and episode; envs.FromEpisode). 1: it
    # corrects every junction, as the paper's Algorithm 1 reads; below 1 the policy practises
    # junctions itself before it is evaluated alone (README "Expert in the loop")
    eil_final_probability: float = 1.0
    # who designates the pose (EXPERT_CHOICES): oracle (scripted, privileged), human (a person
    # at the terminal, with an annotated view per junction), human:scripted (the candidate
    # nearest the oracle's pose, through the person's input path), human:web (a person at a
    # local web page, http://127.0.0.1), replay:REC (a recorded
    # person's designations where the situation matches, else the oracle)
    expert: str = "oracle"

    # --- sac-hil (ours, cathlog.train.hil): a selective expert and learning from it ---
    # the episode from which the selective expert watches (correction_start is the paper's
    # 50 for the EIL variants): it steps in only where the policy would fail, so from the start
    hil_start: int = 0
    # who takes over: "heuristic" (privileged, one step in the policy's own action space: the
    # policy can reproduce it) or "fuzzy" (the paper's oracle and fuzzy pose correction, one
    # net action for many moves, at junctions only)
    hil_expert: str = "heuristic"
    # the expert takes a junction only when the proposal would cross it into another way than
    # the route's, or win it by less than this margin (cosine units; junction noise std 0.03)
    hil_gate_margin: float = 0.05
    # the share of episodes in which the single-step expert lets a wrong junction crossing
    # pass (it still stops a push deeper into a wrong way, and its step pulls back): the
    # policy practises the way back, which it never sees when every crossing is guarded
    # (docs/learning.md); 0: every crossing guarded
    hil_practice: float = 0.0
    # the share of episodes from hil_alone_from on that the policy plays alone (the expert
    # watches nothing, as in the evaluation): it meets its own mistakes once it is competent;
    # 0: the expert watches every episode
    hil_alone: float = 0.0
    hil_alone_from: int = 150
    # the stopped proposal is stored as (s, a_proposed, this reward, terminal); null: not
    hil_override_reward: float | None = -150.0
    hil_demo_fraction: float = 0.5  # share of every batch drawn from the expert's transitions
    hil_demo_source: str = "interventions"  # or interventions+data (the expert dataset too)
    # Q-filtered behaviour cloning on intervention samples; 0: off. 10 measured better than 1
    # alone and in convergence on seeds 1000-1002 (docs/learning.md)
    hil_bc_weight: float = 10.0

    # --- sac-eil-gail-pre: the warm start from the expert dataset ---
    # bc: clone the expert's actions into the actor before the first episode (measured better
    # than rlpd on the tuning seeds, README); rlpd: half of every batch from the expert data
    pretrain: str = "bc"
    expert_fraction: float = 0.5  # rlpd: the share of each batch drawn from the expert data
    bc_steps: int = 2000  # bc: gradient steps of behaviour cloning before the first episode

    # --- what is written ---
    checkpoint_every: int = 50  # episodes between checkpoints (0: only the final one)
    frames: str = "training"  # how frames are stored (FRAME_CHOICES); none: no frames
    frame_every: int = 1  # camera frame every N-th state in the recording; 0: none
    # the deviation from the expert's pose at every junction crossing, for every algorithm
    # (cathlog.control.crossing.MeasureCrossings; Table I's average error); off: not measured
    bifurcation_error: str = "designated"
    progress: bool = True  # a progress bar (tqdm) or throttled lines (CI)

    def __post_init__(self) -> None:
        spec = get_algorithm(self.algo)
        if not self.observation:  # the configuration's own; frozen, so set it this once
            own = self.env.observation if self.env.observation != K.OBS_PAPER12 else ""
            object.__setattr__(self, "observation", own or spec.observation)
        if self.observation not in K.OBS_VERSIONS:
            raise ConfigError(
                f"{_flag('observation')} must be one of {', '.join(K.OBS_VERSIONS)}, "
                f"got {self.observation!r}"
            )
        if self.env.observation != self.observation:
            object.__setattr__(
                self, "env", dataclasses.replace(self.env, observation=self.observation)
            )
        if self.obs_history == 0:  # the configuration's own; frozen, so set it this once
            object.__setattr__(self, "obs_history", spec.obs_history)
        if self.obs_history < 1:
            raise ConfigError(f"{_flag('obs_history')} must be >= 1 (0: the configuration's own)")
        if self.episodes < 1 or self.episodes > TRAIN_SEED_STRIDE:
            raise ConfigError(f"--episodes must be in 1..{TRAIN_SEED_STRIDE}, got {self.episodes}")
        if self.seed < 0:
            raise ConfigError(f"--seed must be >= 0, got {self.seed}")
        if spec.needs_expert_data and not self.expert_data:
            raise ConfigError(
                f"--algo {self.algo} needs the expert dataset: pass --expert-data DIR (a "
                "LeRobot dataset converted from `cathlog record --policy expert`)"
            )
        positive = (
            "learning_rate",
            "ent_coef_init",
            "batch_size",
            "buffer_size",
            "gradient_steps",
            "disc_every",
            "disc_learning_rate",
            "disc_batch_size",
            "bc_steps",
        )
        for name in positive:
            if not getattr(self, name) > 0:
                raise ConfigError(f"{_flag(name)} must be > 0, got {getattr(self, name)}")
        non_negative = (
            "learning_starts",
            "warmup_episodes",
            "schedule_k",
            "schedule_episodes",
            "reward_noise",
            "gail_reward_scale",
            "disc_updates",
            "disc_grad_penalty",
            "correction_start",
            "checkpoint_every",
            "td3_noise_std",
            "eil_zone_mm",
            "reward_scale",
            "hil_bc_weight",
            "hil_start",
            "hil_alone_from",
        )
        for f in dataclasses.fields(self):  # a JSON --set value of another type ("yes", 1)
            if f.type == "bool" and not isinstance(getattr(self, f.name), bool):
                raise ConfigError(
                    f"{_flag(f.name)} must be true or false, got {getattr(self, f.name)!r}"
                )
        for name in non_negative:
            if getattr(self, name) < 0:
                raise ConfigError(f"{_flag(name)} must be >= 0, got {getattr(self, name)}")
        for name in ("net_arch", "disc_net_arch"):
            arch = getattr(self, name)
            if not arch or any(int(n) < 1 for n in arch):
                raise ConfigError(f"{_flag(name)} must be layer sizes >= 1, got {arch}")
        if not 0.0 < self.gamma <= 1.0 or not 0.0 < self.tau <= 1.0:
            raise ConfigError(f"gamma and tau must be in (0, 1], got {self.gamma}, {self.tau}")
        if self.pretrain not in PRETRAIN_MODES:
            raise ConfigError(
                f"{_flag('pretrain')} must be one of {', '.join(PRETRAIN_MODES)}, "
                f"got {self.pretrain!r}"
            )
        if not 0.0 <= self.expert_fraction < 1.0:
            raise ConfigError(
                f"{_flag('expert_fraction')} must be in [0, 1), got {self.expert_fraction}"
            )
        _check_recording(self.frames, self.frame_every, self.bifurcation_error)
        check_device(self.device)
        if not 0.0 <= self.eil_final_probability <= 1.0:
            raise ConfigError(
                f"{_flag('eil_final_probability')} must be in [0, 1], "
                f"got {self.eil_final_probability}"
            )
        check_expert(self.expert)
        if not 0.0 <= self.hil_practice <= 1.0:
            raise ConfigError(f"{_flag('hil_practice')} must be in [0, 1], got {self.hil_practice}")
        if not 0.0 <= self.hil_alone <= 1.0:
            raise ConfigError(f"{_flag('hil_alone')} must be in [0, 1], got {self.hil_alone}")
        if not 0.0 <= self.hil_demo_fraction < 1.0:
            raise ConfigError(
                f"{_flag('hil_demo_fraction')} must be in [0, 1), got {self.hil_demo_fraction}"
            )
        if self.hil_demo_source not in DEMO_SOURCES:
            raise ConfigError(
                f"{_flag('hil_demo_source')} must be one of {', '.join(DEMO_SOURCES)}, "
                f"got {self.hil_demo_source!r}"
            )
        if self.obs_history > 1 and (
            spec.needs_expert_data or (spec.hil and "data" in self.hil_demo_source)
        ):
            raise ConfigError(
                f"{_flag('obs_history')} > 1 cannot be used with --algo {self.algo}: its expert "
                "dataset holds single observations; use obs_history=1"
            )
        if self.hil_expert not in HIL_EXPERTS:
            raise ConfigError(
                f"{_flag('hil_expert')} must be one of {', '.join(HIL_EXPERTS)}, "
                f"got {self.hil_expert!r}"
            )
        if spec.hil and "data" in self.hil_demo_source and not self.expert_data:
            raise ConfigError(
                f"--set hil_demo_source={self.hil_demo_source} needs the expert dataset: pass "
                "--expert-data DIR"
            )
        if self.eil_detect not in DETECTORS:
            raise ConfigError(
                f"{_flag('eil_detect')} must be one of {', '.join(DETECTORS)}, "
                f"got {self.eil_detect!r}"
            )

    @property
    def spec(self):
        return get_algorithm(self.algo)

    @property
    def phantom(self) -> str:
        return self.env.phantom

    @property
    def schedule_length(self) -> int:
        """T of the schedule: ``schedule_episodes``, or the run's episodes."""
        return self.schedule_episodes or self.episodes

    @property
    def out_dir(self) -> Path:
        """One run folder per phantom, algorithm and seed."""
        if self.out:
            return Path(self.out)
        label = phantom_label(self.phantom)
        return Path("recordings/train") / label / self.algo / f"seed{self.seed}"

    def episode_seed(self, episode: int) -> int:
        """The reset seed of training episode ``episode``."""
        return self.seed * TRAIN_SEED_STRIDE + episode

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class EvalConfig:
    """The final policy alone: deterministic actions, no expert, recorded."""

    checkpoint: str  # a checkpoint .zip, or a run folder (its final checkpoint)
    phantom: str = ""  # "" = the phantom it was trained on; any name or path works
    episodes: int = 50
    seed: int = DEFAULT_EVAL_SEED  # episode i is reset with seed + i
    out: str = ""  # "" = <run folder>/eval/<phantom>-seed<seed> (or under recordings/)
    overwrite: bool = False
    frames: str = "training"  # as TrainConfig.frames
    frame_every: int = 1  # camera frame every N-th state; 0: none
    progress: bool = True

    def __post_init__(self) -> None:
        if not self.checkpoint:
            raise ConfigError("--checkpoint is required: a checkpoint .zip or a run folder")
        if self.episodes < 1:
            raise ConfigError(f"--episodes must be >= 1, got {self.episodes}")
        if self.seed < 0:
            raise ConfigError(f"--seed must be >= 0, got {self.seed}")
        _check_recording(self.frames, self.frame_every, "off")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


# field -> the flag of `cathlog train` that sets it (others: --set NAME=VALUE)
FLAGS: dict[str, str] = {
    "algo": "--algo",
    "episodes": "--episodes",
    "seed": "--seed",
    "expert_data": "--expert-data",
    "out": "--out",
    "checkpoint_every": "--checkpoint-every",
    "frames": "--frames",
    "frame_every": "--frame-every",
    "bifurcation_error": "--bifurcation-error",
    "device": "--device",
    "expert": "--expert",
    "observation": "--observation",
}


# --- dataclasses from JSON -----------------------------------------------------------------------


def from_dict[T](cls: type[T], data: dict[str, Any], *, where: str = "config") -> T:
    """Rebuild a (nested, frozen) config dataclass from :func:`dataclasses.asdict` output.

    Lists become tuples where the field is a tuple; nested dataclass fields are rebuilt;
    an unknown key is a :class:`ConfigError` naming it (a config from a newer cathlog).
    """
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"{where}: unknown field(s) {unknown} for {cls.__name__}")
    kwargs = {}
    for name, value in data.items():
        kwargs[name] = _coerce(hints[name], value, f"{where}.{name}")
    return cls(**kwargs)


def _coerce(hint: Any, value: Any, where: str) -> Any:
    if dataclasses.is_dataclass(hint) and isinstance(value, dict):
        return from_dict(hint, value, where=where)
    origin = typing.get_origin(hint)
    if origin is tuple and isinstance(value, list):
        return tuple(value)
    if origin in (typing.Union, types.UnionType):
        for arg in typing.get_args(hint):
            if dataclasses.is_dataclass(arg) and isinstance(value, dict):
                return from_dict(arg, value, where=where)
            if typing.get_origin(arg) is tuple and isinstance(value, list):
                return tuple(value)
    return value


def train_config_from_dict(data: dict[str, Any]) -> TrainConfig:
    if isinstance(data, dict) and "observation" not in data and isinstance(data.get("env"), dict):
        # saved before TrainConfig.observation: the env's observation is the one it ran with
        data = {**data, "observation": data["env"].get("observation", K.OBS_PAPER12)}
    if isinstance(data, dict):
        # fields added with a new default: a config saved before them ran without them, so a
        # resumed run, an experiment's saved plan and the tools that read old runs keep the
        # learner it had (SB3's plain critics, the time limit bootstrapped), not today's default
        data = {**LEGACY_VALUES, **data}
    return from_dict(TrainConfig, data, where="train config")


# the value of a field for a train config saved before the field existed
LEGACY_VALUES: dict[str, Any] = {"critic_layer_norm": False, "time_limit_bootstrap": True}


def load_train_config(path: str | Path) -> TrainConfig:
    """The :class:`TrainConfig` saved as ``train-config.json``."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ConfigError(f"{path}: not a readable train config ({err})") from None
    return train_config_from_dict(data)


def apply_overrides(config: TrainConfig, assignments: list[str]) -> TrainConfig:
    """``NAME=VALUE`` assignments (``--set``) applied to ``config``; values are JSON
    (``0.5``, ``[64, 64]``, ``"bc"``) or a bare string."""
    if not assignments:
        return config
    data = config.to_dict()
    for item in assignments:
        name, sep, raw = item.partition("=")
        name = name.strip().replace("-", "_")
        if not sep or name not in data or name == "env":
            known = ", ".join(n for n in data if n != "env")
            raise ConfigError(f"--set {item!r}: expected NAME=VALUE with NAME one of {known}")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        data[name] = value
    return train_config_from_dict(data)


PHANTOM_HINT = (
    f"a built-in name ({K.DEFAULT_PHANTOM}, arch, tortuous), a phantom file or an anatomy "
    "family (family:renal, family:renal?pool=50)"
)
