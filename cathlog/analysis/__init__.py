"""Analysis from recordings: metrics, statistics across seeds, reports and rerun exports.

Everything is computed from MCAP recordings through :mod:`cathlog.record.reader`, so any
recorded study can be analysed later by anyone who has the files::

    from cathlog.analysis import load_runs, analyse, report

    runs = load_runs(["recordings/study"])        # one Run per recording (or split run)
    study = analyse(runs)                         # per-run metrics, aggregates, tests
    report(["recordings/study"], "recordings/report")   # every output of `cathlog report`

Module by module: :mod:`~cathlog.analysis.runs` (files -> runs), :mod:`~.metrics` (Table I
columns, convergence), :mod:`~.stats` (bootstrap CIs, rank tests, effect sizes, survival),
:mod:`~.study` (grouping and testing), :mod:`~.plots`, :mod:`~.tables`, :mod:`~.report`,
:mod:`~.rrd` (rerun exports) and :mod:`~.synthetic` (synthetic studies for tests and
benchmarks). Import cost: pandas, scipy and matplotlib; nothing of torch or LeRobot.
"""

from cathlog.analysis.metrics import MetricsConfig, metrics_table, run_metrics
from cathlog.analysis.report import Report, ReportConfig, report, write_report
from cathlog.analysis.runs import Run, RunFile, find_recordings, load_run, load_runs
from cathlog.analysis.study import Block, Study, StudyConfig, analyse

__all__ = [
    "Block",
    "MetricsConfig",
    "Report",
    "ReportConfig",
    "Run",
    "RunFile",
    "Study",
    "StudyConfig",
    "analyse",
    "find_recordings",
    "load_run",
    "load_runs",
    "metrics_table",
    "report",
    "run_metrics",
    "write_report",
]
