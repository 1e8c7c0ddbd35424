"""Learning-curve figures of one run: success rates, the paper's flanked rule, convergence.

* **Flanked success** (the paper's Table I note): episode i counts when it succeeded and so
  did the ``flank`` (5) episodes before it and the 5 after it. Episodes with fewer than 5
  neighbours on a side (the first and last 5) never count, so a perfect run of 300 episodes
  scores 290/300.
* **Episodes to convergence**: the number of episodes played when the success rate over the
  last ``window`` (20) episodes first reaches ``threshold`` (0.9); ``None`` (censored) when
  it never does within the run.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

FLANK = 5
WINDOW = 20
THRESHOLD = 0.9


def flanked(success: Sequence[bool], flank: int = FLANK) -> np.ndarray:
    """Per episode: it succeeded and the ``flank`` episodes on each side did too."""
    s = np.asarray(success, bool)
    out = np.zeros(len(s), bool)
    for i in range(flank, len(s) - flank):
        out[i] = bool(s[i - flank : i + flank + 1].all())
    return out


def convergence_episode(
    success: Sequence[bool], window: int = WINDOW, threshold: float = THRESHOLD
) -> int | None:
    """Episodes played when the rolling ``window``-episode success first reaches
    ``threshold``; None when it never does (a censored observation)."""
    s = np.asarray(success, float)
    if len(s) < window:
        return None
    rolling = np.convolve(s, np.ones(window) / window, mode="valid")
    hits = np.flatnonzero(rolling >= threshold - 1e-12)
    return int(hits[0] + window) if len(hits) else None


def success_figures(success: Sequence[bool], last: int = 50) -> dict[str, float | int | None]:
    s = np.asarray(success, bool)
    n = len(s)
    return {
        "episodes": n,
        "successes": int(s.sum()),
        "success_rate": float(s.mean()) if n else float("nan"),
        "flanked_successes": int(flanked(s).sum()),
        "flanked_success_rate": float(flanked(s).mean()) if n else float("nan"),
        f"last{last}_success_rate": float(s[-last:].mean()) if n else float("nan"),
        "converged_episode": convergence_episode(s),
    }
