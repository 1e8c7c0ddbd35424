"""Per-run metrics: the paper's Table I columns, convergence, and evaluation metrics.

Every number is computed from a :class:`~cathlog.analysis.runs.Run` (its episode summaries),
never from a training process's memory. Choices where the paper is vague are
:class:`MetricsConfig` fields (also ``cathlog report`` flags):

* **Success rate**, two forms. *Plain*: successful episodes / episodes. *Flanked* (the paper's
  Table I note): an episode counts if it reached the target and the ``flank`` (5) episodes
  before it and the ``flank`` after it all did too. The paper does not say how the first and
  last five episodes are treated; ``flank_edges="truncate"`` (default) checks only the
  neighbours that exist (episode 2 needs episodes 0-1 and 3-7), ``"strict"`` never counts an
  episode with fewer than ``flank`` neighbours on a side.
* **Episodes to convergence**: with the rolling success rate over ``window`` (20) episodes,
  rate(e) = mean(success[e : e + window]), ``rule="stays"`` (default) gives the first episode
  e from which every complete window has rate >= ``threshold`` (0.9), ``rule="first"`` the
  first e whose window has. The value is e (episodes before the converged stretch starts). A
  run without one, or shorter than a window, is *censored* at its episode count (kept, with
  ``converged=False``), as survival analysis needs.
* **Avg. Time (s)**: the mean simulated episode duration over ``time_episodes``: "all"
  (default), "success", or "until_convergence" (the episodes before convergence; all when
  censored): the paper's note, "average duration per episode until convergence", reads either
  way.
* **Avg. Error (px)**: per episode, the mean over its bifurcations of e_trans (px) + e_rot
  (px), e_rot in px being |D_target - D| (the paper's e_rot = D_target - D_current; the
  recorded deg follow from it by the paper's E <-> e map, 90 deg over D_max). The run's value
  is the mean over ``error_episodes`` ("success", the paper's "per successful episode", or
  "all"). ``error_source="crossing"`` (default) uses the deviations measured at every junction
  crossing (:mod:`cathlog.control.crossing`: the same measure for every algorithm);
  "correction" the final errors the expert corrections left (EIL runs only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd

from cathlog.analysis.runs import Run
from cathlog.errors import ConfigError
from cathlog.record import schema as s


@dataclass(frozen=True)
class MetricsConfig:
    """How the per-run metrics are defined (see the module docstring)."""

    flank: int = 5  # neighbours each side that must succeed too (the paper's 5); 0: plain
    flank_edges: Literal["truncate", "strict"] = "truncate"  # the first and last `flank`
    window: int = 20  # episodes in the rolling success rate of the convergence rule
    threshold: float = 0.9  # rolling success rate that counts as converged
    rule: Literal["stays", "first"] = "stays"  # "stays" >= threshold from then on, or "first"
    time_episodes: Literal["all", "success", "until_convergence"] = "all"
    error_source: Literal["crossing", "correction"] = "crossing"
    error_episodes: Literal["success", "all"] = "success"

    def __post_init__(self) -> None:
        if self.flank < 0:
            raise ConfigError(f"--flank must be >= 0, got {self.flank}")
        if self.window < 1:
            raise ConfigError(f"--convergence-window must be >= 1, got {self.window}")
        if not 0.0 < self.threshold <= 1.0:
            raise ConfigError(f"--convergence-threshold must be in (0, 1], got {self.threshold}")
        choices = {
            "flank_edges": ("--flank-edges", ("truncate", "strict")),
            "rule": ("--convergence-rule", ("stays", "first")),
            "time_episodes": ("--time-episodes", ("all", "success", "until_convergence")),
            "error_source": ("--error-source", (s.ERROR_CROSSING, s.ERROR_CORRECTION)),
            "error_episodes": ("--error-episodes", ("success", "all")),
        }
        for name, (flag, allowed) in choices.items():
            if getattr(self, name) not in allowed:
                raise ConfigError(
                    f"{flag} must be one of {', '.join(allowed)}, got {getattr(self, name)!r}"
                )


def flanked_success(success: np.ndarray, flank: int, edges: str = "truncate") -> np.ndarray:
    """Which episodes count under the paper's rule: successful, and the ``flank`` episodes on
    each side too (``edges``: "truncate" checks the neighbours that exist, "strict" needs
    ``flank`` on each side)."""
    ok = np.asarray(success, bool)
    n = len(ok)
    out = ok.copy()
    if flank == 0:
        return out
    # failures within [i - flank, i + flank]: prefix sums of the failures
    fails = np.concatenate([[0], np.cumsum(~ok)])
    idx = np.arange(n)
    lo, hi = np.maximum(idx - flank, 0), np.minimum(idx + flank + 1, n)
    out &= (fails[hi] - fails[lo]) == 0
    if edges == "strict":
        out &= (idx >= flank) & (idx + flank < n)
    return out


def rolling_success(success: np.ndarray, window: int) -> np.ndarray:
    """rate[e] = mean(success[e : e + window]) for every complete window (n - window + 1)."""
    ok = np.asarray(success, float)
    if len(ok) < window:
        return np.zeros(0)
    sums = np.concatenate([[0.0], np.cumsum(ok)])
    return (sums[window:] - sums[:-window]) / window


def trailing_success(success: np.ndarray, window: int) -> np.ndarray:
    """The learning curve: mean success of the last ``window`` episodes up to each episode
    (fewer at the start)."""
    ok = np.asarray(success, float)
    sums = np.concatenate([[0.0], np.cumsum(ok)])
    idx = np.arange(1, len(ok) + 1)
    lo = np.maximum(idx - window, 0)
    return (sums[idx] - sums[lo]) / (idx - lo)


def convergence(
    success: np.ndarray, window: int, threshold: float, rule: str = "stays"
) -> tuple[int, bool]:
    """(episodes to convergence, converged); censored runs give (episodes, False)."""
    n = len(success)
    rate = rolling_success(success, window)
    good = rate >= threshold - 1e-12
    if not len(good) or not good.any():
        return n, False
    if rule == "first":
        return int(np.argmax(good)), True
    if not good[-1]:
        return n, False
    bad = np.flatnonzero(~good)
    return (int(bad[-1]) + 1 if len(bad) else 0), True


def episode_errors(run: Run, source: str) -> pd.Series:
    """Per episode: mean over its bifurcations of e_trans + e_rot (px); only episodes with at
    least one error of ``source`` ("crossing" or "correction")."""
    errors = run.errors[run.errors["kind"] == source]
    if errors.empty:
        return pd.Series(dtype=float)
    total = errors["e_trans_px"] + errors["e_rot_px"]
    return total.groupby(errors["episode"]).mean()


def counted_errors(run: Run, config: MetricsConfig) -> pd.Series:
    """The per-episode errors (px) the Avg. error averages: of ``config.error_source``, in
    the episodes ``config.error_episodes`` counts (successful ones by default)."""
    errors = episode_errors(run, config.error_source)
    if config.error_episodes == "success":
        ok = run.episodes.loc[run.episodes["success"].astype(bool), "episode"]
        errors = errors[errors.index.isin(ok)]
    return errors


# what each per-run metric means and which way is better (+1 higher, -1 lower)
METRICS: dict[str, tuple[str, str, int]] = {
    "success_rate": ("Success rate (plain)", "", 1),
    "flanked_success_rate": ("Success rate (flanked)", "", 1),
    "avg_steps": ("Avg. steps", "steps", -1),
    "avg_time_s": ("Avg. time", "s", -1),
    "avg_error_px": ("Avg. error", "px", -1),
    "episodes_to_convergence": ("Episodes to convergence", "episodes", -1),
    "mean_return": ("Mean return", "", 1),
}


def run_metrics(run: Run, config: MetricsConfig) -> dict[str, object]:
    """One row of per-run metrics (the Table I columns and more)."""
    ep = run.episodes.sort_values("episode")
    success = ep["success"].to_numpy(bool)
    n = len(ep)
    flanked = flanked_success(success, config.flank, config.flank_edges)
    to_conv, converged = convergence(success, config.window, config.threshold, config.rule)
    times = ep["sim_time_s"].to_numpy(float)
    if config.time_episodes == "success":
        times = times[success]
    elif config.time_episodes == "until_convergence" and converged:
        times = times[: max(to_conv, 1)]
    errors = counted_errors(run, config)
    crossings = run.errors[run.errors["kind"] == s.ERROR_CROSSING]
    return {
        "run": run.label,
        "kind": run.kind,
        "algorithm": run.algorithm,
        "phantom": run.phantom,
        "train_phantom": run.train_phantom,
        "seed": run.seed,
        "episodes": n,
        "successes": int(success.sum()),
        "flanked_successes": int(flanked.sum()),
        "success_rate": float(success.mean()) if n else math.nan,
        "flanked_success_rate": float(flanked.mean()) if n else math.nan,
        "avg_steps": float(ep["length"].mean()),
        "avg_time_s": float(times.mean()) if len(times) else math.nan,
        "avg_error_px": float(errors.mean()) if len(errors) else math.nan,
        "error_episodes": len(errors),
        "episodes_to_convergence": to_conv,
        "converged": converged,
        "mean_return": float(ep["episode_return"].mean()),
        "interventions": int(ep["interventions"].sum()),
        "corrections": int(ep["corrections"].sum()),
        "crossings": len(crossings),
        "intended_branch_rate": float(crossings["intended"].mean()) if len(crossings) else math.nan,
    }


def metrics_table(runs: list[Run], config: MetricsConfig) -> pd.DataFrame:
    """One row per run (see :func:`run_metrics`)."""
    return pd.DataFrame([run_metrics(r, config) for r in runs])
