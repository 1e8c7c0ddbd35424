"""Recording: message schemas, the MCAP recorder, readers into pandas, recovery.

``FrameConfig`` (how frames are stored; ``FrameConfig.TRAINING`` for training runs) is
importable from here; import the rest from the module you need (nothing else is imported
here, so that ``schema`` and the recorder load without pandas):

* :mod:`cathlog.record.schema` — every topic, message and metadata key (``SCHEMA_VERSION``), a
  package of four modules (``constants``, ``proto``, ``records``, ``foxglove``) whose names
  are all importable from ``cathlog.record.schema`` itself;
* :mod:`cathlog.record.frames` — :class:`FrameConfig`, the frame encoders and decoder;
* :mod:`cathlog.record.writer` — :class:`Recorder` (typed ``write_*``, ``end_episode``);
* :mod:`cathlog.record.wrapper` — :class:`RecordEpisodes`, the Gymnasium wrapper;
* :mod:`cathlog.record.reader` — ``read_steps``, ``read_episodes``, ``iter_frames``, ...;
* :mod:`cathlog.record.recover` — ``recover(src, dst)`` for cut-off recordings;
* :mod:`cathlog.record.session` — a recording session (``RecordConfig``, ``run``): what
  ``cathlog record`` runs, and the phantom attachment training and evaluation use;
* :mod:`cathlog.record.expert_replay` — the recorded expert poses played back as an expert.
"""

from cathlog.record.frames import TRAINING_FRAMES, FrameConfig

__all__ = ["TRAINING_FRAMES", "FrameConfig"]
