"""Detection failures handled as on the robot (paper III-A).

"Detection failures prompted a short pause and reacquisition. When consecutive failures
occurred, the last valid frame was reused to maintain temporal consistency." :class:`PoseTracker`
does exactly that around any pose estimator, with its state explicit and resettable: on a
failed estimate it asks ``acquire`` for up to ``max_reacquire`` fresh frames; if all of them
fail it returns the last valid estimate again. It also feeds the last valid tip back to the
estimator as ``last_tip_px``, so an ROI search around it is used when the estimator has one.
An ``acquire`` that returns None cannot take another frame (a recording holds one per state):
the tracker then goes straight to reusing the last valid estimate.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from cathlog.errors import ConfigError
from cathlog.vision.pose import PoseEstimate

# TrackResult.source values
SOURCE_FRESH = "fresh"  # the frame given (or first acquired) gave a valid estimate
SOURCE_REACQUIRED = "reacquired"  # a re-acquired frame gave a valid estimate
SOURCE_REUSED = "reused"  # every try failed; the last valid estimate is returned again
SOURCE_FAILED = "failed"  # every try failed and there is nothing (allowed) to reuse


@dataclass(frozen=True)
class TrackerConfig:
    """How hard the tracker tries before falling back.

    Attributes:
        max_reacquire: fresh frames requested after a failed detection, per update (>= 0).
        max_reuse: consecutive updates that may reuse the last valid estimate; None: no limit.
            Past it the failed estimate is returned (source ``"failed"``), so a caller can stop
            an episode whose catheter has been lost for too long.
    """

    max_reacquire: int = 2
    max_reuse: int | None = None

    def __post_init__(self) -> None:
        if self.max_reacquire < 0:
            raise ConfigError(f"max_reacquire must be >= 0 frames, got {self.max_reacquire}")
        if self.max_reuse is not None and self.max_reuse < 0:
            raise ConfigError(f"max_reuse must be >= 0 or None, got {self.max_reuse}")


@dataclass(frozen=True)
class TrackerCounters:
    """Event counts since the last reset.

    Attributes:
        updates: calls of :meth:`PoseTracker.update`.
        frames: frames estimated, re-acquired ones included.
        failures: estimates that failed (ok=False).
        reacquisitions: fresh frames requested after a failure.
        reuses: updates that returned the last valid estimate again.
        consecutive_failures: updates in a row, up to now, without a fresh valid estimate.
    """

    updates: int = 0
    frames: int = 0
    failures: int = 0
    reacquisitions: int = 0
    reuses: int = 0
    consecutive_failures: int = 0


@dataclass(frozen=True, eq=False)
class TrackResult:
    """One update's outcome.

    Attributes:
        estimate: the estimate to act on: fresh, re-acquired, the reused last valid one, or
            (source ``"failed"``) the last failed one.
        source: ``"fresh"``, ``"reacquired"``, ``"reused"`` or ``"failed"``.
        counters: the counters after this update.
    """

    estimate: PoseEstimate
    source: str
    counters: TrackerCounters

    @property
    def ok(self) -> bool:
        """Whether ``estimate`` is a valid pose (fresh or reused)."""
        return self.estimate.ok


class PoseTracker:
    """Pose estimation with re-acquisition and reuse of the last valid estimate.

    Args:
        estimate: called as ``estimate(frame, last_tip_px=tip_or_None)``; e.g.
            ``functools.partial(estimate_pose, segmenter=seg, entry_px=entry)``.
        acquire: returns a fresh (H, W) uint8 camera frame (on the robot: after a short
            pause; in simulation: a new render of the same state), or None when no fresh frame
            can be taken (a recording).
        config: see :class:`TrackerConfig`.
    """

    def __init__(
        self,
        estimate: Callable[..., PoseEstimate],
        acquire: Callable[[], np.ndarray | None],
        config: TrackerConfig | None = None,
    ) -> None:
        self.estimate = estimate
        self.acquire = acquire
        self.config = config or TrackerConfig()
        self.last_valid: PoseEstimate | None = None
        self.counters = TrackerCounters()

    def reset(self) -> None:
        """Forget the last valid estimate and zero the counters (e.g. at an episode start)."""
        self.last_valid = None
        self.counters = TrackerCounters()

    def _try(self, frame: np.ndarray) -> PoseEstimate:
        last_tip = None if self.last_valid is None else self.last_valid.tip_px
        est = self.estimate(frame, last_tip_px=last_tip)
        c = self.counters
        self.counters = replace(c, frames=c.frames + 1, failures=c.failures + (not est.ok))
        return est

    def update(self, frame: np.ndarray | None = None) -> TrackResult:
        """Estimate the pose in ``frame`` (or in a freshly acquired one when None).

        Returns:
            The :class:`TrackResult`; the tracker's ``last_valid`` and ``counters`` advance.
        """
        self.counters = replace(self.counters, updates=self.counters.updates + 1)
        est = self._try(self.acquire() if frame is None else frame)
        source = SOURCE_FRESH
        tries = 0
        while not est.ok and tries < self.config.max_reacquire:
            fresh = self.acquire()
            if fresh is None:  # the source cannot take another frame of this state
                break
            tries += 1
            self.counters = replace(self.counters, reacquisitions=self.counters.reacquisitions + 1)
            est = self._try(fresh)
            source = SOURCE_REACQUIRED
        if est.ok:
            self.last_valid = est
            self.counters = replace(self.counters, consecutive_failures=0)
            return TrackResult(est, source, self.counters)
        c = self.counters
        streak = c.consecutive_failures + 1
        can_reuse = self.last_valid is not None and (
            self.config.max_reuse is None or streak <= self.config.max_reuse
        )
        if can_reuse:
            self.counters = replace(c, reuses=c.reuses + 1, consecutive_failures=streak)
            return TrackResult(self.last_valid, SOURCE_REUSED, self.counters)
        self.counters = replace(c, consecutive_failures=streak)
        return TrackResult(est, SOURCE_FAILED, self.counters)
