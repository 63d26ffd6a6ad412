"""
Figures of shifts and studies (matplotlib, an optional extra: ``synchro_ros[plot]``).

Data functions here are pure; matplotlib is imported only by :func:`pyplot`, which
selects the non-interactive Agg backend and turns a missing matplotlib into one clear
:class:`~synchro_ros.errors.ConfigError`.
"""

from typing import Any

from synchro_ros.errors import ConfigError, OutputError

MISSING = ('matplotlib is not installed; install the plot extra: '
           "pip install 'synchro_ros[plot]' (or pip install matplotlib)")
DPI = 90


def pyplot() -> Any:
    """
    Return ``matplotlib.pyplot`` on the Agg backend.

    :raises ConfigError: if matplotlib is not installed
    """
    try:
        import matplotlib
    except ImportError:
        raise ConfigError(MISSING) from None
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def save_figure(fig: Any, path: str, dpi: int = DPI) -> None:
    """
    Write ``fig`` to ``path`` (PNG by its suffix) and close it.

    :raises OutputError: if the file cannot be written
    """
    plt = pyplot()
    try:
        fig.savefig(path, dpi=dpi)
    except OSError as err:
        raise OutputError(f'cannot write {path!r}: {err.strerror or err}') from None
    except ValueError as err:
        raise OutputError(f'cannot write {path!r}: {err}') from None
    finally:
        plt.close(fig)
