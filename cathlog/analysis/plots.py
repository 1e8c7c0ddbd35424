"""The report's figures (matplotlib, no display): each a function of a Study and a Block.

* :func:`error_boxplot`: the paper's Fig. 5, error distributions per algorithm, episodes pooled
  across seeds (descriptive); the stars come from the seed-level tests (Holm-adjusted
  Mann-Whitney U of the proposed algorithm against each other) and each seed's mean is a dot.
* :func:`metric_boxplots`: every tested metric per seed, with the same stars.
* :func:`kpi_comparison`: the paper's Fig. 4a, each KPI normalised by its largest value across
  the algorithms (arrows say which way is better), with the CIs.
* :func:`reward_curves`: the paper's Fig. 4b, episode return per episode (a rolling mean),
  the mean across seeds with its 95 % bootstrap band.
* :func:`learning_curves`: the success rate over the last ``window`` episodes, same band.
* :func:`convergence_curves`: Kaplan-Meier estimates of the fraction of runs converged.
* :func:`eval_bars`: evaluation success per phantom.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, never a window
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from cathlog.analysis import stats as st
from cathlog.analysis.metrics import METRICS, counted_errors, trailing_success
from cathlog.analysis.study import ALGORITHM_ORDER, CONVERGENCE, TESTED, Block, Study

DPI = 130
STAR_COLOR = "#c0392b"  # the paper's red asterisks
RETURN_SMOOTHING = 10  # episodes in the rolling mean of the reward curves


def colors(algorithms) -> dict[str, tuple]:
    """One colour per algorithm: the paper's five always the same, others after them."""
    cmap = plt.get_cmap("tab10")
    others = sorted(a for a in algorithms if a not in ALGORITHM_ORDER)
    index = {a: i for i, a in enumerate(ALGORITHM_ORDER)}
    index.update({a: len(ALGORITHM_ORDER) + i for i, a in enumerate(others)})
    return {a: cmap(index[a] % 10) for a in algorithms}


def save(fig: Figure, folder: Path, name: str) -> list[Path]:
    """``folder/name.png`` and ``folder/name.svg``; the figure is closed."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = [folder / f"{name}.png", folder / f"{name}.svg"]
    # no dates or versions in the files: the same study draws the same bytes
    fig.savefig(paths[0], dpi=DPI, metadata={"Software": None})
    with matplotlib.rc_context({"svg.hashsalt": "cathlog"}):  # SVG ids from a fixed salt
        fig.savefig(paths[1], metadata={"Date": None, "Creator": None})
    plt.close(fig)
    return paths


def _label(metric: str) -> str:
    name, unit, better = METRICS[metric]
    arrow = "↑" if better > 0 else "↓"
    return f"{name}{f' ({unit})' if unit else ''} {arrow}"


def _stars_for(study: Study, block: Block, metric: str) -> dict[str, str]:
    t = study.tests
    rows = t[
        (t["section"] == block.section)
        & (t["phantom"] == block.phantom)
        & (t["train_phantom"] == block.train_phantom)
        & (t["metric"] == metric)
        & (t["test"] != "kruskal-wallis")
    ]
    return {r.other: (r.stars or "n/a") for r in rows.itertuples()}


def _annotate_boxes(ax, positions, tops, marks: list[str], empty=()) -> None:
    span = ax.get_ylim()[1] - ax.get_ylim()[0]
    for x, top, mark, none in zip(
        positions, tops, marks, empty or [False] * len(marks), strict=True
    ):
        if none:  # nothing to draw: say so where the box would be
            ax.text(x, top + 0.03 * span, "no data", ha="center", va="bottom", color="0.45")
            continue
        if not mark:
            continue
        color = STAR_COLOR if "*" in mark else "0.35"
        ax.text(x, top + 0.03 * span, mark, ha="center", va="bottom", color=color, fontsize=12)
    low, high = ax.get_ylim()
    ax.set_ylim(low, high + 0.12 * span)


def _boxes(ax, data: list[np.ndarray], algorithms: list[str], block: Block, palette) -> list:
    shown = [d if len(d) else np.array([np.nan]) for d in data]
    parts = ax.boxplot(shown, patch_artist=True, widths=0.55, showfliers=True)
    ax.set_xticks(range(1, len(algorithms) + 1), algorithms)
    for tick, algorithm in zip(ax.get_xticklabels(), algorithms, strict=True):
        tick.set_fontweight("bold" if algorithm == block.proposed else "normal")
    for patch, algorithm in zip(parts["boxes"], algorithms, strict=True):
        patch.set_facecolor((*palette[algorithm][:3], 0.45))
        patch.set_edgecolor("black" if algorithm == block.proposed else "0.3")
        patch.set_linewidth(2.0 if algorithm == block.proposed else 1.0)
    for flier in parts["fliers"]:
        flier.set(marker=".", markersize=3, alpha=0.4)
    return [
        float(np.nanmax(d)) if len(d) and np.isfinite(d).any() else ax.get_ylim()[0] for d in data
    ]


def _caption(fig: Figure, text: str) -> None:
    fig.text(0.01, 0.01, text, fontsize=8, color="0.3", ha="left", va="bottom", wrap=True)


def error_boxplot(study: Study, block: Block) -> Figure:
    """Fig. 5: per-episode error (px) per algorithm, episodes pooled; seed means as dots."""
    algorithms = list(block.algorithms)
    palette = colors(algorithms)
    only_success = study.config.metrics.error_episodes == "success"
    data, seed_means = [], []
    for algorithm in algorithms:
        pooled, means = [], []
        for run in study.runs_of(block, algorithm):
            errors = counted_errors(run, study.config.metrics)
            pooled.append(errors.to_numpy(float))
            if len(errors):
                means.append(float(errors.mean()))
        data.append(np.concatenate(pooled) if pooled else np.zeros(0))
        seed_means.append(np.asarray(means))
    fig, ax = plt.subplots(figsize=(max(6.0, 1.3 * len(algorithms) + 2), 4.8))
    tops = _boxes(ax, data, algorithms, block, palette)
    rng = np.random.default_rng(0)  # jitter only
    for i, means in enumerate(seed_means, start=1):
        ax.scatter(i + rng.uniform(-0.12, 0.12, len(means)), means, s=14, color="black", zorder=3)
    marks = _stars_for(study, block, "avg_error_px")
    empty = [not np.isfinite(d).any() for d in data]
    _annotate_boxes(
        ax, range(1, len(algorithms) + 1), tops, [marks.get(a, "") for a in algorithms], empty
    )
    episodes = "successful episodes" if only_success else "episodes"
    ax.set_ylabel("deviation from the expert pose (px)\ntranslation + rotation")
    ax.set_title(f"Error at bifurcations: {block.title.lower()}")
    ax.grid(axis="y", alpha=0.3)
    fig.subplots_adjust(bottom=0.2, top=0.9)
    _caption(
        fig,
        f"Boxes: {episodes} pooled across seeds (descriptive). Dots: each seed's mean. "
        f"Stars: seed-level Mann-Whitney U against {block.proposed}, Holm-adjusted "
        "(* p<0.05, ** p<0.01, *** p<0.001, ns: not significant, n/a: not computable).",
    )
    return fig


def metric_boxplots(study: Study, block: Block) -> Figure:
    """Every tested metric per seed (one box per algorithm), with the planned tests' stars."""
    metrics = list(TESTED[block.section])
    if block.section == "learning":
        metrics.append(CONVERGENCE)
    rows = study.block_runs(block)
    algorithms = list(block.algorithms)
    palette = colors(algorithms)
    cols = 3
    nrows = math.ceil(len(metrics) / cols)
    width = max(11.0, 0.9 * len(algorithms) * cols + 2)
    fig, axes = plt.subplots(nrows, cols, figsize=(width, 3.6 * nrows), squeeze=False)
    for ax, metric in zip(axes.ravel(), metrics, strict=False):
        data = [rows.loc[rows["algorithm"] == a, metric].to_numpy(float) for a in algorithms]
        tops = _boxes(ax, data, algorithms, block, palette)
        for i, (a, d) in enumerate(zip(algorithms, data, strict=True), start=1):
            done = np.ones(len(d), bool)
            if metric == CONVERGENCE:  # censored runs: open circles at their episode count
                done = rows.loc[rows["algorithm"] == a, "converged"].to_numpy(bool)
            ax.scatter(np.full(done.sum(), i), d[done], s=10, color="black", zorder=3)
            ax.scatter(
                np.full((~done).sum(), i),
                d[~done],
                s=18,
                facecolor="white",
                edgecolor="black",
                zorder=3,
            )
        marks = _stars_for(study, block, metric)
        empty = [not np.isfinite(d).any() for d in data]
        _annotate_boxes(
            ax, range(1, len(algorithms) + 1), tops, [marks.get(a, "") for a in algorithms], empty
        )
        ax.set_title(_label(metric), fontsize=10)
        ax.tick_params(axis="x", labelrotation=30, labelsize=8)
        ax.grid(axis="y", alpha=0.3)
    for ax in axes.ravel()[len(metrics) :]:
        ax.axis("off")
    fig.suptitle(f"Per-seed metrics: {block.title.lower()}")
    fig.tight_layout(rect=(0, 0.05, 1, 0.96))
    _caption(
        fig,
        f"One dot per run (seed); open: a run that never converged (censored). Stars: two-sided "
        f"Mann-Whitney U against {block.proposed} (episodes to convergence: log-rank, censored "
        "runs kept), Holm-adjusted per metric; "
        "n/a: not computable (see the report).",
    )
    return fig


CENSORED_LABEL = "censored: runs never converged (a lower bound)"


def kpi_comparison(study: Study, block: Block) -> Figure:
    """Fig. 4a: each KPI divided by its largest value across the algorithms, with CIs."""
    metrics = ["flanked_success_rate", "success_rate", "avg_steps", "avg_time_s", "avg_error_px"]
    if block.section == "learning":
        metrics.append(CONVERGENCE)
    else:
        metrics.remove("flanked_success_rate")
    t = study.table
    rows = t[
        (t["section"] == block.section)
        & (t["phantom"] == block.phantom)
        & (t["train_phantom"] == block.train_phantom)
    ].set_index("algorithm")
    algorithms = list(block.algorithms)
    palette = colors(algorithms)
    fig, ax = plt.subplots(figsize=(max(8.0, 1.5 * len(metrics) + 2), 4.8))
    width = 0.8 / len(algorithms)
    x = np.arange(len(metrics))
    censored_any = False
    for i, algorithm in enumerate(algorithms):
        values, lows, highs = [], [], []
        for metric in metrics:
            finite = np.abs(rows[metric].to_numpy(float))
            finite = finite[np.isfinite(finite)]
            scale = float(finite.max()) if len(finite) and finite.max() > 0 else 1.0
            v = rows.loc[algorithm, metric] / scale
            lo, hi = rows.loc[algorithm, f"{metric}_low"], rows.loc[algorithm, f"{metric}_high"]
            values.append(v)
            lows.append(v - lo / scale if np.isfinite(lo) else 0.0)
            highs.append(hi / scale - v if np.isfinite(hi) else 0.0)
        at = x + (i - (len(algorithms) - 1) / 2) * width
        # a run that never converged counts at its episode count (censored): the mean is then
        # only a lower bound, drawn hollow with a marker instead of as a measured bar
        censored = (
            CONVERGENCE in metrics
            and rows.loc[algorithm, "converged_runs"] < rows.loc[algorithm, "runs"]
        )
        filled = list(values)
        if censored:
            censored_any = True
            k = metrics.index(CONVERGENCE)
            filled[k] = math.nan
            lows[k] = highs[k] = 0.0
            bound = values[k]
            if rows.loc[algorithm, "converged_runs"] > 0:  # some converged: a hollow bar
                ax.bar(
                    at[k], bound, width, fill=False, hatch="//", edgecolor=palette[algorithm], lw=1
                )
            ax.plot(at[k], bound, "^", ms=7, mfc="none", mec=palette[algorithm], mew=1.5, zorder=3)
        ax.bar(
            at,
            np.nan_to_num(filled),
            width,
            yerr=[np.nan_to_num(lows), np.nan_to_num(highs)],
            label=algorithm,
            color=palette[algorithm],
            edgecolor="black" if algorithm == block.proposed else "none",
            capsize=2,
            error_kw={"elinewidth": 0.8},
        )
    if censored_any:
        ax.plot([], [], "^", ms=7, mfc="none", mec="0.3", mew=1.5, ls="none", label=CENSORED_LABEL)
    ax.set_xticks(x, [_label(m).replace(" (", "\n(", 1) for m in metrics], fontsize=8)
    ax.set_ylabel("value / largest value across algorithms")
    rows_of_legend = math.ceil((len(algorithms) + censored_any) / 6)
    ax.set_ylim(0, 1.15 + 0.1 * rows_of_legend)  # room for the legend above the bars
    ax.legend(ncols=min(len(algorithms) + censored_any, 6), fontsize=8, loc="upper center")
    ax.set_title(f"Normalised KPIs: {block.title.lower()}")
    ax.grid(axis="y", alpha=0.3)
    fig.subplots_adjust(bottom=0.2)
    _caption(
        fig,
        f"Bars: the {study.config.aggregate} across seeds, divided by the largest across "
        "algorithms; whiskers: 95% stratified bootstrap CI; ↑ higher is better, ↓ lower is "
        "better. A missing bar: not computable (e.g. no success). Hollow triangle: runs that "
        "never converged count at their episode count (censored), so the value is a lower bound "
        "(hatched when some runs converged, the marker alone when none did).",
    )
    return fig


def _per_episode(study: Study, block: Block, algorithm: str, values) -> np.ndarray:
    """(seeds, episodes) of ``values(run)`` per run, truncated to the shortest run."""
    series = [np.asarray(values(r), float) for r in study.runs_of(block, algorithm)]
    if not series:
        return np.zeros((0, 0))
    n = min(len(v) for v in series)
    return np.stack([v[:n] for v in series])


def _curves(study: Study, block: Block, values, ylabel: str, title: str, caption: str):
    algorithms = list(block.algorithms)
    palette = colors(algorithms)
    fig, ax = plt.subplots(figsize=(9.0, 4.8))
    for algorithm in algorithms:
        data = _per_episode(study, block, algorithm, values)
        if data.size == 0:
            continue
        episodes = np.arange(1, data.shape[1] + 1)
        mean = data.mean(axis=0)
        lo, hi = st.band(data, seed=study.config.bootstrap_seed)
        line = 2.2 if algorithm == block.proposed else 1.3
        ax.plot(
            episodes, mean, color=palette[algorithm], lw=line, label=f"{algorithm} (n={len(data)})"
        )
        if np.isfinite(lo).any():
            ax.fill_between(episodes, lo, hi, color=palette[algorithm], alpha=0.18, lw=0)
    ax.set_xlabel("episode")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # episodes are whole
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.subplots_adjust(bottom=0.2)
    _caption(fig, caption)
    return fig, ax


def reward_curves(study: Study, block: Block) -> Figure:
    """Fig. 4b: episode return, rolling mean over RETURN_SMOOTHING episodes, across seeds."""

    def smoothed(run) -> np.ndarray:
        r = run.episodes.sort_values("episode")["episode_return"]
        return r.rolling(RETURN_SMOOTHING, min_periods=1).mean().to_numpy()

    fig, _ = _curves(
        study,
        block,
        smoothed,
        "episode return",
        f"Reward per episode: {block.title.lower()}",
        f"Line: mean across seeds of the return's rolling mean over {RETURN_SMOOTHING} "
        "episodes; band: 95% bootstrap CI of that mean across seeds.",
    )
    return fig


def learning_curves(study: Study, block: Block) -> Figure:
    """The success rate over the last ``window`` episodes, across seeds."""
    m = study.config.metrics

    def rate(run) -> np.ndarray:
        return trailing_success(run.episodes.sort_values("episode")["success"], m.window)

    fig, ax = _curves(
        study,
        block,
        rate,
        f"success rate, last {m.window} episodes",
        f"Learning curves: {block.title.lower()}",
        f"Line: mean across seeds of the success rate over the last {m.window} episodes; band: "
        f"95% bootstrap CI across seeds; dashed: the convergence threshold {m.threshold:g}.",
    )
    ax.axhline(m.threshold, color="0.4", ls="--", lw=1)
    ax.set_ylim(-0.02, 1.05)
    return fig


def convergence_curves(study: Study, block: Block) -> Figure:
    """Kaplan-Meier: the fraction of runs converged by each episode (censored runs marked)."""
    algorithms = list(block.algorithms)
    palette = colors(algorithms)
    m = study.config.metrics
    fig, ax = plt.subplots(figsize=(9.0, 4.8))
    horizon = float(study.block_runs(block)["episodes"].max())
    for algorithm in algorithms:
        km = study.survival[(block.section, block.phantom, block.train_phantom, algorithm)]
        x = np.concatenate([[0.0], km.episodes, [horizon]])
        y = 1.0 - np.concatenate([[1.0], km.not_converged, [km.not_converged[-1]]])
        line = 2.2 if algorithm == block.proposed else 1.3
        ax.step(
            x,
            y,
            where="post",
            color=palette[algorithm],
            lw=line,
            label=f"{algorithm} (n={km.runs})",
        )
        if len(km.censored_at):  # ticks at the censoring times (the right edge shows them)
            level = np.interp(km.censored_at, x, y)
            ax.plot(km.censored_at, level, "|", color=palette[algorithm], ms=12, mew=1.5)
    ax.set_xlabel("episodes to convergence")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("fraction of runs converged")
    ax.set_ylim(-0.02, 1.05)
    ax.set_xlim(0, horizon * 1.03)
    ax.set_title(f"Convergence (Kaplan-Meier): {block.title.lower()}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.subplots_adjust(bottom=0.2)
    _caption(
        fig,
        f"Converged: from this episode on, the success rate over {m.window} episodes stays "
        f">= {m.threshold:g} (rule '{m.rule}'). Ticks: runs that never converged (censored at "
        "their episode count). Log-rank tests in the report.",
    )
    return fig


def eval_bars(study: Study, blocks: list[Block]) -> Figure:
    """Evaluation success rate per phantom and algorithm, with CIs."""
    t = study.table
    algorithms = sorted(
        {a for b in blocks for a in b.algorithms},
        key=list(dict.fromkeys(a for b in blocks for a in b.algorithms)).index,
    )
    palette = colors(algorithms)
    fig, ax = plt.subplots(figsize=(max(7.0, 1.6 * len(blocks) + 3), 4.6))
    width = 0.8 / max(1, len(algorithms))
    for j, block in enumerate(blocks):
        rows = t[
            (t["section"] == block.section)
            & (t["phantom"] == block.phantom)
            & (t["train_phantom"] == block.train_phantom)
        ].set_index("algorithm")
        for i, algorithm in enumerate(algorithms):
            if algorithm not in rows.index:
                continue
            v = rows.loc[algorithm, "success_rate"]
            lo, hi = (
                rows.loc[algorithm, "success_rate_low"],
                rows.loc[algorithm, "success_rate_high"],
            )
            err = [[v - lo if np.isfinite(lo) else 0], [hi - v if np.isfinite(hi) else 0]]
            ax.bar(
                j + (i - (len(algorithms) - 1) / 2) * width,
                v,
                width,
                yerr=err,
                color=palette[algorithm],
                capsize=2,
                label=algorithm if j == 0 or algorithm not in blocks[0].algorithms else None,
            )
    names = [
        b.phantom + (f"\n(trained on {b.train_phantom})" if b.train_phantom else "") for b in blocks
    ]
    ax.set_xticks(range(len(blocks)), names)
    ax.set_ylabel("success rate")
    ax.set_ylim(0, 1.1)
    ax.set_title("Evaluation: the final policy alone, per phantom")
    ax.legend(fontsize=8, ncols=min(6, len(algorithms)), loc="upper center")
    ax.set_ylim(0, 1.25)
    ax.grid(axis="y", alpha=0.3)
    fig.subplots_adjust(bottom=0.2)
    _caption(
        fig,
        f"Bars: the {study.config.aggregate} success rate across seeds; whiskers: 95% bootstrap "
        "CI (none for one run). Per-phantom tables and tests in the report.",
    )
    return fig
