"""A study: runs grouped by what they are, aggregated across seeds and tested.

Runs are grouped by the ``algorithm`` and ``phantom`` of their ``run`` record (a ``cathlog
record`` run groups under its policy). Learning runs (kind train, record, demo, replay) make
the paper's Table I, one block per phantom; evaluation runs (kind eval: a final policy
without the expert) make one block per (phantom, phantom trained on). Within a block every
metric is aggregated across the seeds of each algorithm and the algorithms are compared (see
:mod:`cathlog.analysis.stats`); what cannot be computed (one run, one algorithm, no success)
is a row with a note, never an error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from cathlog.analysis import stats as st
from cathlog.analysis.metrics import METRICS, MetricsConfig, metrics_table
from cathlog.analysis.runs import Run
from cathlog.errors import ConfigError

# display order: the paper's five (and the pretrained variant), then anything else by name
ALGORITHM_ORDER = (
    "td3",
    "sac",
    "sac-gail",
    "sac-eil",
    "sac-eil-gail",
    "sac-eil-gail-pre",
    "sac-hil",
)
PROPOSED = "sac-eil-gail"
SECTION_LEARNING = "learning"
SECTION_EVAL = "eval"
SECTION_ORDER = {SECTION_LEARNING: 0, SECTION_EVAL: 1}  # blocks: training first
# metrics tested per section (convergence is tested with the log-rank test instead)
TESTED = {
    SECTION_LEARNING: (
        "success_rate",
        "flanked_success_rate",
        "avg_steps",
        "avg_time_s",
        "avg_error_px",
        "mean_return",
    ),
    SECTION_EVAL: ("success_rate", "avg_steps", "avg_time_s", "avg_error_px"),
}
CONVERGENCE = "episodes_to_convergence"


def algorithm_order(names) -> list[str]:
    known = [a for a in ALGORITHM_ORDER if a in set(names)]
    return known + sorted(set(names) - set(known))


@dataclass(frozen=True)
class StudyConfig:
    """What is aggregated and compared (the metrics' own definitions in ``metrics``)."""

    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    # the algorithm the planned comparisons test against each other; "auto": sac-eil-gail
    # when a block has runs of it, else the block's first algorithm in display order
    proposed: str = "auto"
    aggregate: str = "mean"  # "mean" (Table I's Avg.) or "iqm" (interquartile mean)
    resamples: int = 2000  # bootstrap resamples per CI
    bootstrap_seed: int = 0  # the bootstrap's generator: the same files give the same CIs

    def __post_init__(self) -> None:
        if self.aggregate not in st.AGGREGATES:
            raise ConfigError(
                f"--aggregate must be one of {', '.join(st.AGGREGATES)}, got {self.aggregate!r}"
            )
        if self.resamples < 100:
            raise ConfigError(f"--bootstrap must be >= 100 resamples, got {self.resamples}")


@dataclass(frozen=True)
class Block:
    """The runs compared with each other: one section and phantom (and training phantom)."""

    section: str
    phantom: str
    train_phantom: str  # eval: the phantom the policies were trained on ("" when the same)
    algorithms: tuple[str, ...]
    proposed: str
    proposed_note: str
    kinds: tuple[str, ...] = ("train",)  # the run kinds in the block

    @property
    def title(self) -> str:
        if self.section == SECTION_EVAL:
            trained = f", trained on {self.train_phantom}" if self.train_phantom else ""
            return f"Evaluation in {self.phantom}{trained}"
        if set(self.kinds) == {"train"}:
            return f"Training in {self.phantom}"
        return f"Runs in {self.phantom} ({', '.join(self.kinds)})"

    @property
    def slug(self) -> str:
        """A file and entity name: ``train-renal``, ``eval-arch-from-renal``."""
        name = f"{'eval' if self.section == SECTION_EVAL else 'train'}-{self.phantom}"
        if self.train_phantom:
            name += f"-from-{self.train_phantom}"
        return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)

    def select(self, per_run: pd.DataFrame) -> pd.DataFrame:
        rows = per_run[(per_run["section"] == self.section) & (per_run["phantom"] == self.phantom)]
        return rows[rows["train_block"] == self.train_phantom]


@dataclass
class Study:
    """Everything a report shows, computed from the runs."""

    runs: list[Run]
    config: StudyConfig
    per_run: pd.DataFrame  # one row per run (metrics.run_metrics + section)
    blocks: list[Block]
    table: pd.DataFrame  # one row per (block, algorithm): aggregates with CIs and counts
    tests: pd.DataFrame  # one row per test (pvalues.csv)
    survival: dict[tuple[str, str, str, str], st.Survival]  # (section, phantom, train, algo)
    notes: list[str]

    def block_runs(self, block: Block) -> pd.DataFrame:
        return block.select(self.per_run)

    def runs_of(self, block: Block, algorithm: str) -> list[Run]:
        labels = set(self.block_runs(block).query("algorithm == @algorithm")["run"])
        return [r for r in self.runs if r.label in labels]


def _error_notes(block: Block, algorithm: str, rows: pd.DataFrame, config: StudyConfig):
    """Why some runs have no Avg. error: nothing measured, or no counted episode."""
    source, which = config.metrics.error_source, config.metrics.error_episodes
    unmeasured = rows["crossings"] == 0 if source == "crossing" else rows["corrections"] == 0
    uncounted = (rows["error_episodes"] == 0) & ~unmeasured
    out = []
    if unmeasured.any():
        how = (
            "no junction crossing was measured (recorded without MeasureCrossings: re-record, "
            "or pass --error-source correction for EIL runs)"
            if source == "crossing"
            else "no expert correction ran"
        )
        out.append(
            f"{block.title}, {algorithm}: in {int(unmeasured.sum())} of {len(rows)} runs {how}"
        )
    if uncounted.any():
        out.append(
            f"{block.title}, {algorithm}: {int(uncounted.sum())} of {len(rows)} runs have no "
            f"{'successful ' if which == 'success' else ''}episode with a measured error, so "
            "their Avg. error is n/a"
        )
    return [f"{n}." for n in out]


def _train_block(row: pd.Series) -> str:
    if row["section"] != SECTION_EVAL:
        return ""
    return "" if row["train_phantom"] in ("", row["phantom"]) else row["train_phantom"]


def _proposed(config: StudyConfig, algorithms: list[str]) -> tuple[str, str]:
    if config.proposed != "auto":
        if config.proposed in algorithms:
            return config.proposed, ""
        return config.proposed, f"no runs of the proposed algorithm {config.proposed!r} here"
    if PROPOSED in algorithms:
        return PROPOSED, ""
    first = algorithms[0]
    if len(algorithms) == 1:
        return first, ""
    return first, (
        f"no {PROPOSED} runs here, so {first} (the first in display order) is compared with "
        "the others; pass --proposed NAME to choose"
    )


def _aggregates(rows: pd.DataFrame, config: StudyConfig) -> dict[str, object]:
    out: dict[str, object] = {"runs": len(rows), "seeds": ", ".join(map(str, rows["seed"]))}
    for metric in METRICS:
        agg = st.aggregate(
            [rows[metric].to_numpy(float)],
            config.aggregate,
            resamples=config.resamples,
            seed=config.bootstrap_seed,
        )
        out[metric], out[f"{metric}_low"], out[f"{metric}_high"] = agg.value, agg.low, agg.high
        out[f"{metric}_n"] = agg.n
    for count in ("episodes", "successes", "flanked_successes", "crossings"):
        out[count] = int(rows[count].sum())
    out["episodes_per_run"] = "/".join(str(e) for e in sorted(set(rows["episodes"])))
    out["converged_runs"] = int(rows["converged"].sum())
    km = st.kaplan_meier(rows[CONVERGENCE].to_numpy(float), rows["converged"].to_numpy(bool))
    below = np.flatnonzero(km.not_converged <= 0.5)
    out["convergence_median_km"] = float(km.episodes[below[0]]) if len(below) else math.nan
    return out


def _test_rows(block: Block, rows: pd.DataFrame) -> list[dict[str, object]]:
    out: list[dict[str, object]] = []
    base = {
        "section": block.section,
        "phantom": block.phantom,
        "train_phantom": block.train_phantom,
    }
    for metric in TESTED[block.section]:
        samples = {
            a: rows.loc[rows["algorithm"] == a, metric].to_numpy(float) for a in block.algorithms
        }
        omni = st.kruskal(samples)
        out.append(
            {
                **base,
                "metric": metric,
                "test": "kruskal-wallis",
                "proposed": "",
                "other": "(all)",
                "n1": math.nan,  # n1, n2: runs of the two groups a comparison compares
                "n2": math.nan,
                "groups": omni.groups,
                "runs": int(sum(np.isfinite(v).sum() for v in samples.values())),
                "statistic": omni.statistic,
                "p": omni.p,
                "p_holm": math.nan,
                "stars": st.stars(omni.p),
                "method": "chi-squared" if math.isfinite(omni.p) else "",
                "note": omni.note,
            }
        )
        higher = METRICS[metric][2] > 0
        for c in st.planned_mannwhitney(samples, block.proposed, higher):
            out.append(_comparison_row(base, metric, "mann-whitney-u", block, c))
    if block.section == SECTION_LEARNING:
        times = {
            a: (
                rows.loc[rows["algorithm"] == a, CONVERGENCE].to_numpy(float),
                rows.loc[rows["algorithm"] == a, "converged"].to_numpy(bool),
            )
            for a in block.algorithms
        }
        for c in st.planned_logrank(times, block.proposed):
            out.append(_comparison_row(base, CONVERGENCE, "log-rank", block, c))
    return out


def _comparison_row(base, metric, test, block: Block, c: st.Comparison) -> dict[str, object]:
    note = c.note or block.proposed_note
    return {
        **base,
        "metric": metric,
        "test": test,
        "proposed": block.proposed,
        "other": c.other,
        "n1": c.n1,
        "n2": c.n2,
        "groups": 2,
        "runs": c.n1 + c.n2,
        "statistic": c.statistic,
        "p": c.p,
        "p_holm": c.p_holm,
        "stars": c.stars,
        "prob_improvement": c.prob_improvement,
        "cliffs_delta": c.cliffs_delta,
        "p_min": c.p_min,
        "method": c.method,
        "p_holm_min": c.p_min * max(1, len(block.algorithms) - 1)
        if math.isfinite(c.p_min)
        else math.nan,
        "note": note,
    }


TEST_COLUMNS = (
    "section",
    "phantom",
    "train_phantom",
    "metric",
    "test",
    "proposed",
    "other",
    "n1",
    "n2",
    "groups",
    "runs",
    "statistic",
    "p",
    "p_holm",
    "stars",
    "prob_improvement",
    "cliffs_delta",
    "p_min",
    "p_holm_min",
    "method",
    "note",
)


def analyse(runs: list[Run], config: StudyConfig | None = None) -> Study:
    """Metrics per run, aggregates per (block, algorithm), tests per block."""
    config = config or StudyConfig()
    per_run = metrics_table(runs, config.metrics)
    per_run["section"] = np.where(per_run["kind"] == "eval", SECTION_EVAL, SECTION_LEARNING)
    per_run["train_block"] = per_run.apply(_train_block, axis=1)
    notes: list[str] = []
    blocks: list[Block] = []
    table_rows: list[dict[str, object]] = []
    test_rows: list[dict[str, object]] = []
    survival: dict[tuple[str, str, str, str], st.Survival] = {}
    keys = per_run[["section", "phantom", "train_block"]].drop_duplicates()
    # the training blocks (Table I) first, then the evaluations; phantoms by name
    keys = keys.sort_values(
        ["section", "phantom", "train_block"],
        key=lambda c: c.map(SECTION_ORDER.get) if c.name == "section" else c.astype(str),
    )
    for section, phantom, train in keys.itertuples(index=False):
        rows = per_run[
            (per_run["section"] == section)
            & (per_run["phantom"] == phantom)
            & (per_run["train_block"] == train)
        ]
        algorithms = algorithm_order(rows["algorithm"])
        proposed, note = _proposed(config, algorithms)
        kinds = tuple(sorted(set(rows["kind"])))
        block = Block(section, phantom, train, tuple(algorithms), proposed, note, kinds)
        blocks.append(block)
        if note:
            notes.append(f"{block.title}: {note}.")
        for algorithm in algorithms:
            mine = rows[rows["algorithm"] == algorithm]
            table_rows.append(
                {
                    "section": section,
                    "phantom": phantom,
                    "train_phantom": train,
                    "algorithm": algorithm,
                    **_aggregates(mine, config),
                }
            )
            survival[(section, phantom, train, algorithm)] = st.kaplan_meier(
                mine[CONVERGENCE].to_numpy(float), mine["converged"].to_numpy(bool)
            )
            notes += _error_notes(block, algorithm, mine, config)
        test_rows += _test_rows(block, rows)
    tests = pd.DataFrame(test_rows, columns=list(TEST_COLUMNS))
    return Study(runs, config, per_run, blocks, pd.DataFrame(table_rows), tests, survival, notes)
