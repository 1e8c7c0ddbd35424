"""Perception in the loop: one object that turns each camera frame into the controller's pose.

It chains what the robot does per frame (paper II-C, III-A): segment (classical threshold by
default, or a U-Net checkpoint), centerline, tip and signed bend offset D, the tracker's
re-acquire / reuse on failures, and the distance to the nearest bifurcation ahead, with the
junctions found once from the contrast roadmap image the robot took before the catheter went
in (:func:`~cathlog.vision.roadmap.roadmap_junctions`), never from the phantom file.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cathlog.errors import ConfigError
from cathlog.vision.frame_source import FrameSource, image_of
from cathlog.vision.pose import PoseEstimate, estimate_pose
from cathlog.vision.roadmap import (
    JunctionMap,
    find_bifurcations,
    nearest_bifurcation_ahead,
    roadmap_junctions,
)
from cathlog.vision.segment import Segmenter, ThresholdSegmenter
from cathlog.vision.tracker import PoseTracker, TrackerConfig, TrackResult


@dataclass(frozen=True)
class PerceptionConfig:
    """How frames become poses."""

    segmenter: str = "threshold"  # "threshold", or the path of a U-Net checkpoint
    max_reacquire: int = 2  # fresh frames requested after a failed detection (paper: a pause)
    roi_half_px: int = 160  # search a square of twice this around the last tip
    shaft_window_px: float = 30.0  # shaft stretch before the bend whose tangent D is taken from
    bifurcation_cone_deg: float = 90.0  # a roadmap bifurcation is "ahead" within this angle
    # where junctions are read from: "roadmap" (the contrast roadmap image: forks and the
    # shading of daughters over their parent) or "mask" (the lumen mask's forks alone)
    junctions: str = "roadmap"
    # the distance to the next junction: True along the vessels' skeleton, away from the entry
    # (roadmap.JunctionMap); False the straight line from the tip within bifurcation_cone_deg
    along_vessel: bool = True

    def __post_init__(self) -> None:
        if self.segmenter != "threshold" and not self.segmenter.endswith((".pt", ".pth")):
            raise ConfigError(
                f"perception.segmenter must be 'threshold' or a U-Net checkpoint path ending in "
                f".pt (made by `cathlog vision train`), got {self.segmenter!r}"
            )
        if self.max_reacquire < 0 or self.roi_half_px < 16:
            raise ConfigError("perception.max_reacquire must be >= 0 and roi_half_px >= 16")
        if self.junctions not in ("roadmap", "mask"):
            raise ConfigError(
                f"perception.junctions must be 'roadmap' or 'mask', got {self.junctions!r}"
            )


@dataclass(frozen=True, eq=False)
class Perceived:
    """One frame's perception: the pose to act on and how it was obtained."""

    track: TrackResult  # estimate, source ("fresh", "reacquired", "reused", "failed"), counters
    next_bifurcation_px: float  # distance to the nearest roadmap bifurcation ahead, inf if none

    @property
    def estimate(self) -> PoseEstimate:
        return self.track.estimate

    @property
    def ok(self) -> bool:
        return self.track.ok

    def summary(self) -> dict:
        """Plain values for ``info`` and the recorder (the centerline stays an array)."""
        c = self.track.counters
        est = self.estimate
        return {
            "ok": bool(est.ok),
            "source": self.track.source,
            "failure": est.failure,
            "centerline_px": est.centerline_px,
            "failures": c.failures,
            "reacquisitions": c.reacquisitions,
            "reuses": c.reuses,
            "consecutive_failures": c.consecutive_failures,
        }


def make_segmenter(name: str) -> Segmenter:
    if name == "threshold":
        return ThresholdSegmenter()
    from cathlog.vision.unet import UNetSegmenter  # torch: only when a U-Net is asked for

    if not Path(name).exists():
        raise ConfigError(
            f"U-Net checkpoint {name!r} does not exist; train one with `cathlog vision train "
            f"--out {name}` or use --segmenter threshold"
        )
    return UNetSegmenter(name)


class Perceiver:
    """Per-episode perception state around a :class:`PoseTracker`.

    Args:
        config: see :class:`PerceptionConfig`.
        entry_px: (2,) px, the insertion point (tells the catheter's proximal end).
        bend_px: the catheter's bend length in the image, px (the robot knows its catheter).
        vessel_mask: (H, W) bool mask of the lumens, as the camera sees them (used with
            ``junctions="mask"``).
        source: where frames come from (:class:`~cathlog.vision.frame_source.FrameSource`): the
            current state's frame, and a fresh one after a failed detection (none from a
            recording: then the last valid pose is reused at once).
        roadmap: (H, W) uint8 contrast roadmap image, taken before the catheter went in (used
            with ``junctions="roadmap"``; without one the mask is used).
    """

    def __init__(
        self,
        config: PerceptionConfig,
        *,
        entry_px: np.ndarray,
        bend_px: float,
        vessel_mask: np.ndarray,
        source: FrameSource,
        roadmap: np.ndarray | None = None,
    ):
        self.config = config
        self.source = source
        self.bend_px = float(bend_px)
        skeleton = None
        if config.junctions == "roadmap" and roadmap is not None:
            self.roadmap = roadmap_junctions(roadmap)
            self.bifurcations_px = self.roadmap.points_px
            lumens, allowance = self.roadmap.vessel_mask, self.roadmap.allowance_px
            skeleton = self.roadmap.skeleton  # thinned once per anatomy, used twice
        else:
            self.roadmap = None
            self.bifurcations_px = find_bifurcations(vessel_mask)
            lumens, allowance = vessel_mask, None
        # distances to junctions along the vessels in the image, away from the entry
        self.junction_map = (
            JunctionMap.build(lumens, self.bifurcations_px, entry_px, allowance, skeleton=skeleton)
            if config.along_vessel
            else None
        )
        estimate = functools.partial(
            estimate_pose,
            segmenter=make_segmenter(config.segmenter),
            entry_px=np.asarray(entry_px, float),
            bend_px=bend_px,
            roi_half_px=config.roi_half_px,
            shaft_window_px=config.shaft_window_px,
        )
        self.tracker = PoseTracker(
            estimate, lambda: image_of(source.reacquire()), TrackerConfig(config.max_reacquire)
        )

    def reset(self) -> None:
        self.tracker.reset()

    def perceive(self, frame: np.ndarray | None = None) -> Perceived:
        """The pose in ``frame`` ((H, W) uint8), by default the source's current frame."""
        track = self.tracker.update(image_of(self.source.frame()) if frame is None else frame)
        ahead = float("inf")
        if track.ok:
            if self.junction_map is not None:
                est = track.estimate
                found = self.junction_map.ahead(est.tip_px, est.centerline_px, self.bend_px)
            else:
                found = nearest_bifurcation_ahead(
                    self.bifurcations_px,
                    track.estimate.tip_px,
                    track.estimate.heading,
                    max_angle_deg=self.config.bifurcation_cone_deg,
                )
            ahead = ahead if found is None else float(found[1])
        return Perceived(track, ahead)
