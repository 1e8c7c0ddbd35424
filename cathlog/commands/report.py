"""``cathlog report``: Table I, significance, figures and a rerun overview from recordings.

::

    cathlog report recordings/study --out recordings/report
    cathlog report run-a/ run-b/run.mcap --proposed sac-eil --aggregate iqm

Every input is a run folder, a study folder (searched recursively) or a ``.mcap`` file; runs
group by the algorithm and phantom their ``run`` record names. See
:mod:`cathlog.analysis.report` for what is written and :mod:`cathlog.analysis.metrics` /
:mod:`cathlog.analysis.stats` for the definitions.
"""

from __future__ import annotations

import argparse

from cathlog.analysis.report import ReportConfig, write_report
from cathlog.commands._flags import ConfigFlags, Flag

FLAGS = ConfigFlags(
    ReportConfig,
    [
        Flag("inputs", "inputs", metavar="RUN_DIRS_OR_MCAPS"),
        "out",
        Flag(
            "study.proposed",
            help="the algorithm compared with each other (auto: sac-eil-gail when present)",
        ),
        Flag("study.aggregate", choices=("mean", "iqm")),
        Flag("study.resamples", "--bootstrap"),
        Flag("study.metrics.flank", help="neighbours each side for flanked success"),
        Flag(
            "study.metrics.flank_edges",
            help="the first and last --flank episodes: truncate checks only the neighbours "
            "that exist; strict never counts an episode with fewer",
        ),
        Flag("study.metrics.window", "--convergence-window"),
        Flag("study.metrics.threshold", "--convergence-threshold"),
        Flag("study.metrics.rule", "--convergence-rule"),
        Flag(
            "study.metrics.time_episodes",
            help="the episodes Avg. Time (s) is the mean over (until_convergence: all when "
            "censored)",
        ),
        Flag(
            "study.metrics.error_source",
            help="Avg. Error from the deviations at every junction crossing (every algorithm), "
            "or the final errors of the expert corrections (EIL runs only)",
        ),
        Flag("study.metrics.error_episodes", help="the episodes Avg. Error is the mean over"),
        Flag("rrd", help="do not write study.rrd"),
    ],
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    FLAGS.add_to(parser)


def main(args: argparse.Namespace) -> int:
    report = write_report(FLAGS.build(args))
    study = report.study
    print(
        f"report of {len(study.runs)} runs ({len(study.blocks)} blocks, "
        f"{len(study.tests)} tests) -> {report.folder / 'report.html'}"
    )
    for note in study.notes:
        print(f"note: {note}")
    return 0
