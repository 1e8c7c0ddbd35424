"""Where perception and the correction loop get camera frames: the frame source.

A *frame source* answers two calls:

* ``frame()``: the frame of the current state, an object with ``image``, an (H, W) uint8
  array (the same object until the state changes);
* ``reacquire()``: a fresh frame of the same state (on the robot: a short pause and another
  grab; in simulation: another render), or ``None`` when the source cannot take one (a
  recording holds one frame per state).

A frame may carry more than its ``image``: the simulator's :class:`~cathlog.sim.camera.Frame`
holds the ground truth it was drawn from (``tip_px``, ``bend_offset_px``, ...), a recorded
frame its episode, step and times; consumers that want ground truth read it with ``getattr``
and treat its absence (a real camera) as unknown.

Sources that exist: the simulator's camera (:class:`cathlog.sim.env.BifurcationNavEnv` itself,
for the env's perception; :class:`cathlog.sim.camera_source.SimCamera` for helpers such as the
correction loop) and a recording (:class:`cathlog.replay.recorded_frames.RecordedFrames`). A real
camera's driver implements the same two methods; nothing in ``cathlog.vision`` or
``cathlog.control`` changes.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class FrameSource(Protocol):
    """The two calls perception and the correction loop make (see the module docstring)."""

    def frame(self) -> Any:
        """The current state's frame (``.image``: (H, W) uint8)."""
        ...

    def reacquire(self) -> Any | None:
        """A fresh frame of the same state, or None when the source cannot take one."""
        ...


def image_of(frame: Any) -> np.ndarray | None:
    """The (H, W) uint8 image of a frame (or the array itself); None stays None."""
    if frame is None:
        return None
    return frame if isinstance(frame, np.ndarray) else frame.image
