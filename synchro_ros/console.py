"""
What every ``synchro_*`` executable shares at the console (standard library only).

:class:`Parser` is the argument parser of every executable (offline and ROS alike):
its errors are one line on stderr and exit status 2. :func:`pipe_safe` ends a
``main`` quietly when its reader closed stdout.
"""

import argparse
import functools
import os
import sys
from typing import Callable, Optional, Sequence

Main = Callable[[Optional[Sequence[str]]], int]


class Parser(argparse.ArgumentParser):
    """Argument parser whose errors are one line on stderr (exit status 2)."""

    def error(self, message: str) -> None:
        """Print one line and exit with status 2."""
        self.exit(2, f'{self.prog}: error: {message}\n')


def pipe_safe(main: Main) -> Main:
    """
    Wrap an executable's ``main`` so a closed stdout (``| head -2``) ends it quietly.

    The rest of the output is discarded (stdout goes to ``os.devnull``, so the
    interpreter's final flush cannot fail either) and the status is 0: a reader that
    stopped early is not an error of ours.
    """
    @functools.wraps(main)
    def wrapper(argv: Optional[Sequence[str]] = None) -> int:
        try:
            status = main(argv)
            sys.stdout.flush()
            return status
        except BrokenPipeError:
            try:
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, sys.stdout.fileno())
            except (OSError, ValueError, AttributeError):
                sys.stdout = None
            return 0
    return wrapper
