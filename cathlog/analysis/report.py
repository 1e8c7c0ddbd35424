"""``write_report``: a study's recordings -> report.html, report.md, tables, p-values, figures.

Written into one folder::

    report.html     self-contained (figures embedded as PNG data), opens offline
    report.md       the same text, figures linked from figures/
    table.csv       one row per (block, algorithm): every aggregate with its CI and counts
    table.tex       Table I per block, booktabs, like the paper's
    pvalues.csv     every test: Kruskal-Wallis, planned Mann-Whitney U (Holm), log-rank
    runs.csv        one row per run: its metrics, files and hashes (every number traces back)
    inputs.csv      every input file: path, bytes, SHA-256, run
    figures/*.png|svg
    study.rrd       error distributions and learning curves per algorithm (rerun)
    report-config.json

Nothing here depends on the wall clock: the same recordings and config write the same files.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import pandas as pd

from cathlog.analysis import plots
from cathlog.analysis import tables as tb
from cathlog.analysis.metrics import METRICS
from cathlog.analysis.runs import load_runs
from cathlog.analysis.stats import STAR_LEVELS, min_p_value
from cathlog.analysis.study import (
    SECTION_EVAL,
    SECTION_LEARNING,
    Block,
    Study,
    StudyConfig,
    analyse,
)
from cathlog.errors import ConfigError

CONFIG_FILE = "report-config.json"
FIGURES = "figures"


@dataclass(frozen=True)
class ReportConfig:
    """``cathlog report``: what to read, where to write, how to aggregate and test."""

    inputs: tuple[str, ...] = ()  # run folders, study folders or .mcap files
    out: str = "recordings/report"  # the report folder
    study: StudyConfig = field(default_factory=StudyConfig)
    rrd: bool = True  # also write study.rrd (rerun)

    def __post_init__(self) -> None:
        if not self.inputs:
            raise ConfigError(
                "cathlog report needs at least one recording: pass run folders, study folders "
                "or .mcap files (RUN_DIRS_OR_MCAPS...)"
            )
        out = Path(self.out)
        if out.exists() and not out.is_dir():
            raise ConfigError(f"--out {out} exists and is not a folder; choose a folder")


@dataclass
class Report:
    study: Study
    folder: Path
    files: list[Path]


def _figures(study: Study, folder: Path) -> dict[str, list[tuple[str, Path]]]:
    """Every figure, per block slug: [(caption title, png path)] (SVG beside each)."""
    out: dict[str, list[tuple[str, Path]]] = {}
    learning = [b for b in study.blocks if b.section == SECTION_LEARNING]
    evals = [b for b in study.blocks if b.section == SECTION_EVAL]
    for block in study.blocks:
        slug = block.slug
        figures = [
            ("Error at bifurcations (Fig. 5)", "errors", plots.error_boxplot),
            ("Per-seed metrics with significance", "metrics", plots.metric_boxplots),
            ("Normalised KPIs (Fig. 4a)", "kpis", plots.kpi_comparison),
        ]
        if block in learning:
            figures += [
                ("Reward per episode (Fig. 4b)", "reward", plots.reward_curves),
                ("Learning curves", "learning", plots.learning_curves),
                ("Convergence (Kaplan-Meier)", "convergence", plots.convergence_curves),
            ]
        out[slug] = [
            (title, plots.save(draw(study, block), folder, f"{name}-{slug}")[0])
            for title, name, draw in figures
        ]
    if evals:
        out["eval"] = [
            (
                "Evaluation success",
                plots.save(plots.eval_bars(study, evals), folder, "eval-success")[0],
            )
        ]
    return out


def _span(counts: list[int]) -> str:
    return str(counts[0]) if min(counts) == max(counts) else f"{min(counts)}-{max(counts)}"


def _p_min_sentence(study: Study, block: Block) -> str:
    rows = study.block_runs(block)
    counts = rows.groupby("algorithm").size()
    n1 = int(counts.get(block.proposed, 0))
    others = [int(counts[a]) for a in block.algorithms if a != block.proposed]
    if not others:
        return (
            "Only one algorithm here: no comparison can be tested (the tests below are marked "
            "as such)."
        )
    m = len(others)
    lo = min(min_p_value(n1, n2) for n2 in others) if n1 else math.nan
    text = (
        f"Seeds are the unit of analysis. With {n1} run(s) of {block.proposed} and "
        f"{_span(others)} of each other algorithm, the smallest two-sided "
        f"Mann-Whitney p these runs allow is {lo:.2g}"
        if n1
        else f"There are no runs of {block.proposed}: no planned comparison can be tested"
    )
    if n1:
        text += f"; after Holm over {m} comparisons, {min(1.0, m * lo):.2g}."
        unreachable = [mark for level, mark in STAR_LEVELS if min(1.0, m * lo) >= level]
        if unreachable:
            text += (
                f" Stars {', '.join(unreachable)} cannot appear with this many seeds, whatever "
                "the data."
            )
    else:
        text += "."
    return text


def _choices(study: Study) -> list[str]:
    m, c = study.config.metrics, study.config
    return [
        f"Flanked success (the paper's Table I): an episode counts if it reached the target "
        f"and the {m.flank} episodes before and after it did too; at a run's ends "
        + (
            "only the neighbours that exist are checked."
            if m.flank_edges == "truncate"
            else "an episode with fewer neighbours never counts."
        )
        + " Plain success: every episode that reached the target (the only rate of an "
        "evaluation, where nothing is learned). A run that is still learning can show 0 "
        "flanked beside a few plain successes.",
        f"Episodes to convergence: the first episode from which the success rate over "
        f"{m.window} episodes {'stays' if m.rule == 'stays' else 'first reaches'} >= "
        f"{m.threshold:g}; runs that never converge are censored at their episode count "
        "(Kaplan-Meier, log-rank).",
        "Avg. time: the mean simulated duration of "
        + {
            "all": "every episode",
            "success": "the successful episodes",
            "until_convergence": "the episodes before convergence (all when censored)",
        }[m.time_episodes]
        + " (s, simulation time).",
        "Avg. error: per episode, the mean over its bifurcations of e_trans (px) + e_rot (px), "
        "where e_rot (px) = |D_target - D| (the paper's e_rot, its E <-> e map gives the deg: 90 "
        "deg over D_max); averaged over "
        + ("successful episodes" if m.error_episodes == "success" else "all episodes")
        + ", from "
        + (
            "the deviation measured at every junction crossing (the same measure for every "
            "algorithm, cathlog.control.crossing)."
            if m.error_source == "crossing"
            else "the final errors of the expert corrections (EIL runs only)."
        ),
        f"Aggregates: the {'interquartile mean' if c.aggregate == 'iqm' else 'mean'} across "
        f"runs with a 95% percentile bootstrap CI ({c.resamples} resamples, stratified by "
        "phantom).",
        "Tests: Kruskal-Wallis across all algorithms; planned two-sided Mann-Whitney U of the "
        "proposed algorithm against each other, Holm-adjusted per metric; effect sizes "
        "P(improvement) (ties half) and Cliff's δ (proposed minus other); convergence by "
        "log-rank. The error boxplots pool episodes (descriptive, as the paper's Fig. 5); "
        "their stars come from these seed-level tests. Stars: * p<0.05, ** p<0.01, "
        "*** p<0.001, ns not significant, n/a not computable.",
    ]


def _inputs(study: Study) -> pd.DataFrame:
    rows = [
        {"path": str(f.path), "bytes": f.bytes, "sha256": f.sha256, "run": r.label}
        for r in study.runs
        for f in r.files
    ]
    return pd.DataFrame(rows, columns=["path", "bytes", "sha256", "run"])


def _runs_csv(study: Study) -> pd.DataFrame:
    files = {r.label: ";".join(str(f.path) for f in r.files) for r in study.runs}
    hashes = {r.label: ";".join(f.sha256 for f in r.files) for r in study.runs}
    out = study.per_run.drop(columns=["train_block"]).copy()
    out["files"] = out["run"].map(files)
    out["sha256"] = out["run"].map(hashes)
    return out


# --- documents ------------------------------------------------------------------------------
def _markdown(study: Study, figures, folder: Path) -> str:
    parts = ["# cathlog report\n"]
    parts.append(
        f"{len(study.runs)} run(s) from {sum(len(r.files) for r in study.runs)} file(s); "
        f"blocks: {', '.join(b.title for b in study.blocks)}.\n"
    )
    parts.append("## Definitions\n")
    parts += [f"- {c}" for c in _choices(study)]
    parts.append("")
    for block in study.blocks:
        slug = block.slug
        parts.append(f"## {block.title}\n")
        parts.append(tb.markdown(tb.TABLE_I_HEADER, tb.table_i(study, block)))
        parts.append(tb.markdown(tb.MORE_HEADER, tb.table_more(study, block)))
        parts.append(_p_min_sentence(study, block) + "\n")
        parts.append("### Tests\n")
        parts.append(tb.markdown(tb.TEST_HEADER, tb.test_rows(study, block)))
        for title, png in figures.get(slug, []):
            parts.append(f"![{title}]({png.relative_to(folder).as_posix()})\n")
    for title, png in figures.get("eval", []):
        parts.append(f"![{title}]({png.relative_to(folder).as_posix()})\n")
    if study.notes:
        parts.append("## Notes\n")
        parts += [f"- {n}" for n in study.notes]
        parts.append("")
    parts.append("## Inputs\n")
    rows = [[r.path, str(r.bytes), r.sha256, r.run] for r in _inputs(study).itertuples()]
    parts.append(tb.markdown(("File", "Bytes", "SHA-256", "Run"), rows))
    return "\n".join(parts)


CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1250px; color: #222;
       padding: 0 1em; line-height: 1.45; }
table { border-collapse: collapse; margin: 0.8em 0 1.4em; font-size: 0.88em; }
th, td { border-bottom: 1px solid #ddd; padding: 0.3em 0.7em; text-align: left; }
thead th { border-bottom: 2px solid #444; }
table.inputs td { font-family: ui-monospace, monospace; font-size: 0.85em; word-break: break-all; }
figure { margin: 1.2em 0; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { color: #555; font-size: 0.9em; }
.note { color: #7a4d00; }
"""


def _img(png: Path) -> str:
    data = base64.b64encode(png.read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(png.stem)}" src="data:image/png;base64,{data}">'


def _html(study: Study, figures) -> str:
    body = ["<h1>cathlog report</h1>"]
    body.append(
        f"<p>{len(study.runs)} run(s) from {sum(len(r.files) for r in study.runs)} file(s); "
        f"blocks: {html.escape(', '.join(b.title for b in study.blocks))}.</p>"
    )
    body.append("<h2>Definitions</h2><ul>")
    body += [f"<li>{html.escape(c)}</li>" for c in _choices(study)]
    body.append("</ul>")
    for block in study.blocks:
        slug = block.slug
        body.append(f"<h2>{html.escape(block.title)}</h2>")
        body.append(tb.html_table(tb.TABLE_I_HEADER, tb.table_i(study, block), "table-i"))
        body.append(tb.html_table(tb.MORE_HEADER, tb.table_more(study, block)))
        body.append(f"<p>{html.escape(_p_min_sentence(study, block))}</p>")
        body.append("<h3>Tests</h3>")
        body.append(tb.html_table(tb.TEST_HEADER, tb.test_rows(study, block), "tests"))
        for title, png in figures.get(slug, []):
            body.append(
                f"<figure>{_img(png)}<figcaption>{html.escape(title)}</figcaption></figure>"
            )
    for title, png in figures.get("eval", []):
        body.append(f"<figure>{_img(png)}<figcaption>{html.escape(title)}</figcaption></figure>")
    if study.notes:
        body.append("<h2>Notes</h2><ul>")
        body += [f'<li class="note">{html.escape(n)}</li>' for n in study.notes]
        body.append("</ul>")
    body.append("<h2>Inputs</h2>")
    rows = [[r.path, str(r.bytes), r.sha256, r.run] for r in _inputs(study).itertuples()]
    body.append(tb.html_table(("File", "Bytes", "SHA-256", "Run"), rows, "inputs"))
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        "<title>cathlog report</title>"
        f"<style>{CSS}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n"
    )


def _csv(frame: pd.DataFrame, path: Path) -> Path:
    frame.to_csv(path, index=False, float_format="%.10g", lineterminator="\n")
    return path


def write_report(config: ReportConfig) -> Report:
    """Read every run, analyse, write every output into ``config.out``; returns what it wrote."""
    runs = load_runs(config.inputs)
    study = analyse(runs, config.study)
    folder = Path(config.out)
    folder.mkdir(parents=True, exist_ok=True)
    figures = _figures(study, folder / FIGURES)
    files = [
        png.with_suffix(s) for figs in figures.values() for _, png in figs for s in (".png", ".svg")
    ]
    files.append(_csv(study.table, folder / "table.csv"))
    files.append(_csv(study.tests, folder / "pvalues.csv"))
    files.append(_csv(_runs_csv(study), folder / "runs.csv"))
    files.append(_csv(_inputs(study), folder / "inputs.csv"))
    tex = "\n".join(tb.latex_table_i(study, b) for b in study.blocks)
    (folder / "table.tex").write_text(tex)
    (folder / "report.md").write_text(_markdown(study, figures, folder))
    (folder / "report.html").write_text(_html(study, figures))
    files += [folder / n for n in ("table.tex", "report.md", "report.html")]
    if config.rrd:
        # rerun loads only when study.rrd is written (start-up cost)
        from cathlog.analysis.rrd import export_study

        files.append(export_study(study, folder / "study.rrd"))
    saved = {**asdict(config), "inputs": list(config.inputs)}
    (folder / CONFIG_FILE).write_text(json.dumps(saved, indent=2, sort_keys=True) + "\n")
    files.append(folder / CONFIG_FILE)
    return Report(study, folder, files)


def report(
    inputs: Iterable[str | os.PathLike[str]], out: str | os.PathLike[str], **study
) -> Report:
    """``write_report`` with keyword arguments (``StudyConfig`` fields), for scripts."""
    return write_report(
        ReportConfig(inputs=tuple(map(str, inputs)), out=str(out), study=StudyConfig(**study))
    )


__all__ = ["METRICS", "Report", "ReportConfig", "report", "write_report"]
