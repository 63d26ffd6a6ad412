"""
The one place the model's kernel is compiled: numba's ``njit``, cached on disk.

Without numba installed, or with ``NUMBA_DISABLE_JIT=1``, the kernel runs as the
plain Python it is written in (same results, much slower).
"""

from typing import Callable

try:
    from numba import config as _config, njit as _njit
except ImportError:  # pragma: no cover - numba is a declared dependency
    _config = _njit = None

COMPILED = _njit is not None and not _config.DISABLE_JIT   # else plain Python


def kernel(fn: Callable = None, inline: bool = False) -> Callable:
    """
    Compile ``fn``: float semantics of numpy (x/0 gives inf, caught as non-finite).

    The kernel allocates nothing (callers pass scratch arrays), so it is compiled
    without numba's reference counting (``_nrt=False``): with it, the atomic
    increments numba emits around branches cost more than the arithmetic.
    ``inline=True`` (small helpers) inlines ``fn`` into its callers before typing,
    which saves passing the arrays on every call.
    """
    if fn is None:
        return lambda f: kernel(f, inline)
    if _njit is None:
        return fn
    return _njit(cache=True, error_model='numpy', nogil=True, _nrt=False,
                 inline='always' if inline else 'never')(fn)


def warm_up() -> None:
    """Compile the kernel, or load it from the cache, by simulating a short shift."""
    from synchro_ros.model.simulate import simulate
    simulate()
