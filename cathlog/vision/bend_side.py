"""The bend's side of the image plane from the base's encoder and the perceived offset D.

The camera sees the bend's projection only: D = A cos θ cannot tell θ from -θ. Rotating the
base while watching D can: the estimator fits D against the modelled tip angle. The fuzzy
correction loop (:mod:`cathlog.control.correction`) steers with it, and the env's route
observation (``bend_side``) reports it; it lives with perception because both use it and it
reads only what a real system reads (encoder, image).
"""

from __future__ import annotations

import math

import numpy as np


def _wrap_deg(angle: float) -> float:
    return (angle + 180.0) % 360.0 - 180.0


class BendSideEstimator:
    """The bend's angle in the image frame from encoder readings and perceived offsets D.

    The tip angle θ (D = A cos θ, θ > 0 leaning towards the camera) and the encoder's reading
    of the base differ by an unknown offset and by the transmission's play. The estimator
    models the tip angle φ in the encoder's frame (the base reading through a dead band of
    ``backlash_deg`` and a lag, as the simulator's transmission behaves) and fits the last
    ``window`` samples as ``D ≈ a cos φ + b sin φ``; then θ̂ = φ - atan2(b, a) (deg) and the
    amplitude A = hypot(a, b) (px).

    Args:
        backlash_deg: the dead band between base and tip, deg.
        lag: fraction of the remaining rotation the tip follows per move.
        min_span_deg: the modelled tip angles must span this much before a fit is returned.
        window: samples kept.
        min_amplitude_px: fits with a smaller amplitude are refused (D hardly varied), px.
    """

    def __init__(
        self,
        backlash_deg: float,
        lag: float,
        *,
        min_span_deg: float = 10.0,
        window: int = 8,
        min_amplitude_px: float = 3.0,
    ):
        self.half_play = backlash_deg / 2.0
        self.lag = lag
        self.min_span = min_span_deg
        self.window = window
        self.min_amplitude = min_amplitude_px
        self.base = self.tip = 0.0
        self.samples: list[tuple[float, float]] = []

    def start(self, encoder_deg: float) -> None:
        """A new loop: the tip is assumed centred in the play."""
        self.base = self.tip = float(encoder_deg)
        self.samples = []

    def moved(self, encoder_deg: float) -> None:
        """The base now reads ``encoder_deg``; the modelled tip follows through the play."""
        self.base = float(encoder_deg)
        gap = self.base - self.tip
        if gap > self.half_play:
            goal = self.base - self.half_play
        elif gap < -self.half_play:
            goal = self.base + self.half_play
        else:
            goal = self.tip
        self.tip += self.lag * (goal - self.tip)

    def observe(self, d_px: float) -> None:
        self.samples = [*self.samples, (self.tip, float(d_px))][-self.window :]

    def fit(self) -> tuple[float, float] | None:
        """(θ̂ of the last sample, deg; amplitude A, px), or None while the samples cannot
        tell the side."""
        if len(self.samples) < 2:
            return None
        phi = np.radians([p for p, _ in self.samples])
        if math.degrees(float(phi.max() - phi.min())) < self.min_span:
            return None
        d = np.array([v for _, v in self.samples])
        design = np.stack([np.cos(phi), np.sin(phi)], axis=1)
        (a, b), *_ = np.linalg.lstsq(design, d, rcond=None)
        amplitude = math.hypot(float(a), float(b))
        if amplitude < self.min_amplitude:
            return None
        offset = math.degrees(math.atan2(float(b), float(a)))
        return _wrap_deg(self.samples[-1][0] - offset), amplitude

    def side(self, deadzone_deg: float) -> int:
        """+1 (towards the camera), -1 (away), 0 (unknown, or within ``deadzone_deg`` of the
        image plane)."""
        fit = self.fit()
        if fit is None:
            return 0
        s = math.sin(math.radians(fit[0]))
        return 0 if abs(s) <= math.sin(math.radians(deadzone_deg)) else (1 if s > 0 else -1)
