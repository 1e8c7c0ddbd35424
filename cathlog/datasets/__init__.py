"""MCAP recordings -> LeRobot datasets, and the transitions that training loads from them.

::

    from cathlog.datasets import ConvertConfig, convert, load_transitions, dataset_info

    convert(ConvertConfig(sources=("recordings/expert",), out="datasets/expert"))
    batch = load_transitions("datasets/expert")          # s, a, r, s', done, is_intervention
    dataset_info("datasets/expert")["expert"]["has_expert_data"]

Nothing heavy is imported here: LeRobot (seconds, ~1 GB) loads when a dataset is written or
read.
"""

from cathlog.datasets.convert import ConvertConfig, ConvertResult, convert
from cathlog.datasets.load import (
    Transitions,
    dataset_info,
    load_expert_transitions,
    load_transitions,
)

__all__ = [
    "ConvertConfig",
    "ConvertResult",
    "Transitions",
    "convert",
    "dataset_info",
    "load_expert_transitions",
    "load_transitions",
]
