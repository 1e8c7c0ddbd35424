"""Statistics across seeds: known answers for tests, effect sizes, CIs and survival."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from cathlog.analysis import stats as st


def test_stars_at_the_papers_thresholds():
    assert [st.stars(p) for p in (0.0005, 0.005, 0.03, 0.2, math.nan)] == [
        "***",
        "**",
        "*",
        "ns",
        "",
    ]


@pytest.mark.parametrize(("n1", "n2"), [(3, 3), (5, 5), (10, 10), (4, 6)])
def test_the_smallest_p_is_what_an_exact_test_of_separated_runs_gives(n1, n2):
    x, y = np.arange(n1) + 100.0, np.arange(n2)
    exact = stats.mannwhitneyu(x, y, alternative="two-sided", method="exact").pvalue
    assert st.min_p_value(n1, n2) == pytest.approx(exact)


def test_tied_runs_get_an_exact_permutation_p_never_below_the_bound():
    x, y = np.array([0.5, 0.5, 0.6]), np.array([0.4, 0.5, 0.3])
    p, method = st.mannwhitney_p(x, y)
    # 20 splits of the midranks; 6 are as extreme as the observed rank sum, two-sided
    assert (p, method) == (pytest.approx(0.3), "permutation")
    assert st.mannwhitney_p(np.arange(3.0), np.arange(3.0) + 10)[1] == "exact"
    rng = np.random.default_rng(0)
    big = np.round(rng.random(12), 1), np.round(rng.random(12), 1)
    assert st.mannwhitney_p(*big)[1] == "asymptotic"  # C(24, 12) splits: too many


def test_planned_comparisons_are_holm_adjusted_with_effect_sizes():
    samples = {
        "best": np.array([1.0, 2.0, 3.0, 4.0, 5.0]),
        "worse": np.array([11.0, 12.0, 13.0, 14.0, 15.0]),
        "same": np.array([1.5, 2.5, 3.5, 4.5, 0.5]),
    }
    by = {c.other: c for c in st.planned_mannwhitney(samples, "best", higher_is_better=False)}
    worse, same = by["worse"], by["same"]
    assert worse.p == pytest.approx(st.min_p_value(5, 5))
    # Holm: the smallest raw p times 2, the other at least that
    assert worse.p_holm == pytest.approx(2 * worse.p)
    assert same.p_holm >= worse.p_holm and same.stars == "ns"
    assert worse.stars == "*"
    # lower is better: every run of "best" beats every run of "worse"
    assert worse.prob_improvement == 1.0 and worse.cliffs_delta == -1.0
    # same: 15 of 25 pairs with best larger, 10 smaller (better, as lower is better)
    assert same.cliffs_delta == pytest.approx((15 - 10) / 25)
    assert same.prob_improvement == pytest.approx(10 / 25)


def test_untestable_comparisons_are_marked_not_raised():
    one = st.planned_mannwhitney({"a": np.array([1.0]), "b": np.array([2.0])}, "a", True)
    assert math.isnan(one[0].p) and "one run" in one[0].note
    flat = st.planned_mannwhitney({"a": np.ones(3), "b": np.ones(3)}, "a", True)
    assert math.isnan(flat[0].p) and "same value" in flat[0].note
    missing = st.planned_mannwhitney({"a": np.ones(3), "b": np.full(3, np.nan)}, "a", True)
    assert "no runs of b" in missing[0].note
    assert math.isnan(st.kruskal({"a": np.ones(3)}).p)
    assert st.kruskal({"a": np.ones(3), "b": np.ones(2)}).note == "every run has the same value"


def test_stratified_bootstrap_keeps_each_stratum_whole():
    """Strata [0, 0, 0] and [1, 1, 1]: every stratified resample keeps three of each, so the
    mean is always 0.5; resampling the six runs together would spread it."""
    agg = st.aggregate([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]], "mean")
    assert (agg.value, agg.low, agg.high, agg.n) == (0.5, 0.5, 0.5, 6)
    pooled = st.aggregate([[0.0, 0.0, 0.0, 1.0, 1.0, 1.0]], "mean")
    assert pooled.low < 0.4 and pooled.high > 0.6


def test_aggregate_ci_and_iqm():
    x = [0.1, 0.4, 0.5, 0.6, 0.9, 5.0]
    agg = st.aggregate([x], "mean", seed=1)
    assert agg.low < agg.value < agg.high
    assert st.aggregate([x], "mean", seed=1) == agg  # seeded: the same CI each time
    assert st.aggregate([x], "iqm").value == pytest.approx(np.mean([0.4, 0.5, 0.6, 0.9]))
    single = st.aggregate([[3.0]], "mean")
    assert single.value == 3.0 and math.isnan(single.low)


def test_kaplan_meier_with_censored_runs():
    km = st.kaplan_meier(np.array([10.0, 20.0, 300.0, 300.0]), np.array([1, 1, 0, 0], bool))
    # two of four converged, the others censored at 300: the curve ends at 0.5
    assert km.episodes[:2].tolist() == [10.0, 20.0]
    assert km.not_converged[:2].tolist() == [0.75, 0.5]
    assert km.censored_at.tolist() == [300.0, 300.0]
    none = st.kaplan_meier(np.array([50.0, 50.0]), np.zeros(2, bool))
    assert none.not_converged.tolist() == [1.0]


def test_log_rank_tells_fast_from_never():
    fast = (np.array([10.0, 12.0, 15.0, 20.0, 22.0, 25.0]), np.ones(6, bool))
    never = (np.full(6, 300.0), np.zeros(6, bool))
    (c,) = st.planned_logrank({"fast": fast, "never": never}, "fast")
    assert c.p < 0.01 and c.stars in ("**", "***")
    (same,) = st.planned_logrank({"fast": fast, "copy": fast}, "fast")
    assert same.p == pytest.approx(1.0)
    (nothing,) = st.planned_logrank({"a": never, "b": never}, "a")
    assert math.isnan(nothing.p) and "converged" in nothing.note
