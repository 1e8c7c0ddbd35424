"""Report time for a study of 5 configurations x 10 seeds x 300 episodes; .rrd export rate.

    python benchmarks/bench_report.py [--seeds 10] [--episodes 300] [--study DIR]
                                      [--rrd-episodes 20]

**Report.** Writes a synthetic training study (:mod:`cathlog.analysis.synthetic`: one
recording per algorithm and seed with the run record training writes, steps, corrections,
fuzzy iterations and summaries; no frames) into ``--study`` (default: a temporary folder;
an existing study there is reused), then times ``write_report`` end to end (every output,
study.rrd included) and its parts measured separately in the same run: reading the
recordings, the analysis (metrics, bootstrap CIs, tests), the figures, study.rrd. Target: the
report in <= 60 s.

**View export.** Records ``--rrd-episodes`` heuristic episodes with a 960x720 frame every
state (``cathlog record``), then exports them with ``export_episodes`` (JPEG q90, the
default, and raw frames), and reads the frames alone with ``reader.iter_frames`` for
comparison; prints frames/s of each (the export end to end: reading every table, the
overlays, series and events, the frames) and its ratio to the read rate, in one run.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path


def _timed(fn, *args, **kwargs):
    start = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - start


def bench_report(study: Path, seeds: int, episodes: int) -> None:
    from cathlog.analysis import synthetic
    from cathlog.analysis.report import ReportConfig, write_report

    if not any(study.rglob("*.mcap")):
        _, seconds = _timed(synthetic.write_study, study, seeds=seeds, episodes=episodes)
        print(f"wrote the synthetic study in {seconds:.1f} s (not part of the report time)")
    files = sorted(study.rglob("*.mcap"))
    size = sum(f.stat().st_size for f in files) / 1e6
    print(f"study: {len(files)} runs, {size:.0f} MB, {seeds} seeds x {episodes} episodes")
    with tempfile.TemporaryDirectory(dir=".") as out:
        config = ReportConfig(inputs=(str(study),), out=out)
        report, total = _timed(write_report, config)
        parts = _parts(config, report.study)
    print(f"report: {total:.1f} s end to end (target <= 60 s) for {len(report.study.runs)} runs")
    for name, seconds in parts.items():
        print(f"  {name:<28} {seconds:6.1f} s")


def _parts(config, study) -> dict[str, float]:
    from cathlog.analysis import plots
    from cathlog.analysis.rrd import export_study
    from cathlog.analysis.runs import load_runs
    from cathlog.analysis.study import analyse

    runs, read = _timed(load_runs, config.inputs)
    _, analysed = _timed(analyse, runs, config.study)
    with tempfile.TemporaryDirectory(dir=".") as out:
        start = time.perf_counter()
        for block in study.blocks:
            for draw in (
                plots.error_boxplot,
                plots.metric_boxplots,
                plots.kpi_comparison,
                plots.reward_curves,
                plots.learning_curves,
                plots.convergence_curves,
            ):
                plots.save(draw(study, block), Path(out), draw.__name__)
        figures = time.perf_counter() - start
        _, rrd = _timed(export_study, study, Path(out) / "study.rrd")
    return {
        "read recordings + hashes": read,
        "analysis (CIs, tests)": analysed,
        "figures (PNG + SVG)": figures,
        "study.rrd": rrd,
    }


def bench_view(episodes: int) -> None:
    from cathlog.analysis.rrd import export_episodes
    from cathlog.record import reader
    from cathlog.record.session import RecordConfig, run

    with tempfile.TemporaryDirectory(dir=".") as tmp:
        run(
            RecordConfig(policy="heuristic", episodes=episodes, out=tmp, frames="raw"),
            progress=False,
        )
        path = Path(tmp) / "run.mcap"
        frames, read = _timed(lambda: sum(1 for _ in reader.iter_frames(path)))
        jpeg, t_jpeg = _timed(export_episodes, path, Path(tmp) / "jpeg.rrd")
        raw, t_raw = _timed(export_episodes, path, Path(tmp) / "raw.rrd", jpeg_quality=0)
        sizes = {n: (Path(tmp) / f"{n}.rrd").stat().st_size / 1e6 for n in ("jpeg", "raw")}
        mb = path.stat().st_size / 1e6
    print(f"view export of {episodes} episodes, {frames} frames of 960x720 ({mb:.0f} MB):")
    print(f"  read frames alone (iter_frames)  {frames / read:7.1f} frames/s")
    print(
        f"  export end to end, JPEG q90      {jpeg['frames'] / t_jpeg:7.1f} frames/s "
        f"({sizes['jpeg']:.1f} MB; {read / t_jpeg:.2f} x the read rate)"
    )
    print(
        f"  export end to end, raw frames    {raw['frames'] / t_raw:7.1f} frames/s "
        f"({sizes['raw']:.1f} MB; {read / t_raw:.2f} x the read rate)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--study", default="", help="study folder (reused when it has runs)")
    parser.add_argument("--rrd-episodes", type=int, default=20)
    args = parser.parse_args()
    print(f"load average: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if args.study:
        bench_report(Path(args.study), args.seeds, args.episodes)
    else:
        with tempfile.TemporaryDirectory(dir=".") as study:
            bench_report(Path(study), args.seeds, args.episodes)
    bench_view(args.rrd_episodes)
    print(f"load average: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
