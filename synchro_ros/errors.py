"""
Exceptions of synchro_ros: one small hierarchy, messages name the bad value.

The command-line tools turn each into one line on stderr and an exit status:
``ConfigError`` and ``SessionFileError`` 2 (bad input: an option, a preset, a file),
``OutputError`` 2 as well (an output file that cannot be written).
"""


class SynchroError(Exception):
    """Base class of every error raised by synchro_ros."""


class ConfigError(SynchroError, ValueError):
    """A parameter, preset or option has an invalid value."""


class SessionFileError(SynchroError):
    """A session file cannot be created, written or read."""


class OutputError(SynchroError):
    """An output file (CSV, PNG) cannot be written."""


class ModelFault(SynchroError):
    """The model reached an invalid state (non-finite value, stepping a faulted model)."""


class InterfaceNotFoundError(SynchroError, LookupError):
    """A message type's .msg or .json file is not installed."""


def one_line(text: object, limit: int = 200) -> str:
    """Return ``text`` on one line, cut to ``limit`` characters (for error messages)."""
    flat = ' '.join(str(text).split())
    return flat if len(flat) <= limit else flat[:limit - 3] + '...'


def short_repr(value: object, limit: int = 60) -> str:
    """Return ``repr(value)`` cut to ``limit`` characters (never repr a huge value)."""
    if isinstance(value, (list, tuple, dict, set)) and len(value) > 16:
        return f'<{type(value).__name__} of {len(value)} items>'
    return one_line(repr(value), limit)
