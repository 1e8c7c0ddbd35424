"""Where the correction loop and the experts get the catheter's 2D pose: a small callable.

A *pose source* maps a camera :class:`~cathlog.sim.camera.Frame` to a :class:`PoseReading`
(tip pixel, signed bend offset D, tip heading, shaft direction, ok). Two are provided:

* :func:`ground_truth_pose` reads the frame's ground-truth fields (what the renderer drew);
* :class:`VisionPoseSource` runs the perception pipeline (:func:`cathlog.vision.estimate_pose`:
  segmentation, skeleton, tip, eq. 5's D) on the frame's pixels only. It is the default.

Anything else with the same signature (a U-Net segmenter, a recorded-pose replay) plugs in.
Conventions are the vision module's: points px ``(col, row)``, row down; directions unit
vectors in x-right, y-up.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cathlog.errors import ConfigError
from cathlog.sim.camera import Frame
from cathlog.vision import Segmenter, estimate_pose, segment_threshold
from cathlog.vision.perception import make_segmenter

POSE_SOURCES = ("vision", "truth")

_NAN2 = np.full(2, np.nan)


@dataclass(frozen=True, eq=False)
class PoseReading:
    """One perceived pose. When ``ok`` is False the geometry is NaN and ``failure`` says why."""

    ok: bool
    tip_px: np.ndarray = field(default_factory=lambda: _NAN2.copy())  # (2,) px (col, row)
    bend_offset_px: float = float("nan")  # signed D, px: > 0 tip left of the shaft's travel
    heading: np.ndarray = field(default_factory=lambda: _NAN2.copy())  # (2,) unit, x right y up
    shaft_dir: np.ndarray = field(default_factory=lambda: _NAN2.copy())  # (2,) unit, to the tip
    failure: str = ""

    def as_dict(self) -> dict[str, Any]:
        """Plain floats and lists, for records."""
        return {
            "ok": bool(self.ok),
            "tip_px": [float(v) for v in self.tip_px],
            "bend_offset_px": float(self.bend_offset_px),
            "heading": [float(v) for v in self.heading],
            "shaft_dir": [float(v) for v in self.shaft_dir],
            "failure": self.failure,
        }


PoseSource = Callable[[Frame], PoseReading]


def ground_truth_pose(frame: Frame) -> PoseReading:
    """The pose the renderer drew (privileged: a perfect perception)."""
    return PoseReading(
        ok=True,
        tip_px=np.asarray(frame.tip_px, float).copy(),
        bend_offset_px=float(frame.bend_offset_px),
        heading=np.asarray(frame.tip_direction, float).copy(),
        shaft_dir=np.asarray(frame.shaft_dir, float).copy(),
    )


class VisionPoseSource:
    """The pose from the frame's pixels, by :func:`cathlog.vision.estimate_pose`.

    Args:
        entry_px: (2,) px, the insertion point (tells the proximal end from the tip), or a
            callable returning it (read per frame: an env drawing a new anatomy per episode
            moves it); None to rely on the image border and the shaft's straightness.
        segmenter: ``(frame, roi) -> mask``; the classical threshold by default.
        track: search an ROI around the last tip first (faster; falls back to the whole frame).
        estimate_kwargs: passed on to ``estimate_pose`` (``roi_half_px``, ``shaft_fraction``...).
    """

    def __init__(
        self,
        entry_px: np.ndarray | Callable[[], np.ndarray] | None = None,
        *,
        segmenter: Segmenter = segment_threshold,
        track: bool = True,
        **estimate_kwargs: Any,
    ):
        self._entry = (
            entry_px if entry_px is None or callable(entry_px) else np.asarray(entry_px, float)
        )
        self.segmenter = segmenter
        self.track = track
        self.estimate_kwargs = estimate_kwargs
        self._last_tip: np.ndarray | None = None

    @property
    def entry_px(self) -> np.ndarray | None:
        entry = self._entry() if callable(self._entry) else self._entry
        return None if entry is None else np.asarray(entry, float)

    def reset(self) -> None:
        """Forget the last tip (at an episode's start)."""
        self._last_tip = None

    def __call__(self, frame: Frame) -> PoseReading:
        est = estimate_pose(
            frame.image,
            segmenter=self.segmenter,
            entry_px=self.entry_px,
            last_tip_px=self._last_tip if self.track else None,
            **self.estimate_kwargs,
        )
        if not est.ok:
            return PoseReading(ok=False, failure=est.failure)
        self._last_tip = est.tip_px
        return PoseReading(
            ok=True,
            tip_px=np.asarray(est.tip_px, float),
            bend_offset_px=float(est.bend_offset_px),
            heading=np.asarray(est.heading, float),
            shaft_dir=np.asarray(est.shaft_dir, float),
        )


def make_pose_source(name: str, env, **kwargs: Any) -> PoseSource:
    """A pose source by name for ``env`` (a BifurcationNavEnv or a wrapper of one):
    ``"vision"`` (default everywhere) or ``"truth"``. ``kwargs`` go to VisionPoseSource.

    The vision source is set up as the env's own perception is (``env.config.perception``: its
    segmenter, the shaft tangent taken just before the bend, whose length the robot knows)."""
    if name == "truth":
        return ground_truth_pose
    if name == "vision":
        base = env.unwrapped
        perception = base.config.perception
        options: dict[str, Any] = {
            "segmenter": make_segmenter(perception.segmenter),
            "bend_px": base.config.catheter.bend_length_mm / base.camera.spec.mm_per_px,
            "shaft_window_px": perception.shaft_window_px,
            "roi_half_px": perception.roi_half_px,
        }
        options.update(kwargs)
        # read per frame: an env on an anatomy family moves its entry at every reset
        return VisionPoseSource(lambda: base.camera.to_px(base.phantom.entry_point), **options)
    raise ConfigError(f"pose source must be one of {', '.join(POSE_SOURCES)}, got {name!r}")


def reset_pose_source(source: PoseSource) -> None:
    """Reset a stateful pose source (one with a ``reset()``), at an episode's start."""
    reset = getattr(source, "reset", None)
    if callable(reset):
        reset()
