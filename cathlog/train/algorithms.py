"""The configurations of one trainer (the paper's five, a warm-started sixth and our
``sac-hil``): which learner, which reward, whether an expert corrects.

Every name in :data:`ALGORITHMS` is the same trainer (:func:`cathlog.train.run.train`) with
three switches, as in the paper's ablation (Table I) plus one warm-started variant::

    name                learner  GAIL reward  expert correction  warm start
    td3                 TD3      -            -                  -
    sac                 SAC      -            -                  -
    sac-gail            SAC      yes          -                  -
    sac-eil             SAC      -            yes                -
    sac-eil-gail        SAC      yes          yes                -
    sac-eil-gail-pre    SAC      yes          yes                from the expert dataset
    sac-hil             SAC      -            selective (ours)   -

``sac-hil`` is ours, not the paper's (:mod:`cathlog.train.hil`): the expert corrects a junction
only when the policy's proposal would take the wrong way, the overridden proposal is labelled
with a failure's reward, half of every batch comes from the interventions, and a Q-filtered
behaviour-cloning term pulls the actor towards them; its policy is meant to steer alone.
"""

from __future__ import annotations

from dataclasses import dataclass

from cathlog import constants as K
from cathlog.errors import ConfigError

LEARNERS = ("sac", "td3")


@dataclass(frozen=True)
class AlgorithmSpec:
    """What one registered configuration switches on."""

    name: str
    learner: str  # "sac" | "td3": the stable-baselines3 algorithm underneath
    gail: bool = False  # hybrid reward with the discriminator's r_GAIL (paper eq. 14-16)
    eil: bool = False  # the expert corrects at bifurcations from ``correction_start`` on
    pretrain: bool = False  # warm start from the expert dataset (see TrainConfig.pretrain)
    # a selective expert, the overridden proposals labelled, intervention batches and a
    # Q-filtered BC term (cathlog.train.hil; TrainConfig's hil_* fields)
    hil: bool = False
    # observations the learner sees at once (TrainConfig.obs_history's default): sac-hil
    # stacks the previous one, since one cannot tell which way to rotate (docs/learning.md)
    obs_history: int = 1
    # the env's observation (TrainConfig.observation's default): the paper's configurations
    # see the paper's 12 fields; sac-hil the route to the target too (docs/observation.md),
    # which says which way to turn at a junction where the 12 cannot (docs/learning.md)
    observation: str = K.OBS_PAPER12
    paper_name: str = ""  # the name in the paper's Table I

    @property
    def needs_expert_data(self) -> bool:
        """GAIL's discriminator and the warm start read the expert dataset."""
        return self.gail or self.pretrain

    @property
    def expert_in_loop(self) -> bool:
        """An expert corrects at junctions (every one, or selectively for ``hil``)."""
        return self.eil or self.hil


ALGORITHMS: dict[str, AlgorithmSpec] = {
    spec.name: spec
    for spec in (
        AlgorithmSpec("td3", "td3", paper_name="TD3"),
        AlgorithmSpec("sac", "sac", paper_name="SAC"),
        AlgorithmSpec("sac-gail", "sac", gail=True, paper_name="SAC-GAIL"),
        AlgorithmSpec("sac-eil", "sac", eil=True, paper_name="SAC-EIL"),
        AlgorithmSpec("sac-eil-gail", "sac", gail=True, eil=True, paper_name="SAC-EIL-GAIL"),
        AlgorithmSpec("sac-eil-gail-pre", "sac", gail=True, eil=True, pretrain=True),
        AlgorithmSpec("sac-hil", "sac", hil=True, obs_history=2, observation=K.OBS_ROUTE),
    )
}
# the paper's five, in the order of its Table I
PAPER_ALGORITHMS: tuple[str, ...] = ("td3", "sac", "sac-gail", "sac-eil", "sac-eil-gail")


def get_algorithm(name: str) -> AlgorithmSpec:
    """The registered configuration ``name``; one clear error for any other name."""
    try:
        return ALGORITHMS[name]
    except KeyError:
        raise ConfigError(
            f"--algo {name!r} is not a registered algorithm; choose one of {', '.join(ALGORITHMS)}"
        ) from None
