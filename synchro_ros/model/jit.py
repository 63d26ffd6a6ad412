"""
The one place the model's kernel is compiled: numba's ``njit``, cached on disk.

Without numba installed, or with ``NUMBA_DISABLE_JIT=1``, the kernel runs as the
plain Python it is written in (same results, much slower).  ``simulate.warm_up``
compiles it ahead (every kernel module imports this one, so it imports none of them).
"""

import hashlib
import pathlib
import sys
import time
from typing import Callable, Iterable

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


# Measured for the first compile of the whole kernel: 25 s on an idle 2-core machine,
# nearly 2 min on a loaded one.
COMPILE_ESTIMATE = 'about 20 s to 2 min'
_first_use_checked = False


def cold_entry_points(entry_points: Iterable) -> list:
    """
    Return those of the kernel's entry points that have no cache index yet.

    :param entry_points: numba dispatchers called from Python (helpers compiled only
        into their callers never get an index of their own).
    :return: the names of those numba would compile on their first call.
    """
    cold = []
    for dispatcher in entry_points:
        cache = getattr(dispatcher, '_cache', None)
        index = getattr(getattr(cache, '_cache_file', None), '_index_path', None)
        if index is not None and not pathlib.Path(index).exists():
            cold.append(getattr(dispatcher, '__qualname__', repr(dispatcher)))
    return cold


def compile_once_noting(entry_points: Iterable, warm_up: Callable[[], None]) -> None:
    """
    On the first model of the process: if the kernel's cache is cold, say so and compile.

    Prints one line to stderr before (``compiling the numba kernel, ... once``) and one
    after (how long it took), then ``warm_up()`` compiles every entry point, so no later
    step stalls on a compile. Nothing is printed when the cache is warm or numba is
    absent.

    :param entry_points: the kernel's entry points (numba dispatchers) to check.
    :param warm_up: compiles every entry point (a short simulation).
    """
    global _first_use_checked
    if _first_use_checked or not COMPILED:
        return
    _first_use_checked = True
    if not cold_entry_points(entry_points):
        return
    print(f'synchro_ros: compiling the numba kernel, {COMPILE_ESTIMATE}, once (cached for '
          'later runs)', file=sys.stderr, flush=True)
    start = time.monotonic()
    warm_up()
    print(f'synchro_ros: kernel compiled in {time.monotonic() - start:.0f} s',
          file=sys.stderr, flush=True)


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
    dispatcher = _njit(cache=True, error_model='numpy', nogil=True, _nrt=False,
                       inline='always' if inline else 'never')(fn)
    _load_without_registries(dispatcher)
    return dispatcher


def _load_without_registries(dispatcher) -> None:
    """
    Let ``dispatcher`` load its cached machine code without numba's typing registries.

    numba refreshes its CPU target before loading a cached function: it imports and
    installs every implementation it has (numba.np, numba.typed, ... and, through its
    BLAS check, scipy.linalg when scipy is installed), 0.15 s of CPU without scipy and
    0.35 s with it, for code that is already compiled. Loading needs none of them: the
    cached object is linked machine code, the C helpers are mapped when the target is
    made, and the kernel uses no reference counting (``_nrt=False``). A compile (a cold
    cache or a new signature) still refreshes the target first: numba's compiler does
    it itself. numba's private names; without them, numba's own loading.
    """
    cache = getattr(dispatcher, '_cache', None)
    if not all(hasattr(cache, name) for name in ('_load_overload',
                                                 '_guard_against_spurious_io_errors')):
        return

    def load_overload(sig, target_context):
        with cache._guard_against_spurious_io_errors():
            return cache._load_overload(sig, target_context)
    cache.load_overload = load_overload
