"""The verbs of the ``cathlog`` command, one module per verb, named after it.

Each module declares its flags once, from the fields of the verb's config dataclass
(:mod:`cathlog.commands._flags`), and provides::

    add_arguments(parser) -> None    # its flags
    main(args) -> int                # builds the typed config, runs, prints, returns the exit code

Nothing here is imported by the library: the work each verb does lives in the package that
owns it (``cathlog.record.session``, ``cathlog.replay.flow``, ``cathlog.train.run``, ...), and
nothing deeper inside cathlog ever sees the ``argparse.Namespace``.
"""
