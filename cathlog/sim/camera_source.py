"""The simulator's camera as a frame source for a helper of the env (the correction loop).

:class:`SimCamera` implements :class:`cathlog.vision.frame_source.FrameSource` over a
:class:`~cathlog.sim.env.BifurcationNavEnv`: ``frame()`` is the env's frame of the current
state (the env's camera stream, rendered at most once per state, the frame the recorder
writes); ``reacquire()`` renders the same state again from a generator of its own, spawned
from the episode's seed (:meth:`~cathlog.sim.env.BifurcationNavEnv.spawn_rng`) on first use.
So a helper's re-acquisitions never shift the env's camera or physics streams, and a recorded
correction replays draw for draw from its recorded moves.
"""

from __future__ import annotations

import numpy as np

from cathlog.sim.camera import Frame


class SimCamera:
    """A frame source over ``env`` (a BifurcationNavEnv or a wrapper of one)."""

    def __init__(self, env):
        self.env = env.unwrapped
        self._rng: np.random.Generator | None = None

    def reset(self) -> None:
        """Forget the re-acquisition stream (at an episode's start: the next one is spawned
        from the new episode's seed, so an episode replays alone as it ran in a run)."""
        self._rng = None

    def frame(self) -> Frame:
        return self.env.frame()

    def reacquire(self) -> Frame:
        if self._rng is None:
            # spawned lazily: a helper that never re-acquires spawns nothing
            self._rng = self.env.spawn_rng()
        return self.env.camera.render(self.env.sim, self._rng)
