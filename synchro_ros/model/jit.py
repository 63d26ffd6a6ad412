"""
The one place the model's kernel is compiled: numba's ``njit``, cached on disk.

Without numba installed, or with ``NUMBA_DISABLE_JIT=1``, the kernel runs as the
plain Python it is written in (same results, much slower).  ``simulate.warm_up``
compiles it ahead (every kernel module imports this one, so it imports none of them).
"""

import hashlib
import pathlib
from typing import Callable

try:
    from numba import config as _config, njit as _njit
except ImportError:  # pragma: no cover - numba is a declared dependency
    _config = _njit = None

COMPILED = _njit is not None and not _config.DISABLE_JIT   # else plain Python
_HERE = pathlib.Path(__file__).resolve().parent


def drop_stale_cache(directory: pathlib.Path = _HERE) -> bool:
    """
    Delete the cached kernels in ``directory/__pycache__`` if the model's sources changed.

    numba checks a cached function against its own source file only, and a compiled
    function carries the code of the kernel functions it calls: a cached ``stepper``
    would keep an old ``rhs`` (and old slot numbers of ``layout``).  So the cache is
    stamped with a hash of every source file of the package and emptied when it
    differs.  A read-only directory is left alone (numba cannot write there either).

    :return: True if stale files were deleted
    """
    sources = sorted(directory.glob('*.py'))
    digest = hashlib.sha256(b''.join(path.read_bytes() for path in sources)).hexdigest()
    cache = directory / '__pycache__'
    stamp = cache / 'kernel-sources.sha256'
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    try:
        stale = list(cache.glob('*.nb[ic]'))
        for path in stale:
            path.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:
        return False
    return bool(stale)


if COMPILED:
    drop_stale_cache()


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
