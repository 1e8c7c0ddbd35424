"""The whole study in one command: demonstrations, dataset, training, evaluation, report.

::

    from cathlog.experiment import profile_config, run_experiment

    result = run_experiment(profile_config("quick", out="recordings/study"))
    result.report          # .../report/report.html
    result.failed          # {} when every run finished

Modules: :mod:`~.config` (the typed config and the profiles), :mod:`~.plan` (the runs, their
folders and configs, ``plan.json``), :mod:`~.tasks` (one run in a worker), :mod:`~.backends`
(local worker processes, Ray tasks), :mod:`~.runner` (scheduling, resuming, retries, Ctrl-C),
:mod:`~.summary` (report, views, the printed results). Importing this package is light.
"""

from cathlog.experiment.config import PROFILES, ExperimentConfig, profile_config
from cathlog.experiment.folder import ExperimentResult
from cathlog.experiment.plan import Plan, Task, build_plan, read_plan
from cathlog.experiment.runner import run_experiment
from cathlog.experiment.tasks import TaskCall, execute_task, is_done

__all__ = [
    "PROFILES",
    "ExperimentConfig",
    "ExperimentResult",
    "Plan",
    "Task",
    "TaskCall",
    "build_plan",
    "execute_task",
    "is_done",
    "profile_config",
    "read_plan",
    "run_experiment",
]
