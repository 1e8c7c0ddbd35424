"""Training: the five algorithms of the paper (and a warm-started sixth) as configurations of
one stable-baselines3 trainer, with autonomous evaluation.

::

    from cathlog.train import TrainConfig, train, EvalConfig, evaluate
    result = train(TrainConfig(algo="sac-eil-gail", seed=0, expert_data="recordings/expert-ds"))
    evaluate(EvalConfig(checkpoint=str(result.out), phantom="arch"))

Importing this package is light; torch and SB3 load when a run starts.
"""

from cathlog.train.algorithms import ALGORITHMS, PAPER_ALGORITHMS, AlgorithmSpec, get_algorithm
from cathlog.train.config import DEFAULT_EVAL_SEED, TRAIN_SEED_STRIDE, EvalConfig, TrainConfig
from cathlog.train.expert_data import ExpertData, load_expert_data
from cathlog.train.schedule import HybridSchedule, TrainClock


def train(config, *, expert=None):
    """One training run (see :func:`cathlog.train.run.train`)."""
    # loaded on use: the package imports light (see above)
    from cathlog.train.run import train as _train

    return _train(config, expert=expert)


def evaluate(config):
    """The final policy alone (see :func:`cathlog.train.evaluation.evaluate`)."""
    # loaded on use: the package imports light (see above)
    from cathlog.train.evaluation import evaluate as _evaluate

    return _evaluate(config)


def make_train_env(config, **kwargs):
    """The training env stack (see :func:`cathlog.train.envs.make_train_env`)."""
    # loaded on use: the package imports light (see above)
    from cathlog.train.envs import make_train_env as _make

    return _make(config, **kwargs)


__all__ = [
    "ALGORITHMS",
    "DEFAULT_EVAL_SEED",
    "PAPER_ALGORITHMS",
    "TRAIN_SEED_STRIDE",
    "AlgorithmSpec",
    "EvalConfig",
    "ExpertData",
    "HybridSchedule",
    "TrainClock",
    "TrainConfig",
    "evaluate",
    "get_algorithm",
    "load_expert_data",
    "make_train_env",
    "train",
]
