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

from cathlog.analysis.metrics import MetricsConfig
from cathlog.analysis.report import ReportConfig
from cathlog.analysis.study import StudyConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    m, st, r = MetricsConfig(), StudyConfig(), ReportConfig.__dataclass_fields__
    parser.add_argument(
        "inputs", nargs="+", metavar="RUN_DIRS_OR_MCAPS", help="run/study folders or .mcap files"
    )
    parser.add_argument("--out", default=r["out"].default, help="report folder")
    parser.add_argument(
        "--proposed",
        default=st.proposed,
        help="the algorithm compared with each other (auto: sac-eil-gail when present)",
    )
    parser.add_argument("--aggregate", default=st.aggregate, choices=("mean", "iqm"))
    parser.add_argument(
        "--bootstrap", type=int, default=st.resamples, help="bootstrap resamples per CI"
    )
    parser.add_argument(
        "--flank", type=int, default=m.flank, help="neighbours each side for flanked success"
    )
    parser.add_argument("--flank-edges", default=m.flank_edges, choices=("truncate", "strict"))
    parser.add_argument("--convergence-window", type=int, default=m.window)
    parser.add_argument("--convergence-threshold", type=float, default=m.threshold)
    parser.add_argument("--convergence-rule", default=m.rule, choices=("stays", "first"))
    parser.add_argument(
        "--time-episodes", default=m.time_episodes, choices=("all", "success", "until_convergence")
    )
    parser.add_argument(
        "--error-source", default=m.error_source, choices=("crossing", "correction")
    )
    parser.add_argument("--error-episodes", default=m.error_episodes, choices=("success", "all"))
    parser.add_argument("--no-rrd", action="store_true", help="do not write study.rrd")


def config_from(args: argparse.Namespace) -> ReportConfig:
    metrics = MetricsConfig(
        flank=args.flank,
        flank_edges=args.flank_edges,
        window=args.convergence_window,
        threshold=args.convergence_threshold,
        rule=args.convergence_rule,
        time_episodes=args.time_episodes,
        error_source=args.error_source,
        error_episodes=args.error_episodes,
    )
    study = StudyConfig(
        metrics=metrics, proposed=args.proposed, aggregate=args.aggregate, resamples=args.bootstrap
    )
    return ReportConfig(inputs=tuple(args.inputs), out=args.out, study=study, rrd=not args.no_rrd)


def main(args: argparse.Namespace) -> int:
    from cathlog.analysis.report import write_report

    config = config_from(args)
    report = write_report(config)
    study = report.study
    print(
        f"report of {len(study.runs)} runs ({len(study.blocks)} blocks, "
        f"{len(study.tests)} tests) -> {report.folder / 'report.html'}"
    )
    for note in study.notes:
        print(f"note: {note}")
    return 0
