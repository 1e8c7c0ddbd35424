"""Recording: message schemas, the MCAP recorder, readers into pandas, recovery.

``FrameConfig`` (how frames are stored; ``FrameConfig.TRAINING`` for training runs) is
importable from here; import the rest from the module you need (nothing else is imported
here, so that ``schema`` and the recorder load without pandas):

* :mod:`cathlog.record.schema` — every topic, message and metadata key (``SCHEMA_VERSION``);
* :mod:`cathlog.record.frames` — :class:`FrameConfig`, the frame encoders and decoder;
* :mod:`cathlog.record.writer` — :class:`Recorder` (typed ``write_*``, ``end_episode``);
* :mod:`cathlog.record.wrapper` — :class:`RecordEpisodes`, the Gymnasium wrapper;
* :mod:`cathlog.record.reader` — ``read_steps``, ``read_episodes``, ``iter_frames``, ...;
* :mod:`cathlog.record.recover` — ``recover(src, dst)`` for cut-off recordings;
* :mod:`cathlog.record.session`, :mod:`cathlog.record.recover_cli` — the ``record`` and
  ``recover`` verbs.
"""

from cathlog.record.frames import TRAINING_FRAMES, FrameConfig

__all__ = ["TRAINING_FRAMES", "FrameConfig"]
