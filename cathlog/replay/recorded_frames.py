"""A recording as a frame source (:class:`cathlog.vision.frame_source.FrameSource`).

The recorded frames are read only through :func:`cathlog.record.reader.iter_frames` (whatever
encoding the recorder used), one at a time. A recording holds one frame per state, the last
the live perception took (a re-acquired frame replaces the state's first), so
``reacquire()`` has nothing more to give: it returns None and the tracker reuses the last
valid pose at once, which is what the live run did after its own re-acquisitions failed.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

from cathlog.errors import ReplayError
from cathlog.record.reader import Frame, iter_frames


class RecordedFrames:
    """The frames of one recording, played episode by episode.

    ``for frame in source.play(episode)`` steps through an episode's frames; while it does,
    ``frame()`` is the current one (a :class:`~cathlog.record.reader.Frame`: ``image``,
    episode, step, sim and log times).
    """

    def __init__(self, path: str | os.PathLike[str]):
        self.path = path
        self._current: Frame | None = None

    def play(self, episode: int | None = None) -> Iterator[Frame]:
        """The recorded frames of ``episode`` (of every episode when None), in order."""
        for frame in iter_frames(self.path, episode=episode):
            self._current = frame
            yield frame
        self._current = None

    def frame(self) -> Frame:
        if self._current is None:
            raise ReplayError(
                f"no recorded frame is being played from {self.path}; iterate play() first"
            )
        return self._current

    def reacquire(self) -> None:
        return None
