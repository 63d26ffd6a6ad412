"""
Batches on several processes: chunks of runs on a local process pool or a Dask cluster.

:func:`run_batch` cuts a batch (a list of :class:`RunSpec`, or a batch that draws its own
slices: :class:`~synchro_ros.studies.batch_runs.MonteCarloDraws`) into chunks, has an
engine draw and run each chunk where it runs (:mod:`synchro_ros.studies.batch_chunks`),
and hands the chunks back to ``sink(chunk)`` in run order as they finish. This process
sends only the slices (for Monte Carlo: seed, run range and the study's base run) and
receives compact results. Every run is drawn from the seed and its index only and
simulated from its own spec only, so the same seed gives the same reports bit for bit
with any number of workers, any chunking and any engine.

Engines: ``None`` (this process, run by run), :class:`LocalPool` (``--workers N``:
processes started by forkserver, SIGINT ignored, numba's cache loaded once each) and
:class:`DaskEngine` (``--dask ADDRESS`` or ``--dask local``; the optional ``cluster``
extra). A chunk whose worker dies is run again once, and reported; if it fails again its
runs are lost (counted, reported), never the batch. Only a few chunks per worker are in
flight, so memory stays flat whatever the number of runs.
"""

import concurrent.futures as cf
import contextlib
from dataclasses import dataclass, field
import multiprocessing
import os
import signal
import threading
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple

from synchro_ros.errors import ConfigError
from synchro_ros.studies.batch_chunks import Chunk, run_here, run_part, slice_of, spans
from synchro_ros.studies.batch_runs import BatchInterrupted, Progress, Report, run_many, \
    RunOptions, RunSpec

HERE_CHUNK_RUNS = (200, 200)   # runs per chunk in this process: (smallest, largest)
IN_FLIGHT_PER_WORKER = 2
CONNECT_TIMEOUT_S = 3.0
KILL_HOOK = 'SYNCHRO_BATCH_TEST_KILL'   # tests: "RUN:MARKER" kills the worker of RUN once
INSTALL_HINT = "--dask needs dask and distributed: pip install 'synchro_ros[cluster]'"
Sink = Callable[[Chunk], None]
Notice = Callable[[str], None]


def parse_workers(text: str) -> int:
    """
    Parse ``--workers``: a count in [1, 256] or ``auto`` (the cores this process may use).

    :raises ConfigError: for anything else
    """
    if text.strip().lower() == 'auto':
        return len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') \
            else (os.cpu_count() or 1)
    try:
        count = int(text)
    except ValueError:
        raise ConfigError(f'--workers {text!r} is neither a count nor auto') from None
    if not 1 <= count <= 256:
        raise ConfigError(f'--workers {count} is out of range [1, 256]')
    return count


@contextlib.contextmanager
def deferred_sigint() -> Any:
    """Hold Ctrl-C back while a chunk goes to the sink (a chunk is added whole or not)."""
    main = hasattr(signal, 'pthread_sigmask') and \
        threading.current_thread() is threading.main_thread()
    if main:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        if main:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _worker_init() -> None:
    """Ignore Ctrl-C (the parent stops the batch) and load the compiled kernel once."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from synchro_ros.model.simulate import warm_up
    warm_up()


class LocalPool:
    """``workers`` local processes (forkserver where there is one, else spawn)."""

    shared_failure = True   # a dead worker breaks the pool: every chunk in flight is lost
    chunk_runs = (20, 200)  # runs per chunk (smallest, largest): about 0.5 ms of CPU each

    def __init__(self, workers: int) -> None:
        self.workers = workers
        methods = multiprocessing.get_all_start_methods()
        self._context = multiprocessing.get_context(
            'forkserver' if 'forkserver' in methods else 'spawn')
        self._pool = self._new()

    def _new(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(self.workers, mp_context=self._context,
                                      initializer=_worker_init)

    def submit(self, part: Any, options: RunOptions, want: str) -> Any:
        """Start one chunk (a slice of the batch); return its future."""
        return self._pool.submit(run_part, part, options, want, os.environ.get(KILL_HOOK))

    def wait(self, futures: Iterable[Any], timeout_s: float) -> List[Any]:
        """Return the futures that finished within ``timeout_s``."""
        done, _ = cf.wait(list(futures), timeout=timeout_s, return_when=cf.FIRST_COMPLETED)
        return list(done)

    def lost(self, error: BaseException) -> bool:
        """Tell whether ``error`` means the chunk's worker died (all in flight are lost)."""
        return isinstance(error, cf.process.BrokenProcessPool)

    def recover(self) -> None:
        """Replace the broken pool by a new one."""
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._pool = self._new()

    def close(self) -> None:
        """Stop the workers (killing them if a chunk is still running)."""
        procs = list((getattr(self._pool, '_processes', None) or {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            if proc.is_alive():
                proc.kill()
        for proc in procs:
            proc.join(5.0)


@dataclass
class BatchStats:
    """What happened to the chunks of a batch."""

    chunks: int = 0
    retried: List[Tuple[int, int]] = field(default_factory=list)   # (start, runs)
    lost: List[Tuple[int, int]] = field(default_factory=list)
    runs_done: int = 0


def _in_process(runs: Sequence[Any], options: RunOptions, sink: Sink, want: str,
                progress: Optional[Progress], size: Optional[int], stats: BatchStats) -> None:
    """Run the chunks here one by one; on Ctrl-C the sink gets the finished runs."""
    try:
        for start, stop in spans(len(runs), 1, *HERE_CHUNK_RUNS, size=size):
            chunk, interrupted = run_here(slice_of(runs, start, stop), options, want,
                                          len(runs), progress)
            with deferred_sigint():
                sink(chunk)
            stats.runs_done += chunk.runs
            if interrupted:
                raise BatchInterrupted([])
            stats.chunks += 1
    except BatchInterrupted:
        raise
    except KeyboardInterrupt:   # while drawing a chunk: the sink has the chunks before it
        raise BatchInterrupted([]) from None


class _Dispatch:
    """Chunks in flight on an engine, delivered to the sink in run order."""

    def __init__(self, engine: Any, options: RunOptions, want: str, sink: Sink,
                 stats: BatchStats, notice: Notice) -> None:
        self.engine, self.options, self.want, self.sink = engine, options, want, sink
        self.stats, self.notice = stats, notice
        self.pending: Dict[Any, Tuple[Any, int]] = {}       # future -> (slice, tries)
        self.ready: Dict[int, Tuple[Any, Optional[Chunk]]] = {}
        self.next_start = 0

    def submit(self, part: Any, tries: int = 0) -> None:
        self.pending[self.engine.submit(part, self.options, self.want)] = (part, tries)

    def collect(self, timeout_s: float = 0.25) -> None:
        """Wait for finished chunks; retry or give up on lost ones; deliver in order."""
        failed = []
        for fut in self.engine.wait(self.pending, timeout_s):
            part, tries = self.pending.pop(fut)
            try:
                self.ready[part.start] = (part, fut.result())
            except Exception as err:   # noqa: B902 - any worker failure
                if not self.engine.lost(err):
                    raise
                failed.append((part, tries))
        if failed and getattr(self.engine, 'shared_failure', False):
            failed += list(self.pending.values())
            self.pending.clear()
            self.engine.recover()
        for part, tries in sorted(failed, key=lambda f: f[0].start):
            span = f'runs {part.start}-{part.stop - 1}'
            if tries == 0:
                self.stats.retried.append((part.start, part.stop - part.start))
                self.notice(f'a worker died; {span} run again')
                self.submit(part, 1)
            else:
                self.stats.lost.append((part.start, part.stop - part.start))
                self.notice(f'a worker died again; {span} lost')
                self.ready[part.start] = (part, None)
        self.deliver()

    def deliver(self, gaps: bool = False) -> None:
        """Hand ready chunks to the sink in order (``gaps``: all of them, skipping holes)."""
        while self.ready:
            if self.next_start not in self.ready:
                if not gaps:
                    return
                self.next_start = min(self.ready)
            part, chunk = self.ready.pop(self.next_start)
            if chunk is not None:
                with deferred_sigint():
                    self.sink(chunk)
                self.stats.runs_done += chunk.runs
            self.stats.chunks += 1
            self.next_start = part.stop


def run_batch(runs: Sequence[Any], options: RunOptions, sink: Sink, engine: Any = None,
              progress: Optional[Progress] = None, notice: Notice = lambda text: None,
              size: Optional[int] = None, want: str = 'reports') -> BatchStats:
    """
    Run the batch ``runs`` on ``engine`` (None: here); feed ``sink`` its chunks in order.

    :param runs: a list of RunSpec, or a batch with ``slice(start, stop)`` (Monte Carlo)
    :param progress: called as ``progress(done, total)`` as runs finish
    :param notice: called with one line when a chunk is retried or lost
    :param size: runs per chunk (default: chosen for the engine and the batch)
    :param want: ``'reports'`` or ``'records'`` (encoded for the outputs) in each chunk
    :raises BatchInterrupted: on Ctrl-C, after the finished chunks went to the sink
        (its ``reports`` is empty: the sink has them)
    """
    stats = BatchStats()
    if engine is None:
        _in_process(runs, options, sink, want, progress, size, stats)
        return stats
    total, workers = len(runs), engine.workers
    work = _Dispatch(engine, options, want, sink, stats, notice)
    try:
        for start, stop in spans(total, workers, *engine.chunk_runs, size=size):
            while len(work.pending) >= workers * IN_FLIGHT_PER_WORKER:
                work.collect()
                _progress(progress, stats, total)
            work.submit(slice_of(runs, start, stop))
        while work.pending:
            work.collect()
            _progress(progress, stats, total)
    except KeyboardInterrupt:
        work.deliver(gaps=True)
        raise BatchInterrupted([]) from None
    work.deliver(gaps=True)
    return stats


def _progress(progress: Optional[Progress], stats: BatchStats, total: int) -> None:
    if progress is not None:
        progress(stats.runs_done, total)


_STUDY_ENGINE: List[Any] = [None]


class using:   # noqa: N801 - used as a context manager, like a function
    """Within ``with using(engine):``, :func:`run_reports` runs on ``engine``."""

    def __init__(self, engine: Any) -> None:
        self.engine = engine

    def __enter__(self) -> Any:
        self.previous = _STUDY_ENGINE[0]
        _STUDY_ENGINE[0] = self.engine
        return self.engine

    def __exit__(self, *exc: Any) -> None:
        _STUDY_ENGINE[0] = self.previous


def run_reports(specs: Sequence[RunSpec], options: RunOptions = RunOptions()) -> List[Report]:
    """
    Return the reports of ``specs`` in order, on the engine of :class:`using` (the studies).

    :raises BatchInterrupted: on Ctrl-C
    """
    out: List[Report] = []
    engine = _STUDY_ENGINE[0]
    if engine is None:
        return run_many(specs, options)
    stats = run_batch(specs, options, lambda chunk: out.extend(chunk.reports), engine)
    if stats.lost:
        raise ConfigError(f'{sum(n for _, n in stats.lost)} run(s) lost with their workers')
    return out


def make_engine(workers: Optional[str], dask: Optional[str]) -> Any:
    """
    Return the engine the options ask for (None: this process).

    :raises ConfigError: for a bad count, a missing dask, an unreachable scheduler
    """
    count = parse_workers(workers) if workers is not None else None
    if dask is not None:
        from synchro_ros.studies.dask_engine import DaskEngine
        return DaskEngine(dask, count)
    if count is None or count == 1:
        return None
    return LocalPool(count)


def close_engine(engine: Any) -> None:
    """Stop an engine from :func:`make_engine` (None is fine)."""
    if engine is not None:
        engine.close()
