"""Table I and the test tables as text: cells formatted once, written as Markdown, HTML or LaTeX.

Table I follows the paper's columns (Algorithm, Episodes, Avg. Steps, Success Rate, Avg. Time
(s), Avg. Error (px)), each cell the aggregate across seeds with its 95 % bootstrap CI. Its
success rate is the paper's flanked rule (an episode counts when its neighbours succeeded
too), so the column is named for it, with the plain rate (every successful episode) beside
it: a short run can show 0/40 flanked and 3/40 plain. Evaluation blocks have the plain rate
only. The "more" table holds what the paper's text reports beside it (convergence, return).
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence

import pandas as pd

from cathlog.analysis.metrics import METRICS
from cathlog.analysis.study import Block, Study

Cell = str


def number(value: float, digits: int = 2) -> str:
    return "n/a" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def with_ci(row: pd.Series, metric: str, digits: int = 2, percent: bool = False) -> str:
    """ "7.61 [7.40, 7.83]" (CI omitted for one run; "n/a" when not computable)."""
    scale = 100.0 if percent else 1.0
    unit = "%" if percent else ""
    v, lo, hi = (row[metric], row[f"{metric}_low"], row[f"{metric}_high"])
    if not math.isfinite(v):
        return "n/a"
    text = f"{scale * v:.{digits}f}{unit}"
    if math.isfinite(lo) and math.isfinite(hi) and row[f"{metric}_n"] > 1:
        text += f" [{scale * lo:.{digits}f}, {scale * hi:.{digits}f}]"
    return text


def block_rows(study: Study, block: Block) -> pd.DataFrame:
    t = study.table
    return t[
        (t["section"] == block.section)
        & (t["phantom"] == block.phantom)
        & (t["train_phantom"] == block.train_phantom)
    ]


TABLE_I_HEADER = (
    "Algorithm",
    "Runs",
    "Episodes",
    "Avg. Steps",
    "Flanked success",
    "Plain success",
    "Avg. Time (s)",
    "Avg. Error (px)",
)


def table_i(study: Study, block: Block) -> list[list[Cell]]:
    """Rows of Table I for one block (the header is :data:`TABLE_I_HEADER`)."""
    out = []
    for row in block_rows(study, block).itertuples(index=False):
        r = pd.Series(row._asdict())
        out.append(
            [
                r["algorithm"],
                str(r["runs"]),
                r["episodes_per_run"],
                with_ci(r, "avg_steps"),
                NO_FLANK if block.section == "eval" else _rate(r, "flanked_success_rate"),
                _rate(r, "success_rate"),
                with_ci(r, "avg_time_s"),
                with_ci(r, "avg_error_px"),
            ]
        )
    return out


NO_FLANK = "-"  # evaluation episodes are counted plainly (the policy alone, no learning)
_COUNTS = {"success_rate": "successes", "flanked_success_rate": "flanked_successes"}


def _rate(r: pd.Series, metric: str) -> str:
    """ "7.50% [0.00, 15.00] (3/40)": the rate across runs, its CI and the pooled count."""
    return f"{with_ci(r, metric, percent=True)} ({r[_COUNTS[metric]]}/{r['episodes']})"


MORE_HEADER = (
    "Algorithm",
    "Episodes to convergence (KM median)",
    "Converged runs",
    "Mean return",
    "Crossings measured",
    "Right branch at crossings",
)


def table_more(study: Study, block: Block) -> list[list[Cell]]:
    out = []
    per_run = study.block_runs(block)
    for row in block_rows(study, block).itertuples(index=False):
        r = pd.Series(row._asdict())
        mine = per_run[per_run["algorithm"] == r["algorithm"]]
        branch = mine["intended_branch_rate"].mean()
        median = r["convergence_median_km"]
        out.append(
            [
                r["algorithm"],
                number(median, 0) if math.isfinite(median) else "not reached",
                f"{r['converged_runs']}/{r['runs']}",
                with_ci(r, "mean_return", digits=1),
                str(r["crossings"]),
                "n/a" if not math.isfinite(branch) else f"{100 * branch:.1f}%",
            ]
        )
    return out


TEST_HEADER = (
    "Metric",
    "Test",
    "Comparison",
    "Runs",
    "Statistic",
    "p",
    "p (Holm)",
    "Sig.",
    "P(improvement)",
    "Cliff's δ",
    "Smallest p possible",
    "Note",
)


def _p(value: float) -> str:
    if not math.isfinite(value):
        return "n/a"
    return f"{value:.2g}" if value < 0.001 else f"{value:.4f}"


def test_rows(study: Study, block: Block) -> list[list[Cell]]:
    t = study.tests
    rows = t[
        (t["section"] == block.section)
        & (t["phantom"] == block.phantom)
        & (t["train_phantom"] == block.train_phantom)
    ]
    out = []
    for r in rows.itertuples(index=False):
        comparison = "all algorithms" if r.other == "(all)" else f"{r.proposed} vs {r.other}"
        runs = (
            f"{r.runs} runs, {r.groups} groups"
            if r.other == "(all)"
            else f"{r.n1:.0f} vs {r.n2:.0f}"
        )
        out.append(
            [
                METRICS[r.metric][0] if r.metric in METRICS else r.metric,
                r.test,
                comparison,
                runs,
                number(r.statistic, 3),
                _p(r.p),
                _p(r.p_holm),
                r.stars or "n/a",
                number(r.prob_improvement, 2),
                number(r.cliffs_delta, 2),
                _p(r.p_min),
                r.note,
            ]
        )
    return out


# --- writers ------------------------------------------------------------------------------
def markdown(header: Sequence[str], rows: Sequence[Sequence[Cell]]) -> str:
    def line(cells) -> str:
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"

    return "\n".join([line(header), line(["---"] * len(header)), *map(line, rows)]) + "\n"


def html_table(header: Sequence[str], rows: Sequence[Sequence[Cell]], cls: str = "") -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>" for row in rows
    )
    return f'<table class="{cls}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def _tex(text: str) -> str:
    for a, b in (("\\", r"\textbackslash{}"), ("%", r"\%"), ("&", r"\&"), ("_", r"\_")):
        text = text.replace(a, b)
    return text.replace("#", r"\#").replace("δ", r"$\delta$")


LATEX_NOTE = (
    "Note: Flanked success counts an episode that reaches the target and is flanked by "
    "{flank} consecutive successful episodes both before and after ({edges}); plain success "
    "counts every episode that reaches the target. Avg. Time is the "
    "mean simulated duration per episode ({time}). Avg. Error is the mean deviation from the "
    "expert pose (translation + rotation, px) at bifurcations, computed per {episodes} "
    "episode ({source}). Each cell: the {aggregate} across runs (seeds) [95\\% stratified "
    "bootstrap CI]; success counts pooled over runs."
)


def latex_table_i(study: Study, block: Block) -> str:
    """A booktabs table like the paper's Table I (needs ``booktabs``)."""
    m = study.config.metrics
    edges = (
        "at the ends of a run only the existing neighbours are checked"
        if m.flank_edges == "truncate"
        else "episodes with fewer neighbours never count"
    )
    note = LATEX_NOTE.format(
        flank=m.flank,
        edges=edges,
        time={"all": "all episodes", "success": "successful episodes"}.get(
            m.time_episodes, "episodes until convergence"
        ),
        episodes="successful" if m.error_episodes == "success" else "",
        source="measured at each junction crossing"
        if m.error_source == "crossing"
        else "the expert corrections' final errors",
        aggregate="interquartile mean" if study.config.aggregate == "iqm" else "mean",
    )
    if block.section == "eval":
        note = note.split(" Avg. Time")[0].replace(
            f"Flanked success counts an episode that reaches the target and is flanked by "
            f"{m.flank} consecutive successful episodes both before and after ({edges}); plain "
            "success counts every episode that reaches the target",
            "An episode is counted as successful if it reaches the target (plain success)",
        )
        note += " Evaluation: the final policy alone, without the expert."
    label = f"tab:{block.section}-{block.phantom}".replace("_", "-")
    lines = [
        r"\begin{table*}[t]",
        r"\centering",
        r"\caption{Comparison of Autonomous Navigation Across RL Algorithms: "
        + _tex(block.title)
        + "}",
        rf"\label{{{label}}}",
        r"\setlength{\tabcolsep}{6pt}",
        r"\renewcommand{\arraystretch}{1.3}",
        r"\small",
        r"\begin{tabular*}{\textwidth}{@{\extracolsep{\fill}} l "
        + " ".join("c" * (len(TABLE_I_HEADER) - 1))
        + "}",
        r"\toprule",
        " & ".join(rf"\textbf{{{_tex(h)}}}" for h in TABLE_I_HEADER) + r" \\",
        r"\midrule",
    ]
    for row in table_i(study, block):
        lines.append(" & ".join(_tex(c) for c in row) + r" \\")
    lines += [
        r"\bottomrule",
        r"\end{tabular*}",
        r"\vspace{0.5ex}",
        r"\begin{minipage}{\textwidth}",
        r"\footnotesize",
        _tex_note(note),
        r"\end{minipage}",
        r"\end{table*}",
    ]
    return "\n".join(lines) + "\n"


def _tex_note(note: str) -> str:
    # the note was written with \% already; escape only underscores
    return note.replace("_", r"\_")
