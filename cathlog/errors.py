"""One exception family for everything cathlog refuses.

Every message names the thing (a file, a field, a flag), what was expected and how to fix it,
so a researcher reading one line of a traceback knows what to change.
"""

from __future__ import annotations


class CathlogError(Exception):
    """Base class of every error cathlog raises for bad input."""


class PhantomError(CathlogError):
    """A phantom file that cannot be used (syntax, schema or geometry)."""


class ConfigError(CathlogError, ValueError):
    """A config value or command-line flag outside what the verb accepts."""


class ActionError(CathlogError, ValueError):
    """An action passed to the env that is NaN, infinite or of the wrong shape."""


class PerceptionError(CathlogError):
    """A camera frame that cannot be processed (wrong shape or dtype)."""


class RecordingError(CathlogError):
    """A recording that cannot be read or written (not MCAP, truncated, unknown schema)."""


class CheckpointError(CathlogError):
    """A model checkpoint that does not match the model asked for."""


class ReplayError(RecordingError):
    """A recording that cannot be replayed as asked (no frames, a missing episode, a phantom
    attachment that no longer parses, a step without the moves it executed)."""


class DatasetError(CathlogError):
    """A LeRobot dataset that cannot be written or loaded (exists, not cathlog's, mismatched)."""


class ExpertDataError(DatasetError):
    """An expert dataset that cannot feed GAIL or a warm start (missing, mismatched, empty)."""


class ExperimentError(CathlogError):
    """A study that cannot run as asked: its output folder holds another plan or another
    study is running in it, a run failed, or a cluster node cannot reach the study folder."""
