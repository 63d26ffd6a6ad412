"""Exceptions of synchro_ros: one small hierarchy, messages name the bad value."""


class SynchroError(Exception):
    """Base class of every error raised by synchro_ros."""


class ConfigError(SynchroError, ValueError):
    """A parameter, preset or option has an invalid value."""


class SessionFileError(SynchroError):
    """A session file cannot be created, written or read."""


class ModelFault(SynchroError):
    """The model reached an invalid state (non-finite value, stepping a faulted model)."""


class InterfaceNotFoundError(SynchroError, LookupError):
    """A message type's .msg or .json file is not installed."""
