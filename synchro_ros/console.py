"""
What every ``synchro_*`` executable shares at the console (standard library only).

:class:`Parser` is the argument parser of every executable (offline and ROS alike):
its errors are one line on stderr and exit status 2. :func:`pipe_safe` ends a
``main`` quietly when its reader closed stdout. :func:`one_blas_thread` is run by the
executables' packages (``synchro_ros.cli``, ``synchro_ros.ros``) before numpy loads.
"""

import argparse
import functools
import os
import sys
from typing import Callable, Optional, Sequence

Main = Callable[[Optional[Sequence[str]]], int]
BLAS_THREAD_VARIABLES = ('OPENBLAS_NUM_THREADS', 'GOTO_NUM_THREADS', 'OMP_NUM_THREADS')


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


def one_blas_thread() -> None:
    """
    Ask numpy's OpenBLAS for one thread, unless the environment already chose.

    No executable of ours does multi-threaded linear algebra (the kernel is numba, the
    batches use processes), and OpenBLAS starting its pool of one thread a core costs
    every process start about 60 ms (``import numpy`` 0.13 -> 0.07 s of CPU here). A
    process that loaded numpy before keeps its pool: the variable is read at load.
    """
    if not any(name in os.environ for name in BLAS_THREAD_VARIABLES):
        os.environ['OPENBLAS_NUM_THREADS'] = '1'
