"""Statistics across seeds: aggregates with bootstrap CIs, rank tests, effect sizes, survival.

The unit of analysis is the seed (one run): episodes within a run are not independent, so
every test compares per-run values. Choices:

* **Aggregates**: the mean (Table I's "Avg.") or the interquartile mean (IQM, rliable's
  recommendation for few runs; ``scipy.stats.trim_mean(x, 0.25)``), each with a 95 %
  percentile bootstrap CI from ``scipy.stats.bootstrap``. Bootstrapping is *stratified* as in
  rliable: when an algorithm is aggregated over several phantoms (tasks), each phantom's runs
  are resampled on their own (scipy resamples each sample of a multi-sample statistic
  independently). One run has no CI.
* **Tests**: Kruskal-Wallis across all algorithms (``scipy.stats.kruskal``), then planned
  two-sided Mann-Whitney U tests of the proposed algorithm against each other, Holm-corrected
  within each metric's family (``statsmodels.stats.multitest.multipletests``). The p-value is
  exact wherever that is cheap, since seeds are few: without ties ``mannwhitneyu(...,
  method="exact")`` (up to 50 runs a side); with ties (success rates often tie) an exact
  permutation test of the pooled midranks (``scipy.stats.permutation_test``, every split
  enumerated) while there are at most :data:`EXACT_SPLITS` splits (8 vs 8); beyond, the
  tie-corrected normal approximation. ``Comparison.method`` says which.
* **Effect sizes** from the same U: the probability of improvement P(proposed better) (ties
  count half; "better" follows the metric's direction), and Cliff's delta
  P(X > Y) - P(X < Y) of proposed X against other Y (positive: proposed larger).
* **The smallest p-value the seeds allow**: an exact two-sided Mann-Whitney test of n1 vs n2
  runs cannot go below 2 / C(n1 + n2, n1) (0.1 for 3 vs 3, 0.0079 for 5 vs 5, 1.1e-5 for
  10 vs 10); after Holm over m comparisons, m times that. Reported beside every test.
* **Convergence** as survival: Kaplan-Meier estimates of the fraction not yet converged per
  episode (``scipy.stats.ecdf`` on ``scipy.stats.CensoredData``: runs that never converged are
  right-censored at their episode count) and two-sample log-rank tests of the proposed
  algorithm against each other (``scipy.stats.logrank``), Holm-corrected. scipy rather than
  lifelines: it is already a dependency, well kept, and has both; lifelines would add a
  package (and its own dependencies) for its k-sample log-rank alone, which the planned
  comparisons do not need.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

# the paper's thresholds: *p < 0.05, **p < 0.01, ***p < 0.001
STAR_LEVELS: tuple[tuple[float, str], ...] = ((0.001, "***"), (0.01, "**"), (0.05, "*"))
AGGREGATES = ("mean", "iqm")
EXACT_SPLITS = 20_000  # tie-aware exact permutation p up to this many splits (8 vs 8: 12,870)


def stars(p: float) -> str:
    """ "***", "**", "*" or "ns" at the paper's thresholds; "" when untested (NaN)."""
    if not math.isfinite(p):
        return ""
    return next((mark for level, mark in STAR_LEVELS if p < level), "ns")


def iqm(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """The interquartile mean: the mean of the middle 50 % (``trim_mean(x, 0.25)``)."""
    return stats.trim_mean(x, 0.25, axis=axis)


def _statistic(name: str):
    if name not in AGGREGATES:
        raise ValueError(f"aggregate must be one of {AGGREGATES}, got {name!r}")
    return np.mean if name == "mean" else iqm


@dataclass(frozen=True)
class Aggregate:
    """An aggregate of per-run values with its 95 % bootstrap CI (NaN when not computable)."""

    value: float
    low: float
    high: float
    n: int  # runs


def aggregate(
    strata: Sequence[Sequence[float]],
    how: str = "mean",
    *,
    resamples: int = 2000,
    seed: int = 0,
    confidence: float = 0.95,
) -> Aggregate:
    """The ``how`` ("mean" or "iqm") of the runs of every stratum pooled, with a stratified
    percentile bootstrap CI (each stratum resampled on its own). NaN runs are dropped."""
    samples = [np.asarray(x, float) for x in strata]
    samples = [x[np.isfinite(x)] for x in samples]
    samples = [x for x in samples if len(x)]
    n = sum(len(x) for x in samples)
    if n == 0:
        return Aggregate(math.nan, math.nan, math.nan, 0)
    fn = _statistic(how)
    value = float(fn(np.concatenate(samples)))
    if n < 2 or all(len(x) < 2 for x in samples) or np.ptp(np.concatenate(samples)) == 0:
        return Aggregate(value, math.nan if n < 2 else value, math.nan if n < 2 else value, n)

    def statistic(*xs: np.ndarray, axis: int = -1) -> np.ndarray:
        return fn(np.concatenate(xs, axis=axis), axis=axis)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # degenerate resamples of tiny strata
        ci = stats.bootstrap(
            tuple(samples),
            statistic,
            n_resamples=resamples,
            confidence_level=confidence,
            method="percentile",
            vectorized=True,
            rng=np.random.default_rng(seed),
        ).confidence_interval
    return Aggregate(value, float(ci.low), float(ci.high), n)


def band(values: np.ndarray, *, resamples: int = 1000, seed: int = 0) -> np.ndarray:
    """(2, T) percentile-bootstrap 95 % CI of the mean over seeds (axis 0) at each of T points
    (NaN where fewer than 2 seeds)."""
    values = np.asarray(values, float)
    out = np.full((2, values.shape[1]), np.nan)
    if values.shape[0] < 2:
        return out
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ci = stats.bootstrap(
            (values,),
            np.mean,
            axis=0,
            n_resamples=resamples,
            method="percentile",
            vectorized=True,
            rng=np.random.default_rng(seed),
        ).confidence_interval
    out[0], out[1] = ci.low, ci.high
    flat = np.ptp(values, axis=0) == 0  # all seeds agree: the band is the value
    out[:, flat] = values[0, flat]
    return out


def min_p_value(n1: int, n2: int) -> float:
    """The smallest two-sided p an exact Mann-Whitney U test of n1 vs n2 runs can give."""
    if n1 < 1 or n2 < 1:
        return math.nan
    return min(1.0, 2.0 / math.comb(n1 + n2, n1))


@dataclass(frozen=True)
class Comparison:
    """One planned comparison of the proposed algorithm with another, on one metric."""

    other: str
    n1: int  # runs of the proposed algorithm
    n2: int  # runs of the other
    statistic: float  # U of the proposed sample (or the log-rank Z)
    p: float  # raw two-sided p (NaN: untestable)
    p_holm: float  # Holm-adjusted within the metric's family
    prob_improvement: float  # P(proposed better), ties half
    cliffs_delta: float  # P(X > Y) - P(X < Y), X proposed
    p_min: float  # the smallest raw p these run counts allow
    note: str = ""  # why a test could not be computed
    method: str = ""  # how p was computed: exact, permutation, asymptotic, log-rank

    @property
    def stars(self) -> str:
        return stars(self.p_holm)


@dataclass(frozen=True)
class Omnibus:
    """Kruskal-Wallis H across every algorithm with at least one run."""

    groups: int
    statistic: float
    p: float
    note: str = ""


def kruskal(samples: dict[str, np.ndarray]) -> Omnibus:
    groups = {k: v[np.isfinite(v)] for k, v in samples.items()}
    groups = {k: v for k, v in groups.items() if len(v)}
    if len(groups) < 2:
        return Omnibus(len(groups), math.nan, math.nan, "fewer than two algorithms with runs")
    pooled = np.concatenate(list(groups.values()))
    if np.ptp(pooled) == 0:
        return Omnibus(len(groups), math.nan, math.nan, "every run has the same value")
    if len(pooled) <= len(groups):
        return Omnibus(len(groups), math.nan, math.nan, "one run per algorithm: no spread")
    res = stats.kruskal(*groups.values())
    return Omnibus(len(groups), float(res.statistic), float(res.pvalue))


def _holm(ps: list[float]) -> list[float]:
    from statsmodels.stats.multitest import multipletests

    finite = [i for i, p in enumerate(ps) if math.isfinite(p)]
    out = [math.nan] * len(ps)
    if finite:
        adjusted = multipletests([ps[i] for i in finite], method="holm")[1]
        for i, p in zip(finite, adjusted, strict=True):
            out[i] = float(p)
    return out


def planned_mannwhitney(
    samples: dict[str, np.ndarray], proposed: str, higher_is_better: bool
) -> list[Comparison]:
    """Two-sided Mann-Whitney U of ``proposed`` against each other algorithm, Holm-adjusted."""
    x = samples.get(proposed, np.zeros(0))
    x = x[np.isfinite(x)]
    raw: list[tuple[str, int, int, float, float, float, float, str, str]] = []
    for other, y in samples.items():
        if other == proposed:
            continue
        y = y[np.isfinite(y)]
        n1, n2 = len(x), len(y)
        if n1 == 0 or n2 == 0:
            note = f"no runs of {proposed if n1 == 0 else other} with a value"
            raw.append((other, n1, n2, math.nan, math.nan, math.nan, math.nan, note, ""))
            continue
        greater = float((x[:, None] > y[None, :]).sum())
        ties = float((x[:, None] == y[None, :]).sum())
        u = greater + 0.5 * ties
        less = n1 * n2 - greater - ties
        delta = (greater - less) / (n1 * n2)
        better = (greater if higher_is_better else less) + 0.5 * ties
        method = ""
        if np.ptp(np.concatenate([x, y])) == 0:
            p, note = math.nan, "every run has the same value"
        elif n1 + n2 < 3:
            p, note = math.nan, "one run each: no test"
        else:
            (p, method), note = mannwhitney_p(x, y), ""
        raw.append((other, n1, n2, u, p, better / (n1 * n2), delta, note, method))
    adjusted = _holm([r[4] for r in raw])
    return [
        Comparison(o, n1, n2, u, p, ph, pi, d, min_p_value(n1, n2), note, method)
        for (o, n1, n2, u, p, pi, d, note, method), ph in zip(raw, adjusted, strict=True)
    ]


def mannwhitney_p(x: np.ndarray, y: np.ndarray) -> tuple[float, str]:
    """(two-sided p, method) of the Mann-Whitney U test of x against y (see the module)."""
    pooled = np.concatenate([x, y])
    n1, n2 = len(x), len(y)
    ties = len(np.unique(pooled)) < len(pooled)
    if not ties and max(n1, n2) <= 50:
        return float(stats.mannwhitneyu(x, y, method="exact").pvalue), "exact"
    if ties and math.comb(n1 + n2, n1) <= EXACT_SPLITS:
        ranks = stats.rankdata(pooled)  # midranks: the rank-sum carries the ties exactly

        def rank_sum(a: np.ndarray, b: np.ndarray, axis: int = -1) -> np.ndarray:
            return np.sum(a, axis=axis)

        res = stats.permutation_test(
            (ranks[:n1], ranks[n1:]),
            rank_sum,
            permutation_type="independent",
            vectorized=True,
            n_resamples=np.inf,  # every split: exact, and no random draws
            alternative="two-sided",
        )
        return float(res.pvalue), "permutation"
    return float(stats.mannwhitneyu(x, y, method="asymptotic").pvalue), "asymptotic"


@dataclass(frozen=True)
class Survival:
    """The Kaplan-Meier estimate of the fraction of runs not yet converged."""

    episodes: np.ndarray  # (K,) episode counts where the estimate steps
    not_converged: np.ndarray  # (K,) survival function after each
    censored_at: np.ndarray  # episode counts of censored runs
    runs: int


def censored(to_convergence: np.ndarray, converged: np.ndarray) -> stats.CensoredData:
    t = np.asarray(to_convergence, float)
    done = np.asarray(converged, bool)
    return stats.CensoredData(uncensored=t[done], right=t[~done])


def kaplan_meier(to_convergence: np.ndarray, converged: np.ndarray) -> Survival:
    done = np.asarray(converged, bool)
    t = np.asarray(to_convergence, float)
    if not done.any():  # nothing converged: the estimate stays at 1
        return Survival(np.zeros(1), np.ones(1), t, len(t))
    sf = stats.ecdf(censored(t, done)).sf
    return Survival(sf.quantiles, sf.probabilities, t[~done], len(t))


def planned_logrank(
    times: dict[str, tuple[np.ndarray, np.ndarray]], proposed: str
) -> list[Comparison]:
    """Log-rank of ``proposed``'s convergence against each other's, Holm-adjusted.
    ``times[name] = (episodes to convergence, converged)``."""
    raw = []
    x_t, x_c = times.get(proposed, (np.zeros(0), np.zeros(0, bool)))
    for other, (y_t, y_c) in times.items():
        if other == proposed:
            continue
        n1, n2 = len(x_t), len(y_t)
        note, z, p = "", math.nan, math.nan
        if n1 == 0 or n2 == 0:
            note = f"no runs of {proposed if n1 == 0 else other}"
        elif not (np.any(x_c) or np.any(y_c)):
            note = "no run of either converged"
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = stats.logrank(censored(x_t, x_c), censored(y_t, y_c))
            z, p = float(res.statistic), float(res.pvalue)
            if not math.isfinite(p):
                note = "log-rank undefined for these runs"
        raw.append((other, n1, n2, z, p, note))
    adjusted = _holm([r[4] for r in raw])
    return [
        Comparison(o, n1, n2, z, p, ph, math.nan, math.nan, math.nan, note, "log-rank")
        for (o, n1, n2, z, p, note), ph in zip(raw, adjusted, strict=True)
    ]
