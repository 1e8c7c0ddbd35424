"""The end of a study: the report, the rerun views, the results table, the paths, the size.

The report (``cathlog.analysis.write_report``) reads the finished training and evaluation
runs only (the demonstrations are GAIL's data, not a compared algorithm). The views
(``cathlog.analysis.rrd.export_episodes``) are one .rrd of the demonstrations (with their
camera frames) and one of each algorithm's first seed. Both are redone only when the set of
finished runs changed (a run finished, or was redone): ``report/experiment-report.json``
records which runs, and which attempt of each, they show.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
from collections.abc import Callable
from pathlib import Path
from typing import IO

from cathlog.errors import CathlogError
from cathlog.experiment.config import ExperimentConfig
from cathlog.experiment.folder import REPORT, STUDY_ENTRIES, VIEWS, ExperimentResult, folder_bytes
from cathlog.experiment.tasks import MARKER, is_done
from cathlog.fileio import write_json_atomic
from cathlog.untrusted import trusted_marker

REPORT_MARKER = "experiment-report.json"
RESULTS_FILE = "results.md"  # the results table as printed


def _inputs_digest(root: Path, runs: list[str], plan_hash: str, extra: dict) -> str:
    """Which finished runs, and which attempt of each (a redone run has another marker)."""
    digest = hashlib.sha256(json.dumps({"plan": plan_hash, **extra}, sort_keys=True).encode())
    for run in sorted(runs):
        digest.update(run.encode() + b"\0" + (root / run / MARKER).read_bytes())
    return digest.hexdigest()


def _report_marker(path: Path) -> dict:
    """The report marker, or {} when it is corrupt, forged or of the wrong shape (the report
    is then redone: a marker is never trusted beyond what it can prove)."""
    doc = trusted_marker(path) or {}
    files, rrd = doc.get("files", []), doc.get("rrd", [])
    if not (isinstance(files, list) and isinstance(rrd, list)):
        return {"files": []}
    if not all(isinstance(p, str) for p in [doc.get("report", ""), *files, *rrd]):
        return {"files": []}
    return {"files": [], **doc}


def _results_table(study) -> str:
    # matplotlib and rerun (cathlog.analysis) load when a study ends, never in its workers
    from cathlog.analysis import tables as tb

    parts = []
    # training blocks first, as in the paper's Table I; then each evaluation
    for block in sorted(study.blocks, key=lambda b: b.section != "learning"):
        parts.append(f"## {block.title}\n")
        parts.append(tb.markdown(tb.TABLE_I_HEADER, tb.table_i(study, block)))
        if block.section == "learning":
            # Table I's flanked success needs 11 successes in a row; short runs show their
            # progress in the plain success and the convergence beside it
            parts.append(tb.markdown(tb.MORE_HEADER, tb.table_more(study, block)))
    return "\n".join(parts)


def _view_episodes(config: ExperimentConfig, name: str) -> range | None:
    """A training run's last ``view_episodes`` episodes (all for the demonstrations, or 0)."""
    if name == "expert" or not config.view_episodes:
        return None
    return range(max(0, config.episodes - config.view_episodes), config.episodes)


def _views(
    result: ExperimentResult, config: ExperimentConfig, say: Callable[[str], None]
) -> list[Path]:
    # rerun loads only for the views (start-up cost)
    from cathlog.analysis.rrd import export_episodes

    root, plan = result.root, result.plan
    wanted: list[tuple[str, Path]] = []
    for task in plan.tasks:
        if not is_done(root, task, plan.hash):
            continue
        if task.kind == "expert":
            wanted.append(("expert", root / task.id / "run.mcap"))
        elif task.kind == "train":
            algo = task.labels["algorithm"]
            if not any(name.startswith(f"{algo}-seed") for name, _ in wanted):
                wanted.append((f"{algo}-seed{task.labels['seed']}", root / task.id / "train.mcap"))
    folder = root / VIEWS
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    out = []
    for name, recording in wanted:
        path = folder / f"{name}.rrd"
        tmp = folder / f".{name}.rrd.partial"
        try:
            export_episodes(recording, tmp, episodes=_view_episodes(config, name))
        except CathlogError as err:
            say(f"view {name}: not written ({err})")
            tmp.unlink(missing_ok=True)
            continue
        os.replace(tmp, path)
        out.append(path)
    return out


def write_outputs(result: ExperimentResult, config: ExperimentConfig, say) -> None:
    """The report and the views, unless those of the same finished runs are there."""
    # matplotlib and rerun load only for the report (start-up cost)
    from cathlog.analysis import ReportConfig, write_report

    root, plan = result.root, result.plan
    finished = [t.id for t in plan.tasks if is_done(root, t, plan.hash)]
    shown = [t for t in finished if plan.task(t).kind in ("train", "eval")]
    folder = root / REPORT
    digest = _inputs_digest(
        root, finished, plan.hash, {"views": config.views, "report": config.report}
    )
    marker = folder / REPORT_MARKER
    previous = _report_marker(marker)
    if previous.get("digest") == digest and all((root / p).exists() for p in previous["files"]):
        say("report and views up to date (the same finished runs)")
        result.report = root / previous["report"] if previous.get("report") else None
        result.rrd = [root / p for p in previous.get("rrd", [])]
        result.results = (folder / RESULTS_FILE).read_text() if previous.get("report") else ""
        return
    if folder.exists():
        shutil.rmtree(folder)
    files: list[Path] = []
    if config.report and shown:
        say(f"report of {len(shown)} runs -> {folder}")
        report = write_report(
            ReportConfig(inputs=tuple(str(root / t) for t in shown), out=str(folder))
        )
        result.report = folder / "report.html"
        result.results = _results_table(report.study)
        (folder / RESULTS_FILE).write_text(result.results + "\n")
        study_rrd = folder / "study.rrd"
        result.rrd = [study_rrd] if study_rrd.exists() else []
        files += [result.report, folder / RESULTS_FILE]
    if config.views:
        result.rrd += _views(result, config, say)
    files += result.rrd
    folder.mkdir(parents=True, exist_ok=True)
    write_json_atomic(
        marker,
        {
            "digest": digest,
            "runs": finished,
            "report": str(result.report.relative_to(root)) if result.report else "",
            "rrd": [str(p.relative_to(root)) for p in result.rrd],
            "files": [str(p.relative_to(root)) for p in files],
        },
    )


def _rerun_command() -> str:
    found = shutil.which("rerun")
    if found:
        return "rerun"
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.exists() else "rerun"


def human_bytes(n: int) -> str:
    value = float(n)
    for unit in ("B", "kB", "MB", "GB"):
        if value < 1000 or unit == "GB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1000
    return f"{value:.1f} GB"


def finish(
    result: ExperimentResult, config: ExperimentConfig, *, out: IO[str], say: Callable
) -> None:
    """Report, views, then the summary on ``out``: results, paths and commands, the size."""
    root = result.root
    try:
        write_outputs(result, config, say)
    except CathlogError as err:
        say(f"report not written: {err}")
    for name in STUDY_ENTRIES:
        path = root / name
        if path.exists():
            result.sizes[name] = folder_bytes(path)
    result.bytes = folder_bytes(root)
    lines = [""]
    n = len(result.plan.tasks)
    lines.append(
        f"cathlog experiment: {len(result.done)}/{n} runs finished ({len(result.ran)} now, "
        f"{len(result.kept)} kept from before)"
        + (f", {len(result.failed)} failed" if result.failed else "")
        + (f", {len(result.blocked)} not run (a run they need failed)" if result.blocked else "")
    )
    for task_id, why in result.failed.items():
        lines.append(f"  failed: {task_id}: {why}")
    if result.results:
        lines += ["", result.results.rstrip(), ""]
    if result.report:
        lines.append(
            f"report:  {result.report}  (open in a browser: {result.report.resolve().as_uri()})"
        )
    rerun = _rerun_command()
    for path in result.rrd:
        lines.append(f"rerun:   {rerun} {path}")
    parts = ", ".join(
        f"{name} {human_bytes(size)}"
        for name, size in result.sizes.items()
        if name in ("expert", "dataset", "train", "eval", "report", "views", "failed")
    )
    lines.append(f"disk:    {human_bytes(result.bytes)} in {root} ({parts})")
    if not result.ok:
        lines.append(
            "some runs did not finish: see their logs under "
            f"{root / 'logs'}; run the same command again to retry them (finished runs are kept)"
        )
    print("\n".join(lines), file=out, flush=True)
