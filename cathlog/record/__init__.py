"""Recording: message schemas, the MCAP recorder, readers into pandas, recovery.

Import from the module you need (nothing is imported here, so that ``schema`` and the
recorder load without pandas):

* :mod:`cathlog.record.schema` — every topic, message and metadata key (``SCHEMA_VERSION``);
* :mod:`cathlog.record.writer` — :class:`Recorder` (typed ``write_*``, ``end_episode``);
* :mod:`cathlog.record.wrapper` — :class:`RecordEpisodes`, the Gymnasium wrapper;
* :mod:`cathlog.record.reader` — ``read_steps``, ``read_episodes``, ``iter_frames``, ...;
* :mod:`cathlog.record.recover` — ``recover(src, dst)`` for cut-off recordings;
* :mod:`cathlog.record.cli`, :mod:`cathlog.record.recover_cli` — the ``record`` and
  ``recover`` verbs.
"""
