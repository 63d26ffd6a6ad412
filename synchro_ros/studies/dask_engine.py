"""
The Dask engine of :mod:`synchro_ros.studies.parallel`: chunks on a dask.distributed cluster.

``--dask tcp://host:port`` connects to a running scheduler (its workers need this
package installed, the same version); ``--dask local`` starts a LocalCluster of one
single-threaded worker process per core (or ``--workers N``). dask and distributed are
the optional ``cluster`` extra: without them the engine refuses with how to install them.
"""

import logging
import os
import re
import signal
import threading
from typing import Any, Iterable, List, Optional

from synchro_ros.errors import ConfigError
from synchro_ros.studies.batch_chunks import run_part
from synchro_ros.studies.batch_runs import RunOptions
from synchro_ros.studies.parallel import (CONNECT_TIMEOUT_S, INSTALL_HINT, KILL_HOOK,
                                          parse_workers)

ADDRESS = re.compile(r'^(tcp|tls|inproc|ucx)://[^\s/]+$')
# Less housekeeping on the cores the runs need (this process and LocalCluster workers):
# no statistical profiler in the workers, no work stealing (a few chunks in flight per
# worker), slower event-loop, system and memory monitors. No result changes.
QUIET = {'distributed.worker.profile.enabled': False,
         'distributed.scheduler.work-stealing': False,
         'distributed.admin.tick.interval': '200ms',
         'distributed.admin.system-monitor.interval': '2s',
         'distributed.worker.memory.monitor-interval': '1s'}


def _import() -> Any:
    try:
        import dask
        import distributed
    except ImportError:
        raise ConfigError(INSTALL_HINT) from None
    return dask, distributed


def _warm() -> None:
    from synchro_ros.model.simulate import warm_up
    warm_up()


def _local_cluster(distributed: Any, workers: Optional[int]) -> Any:
    """
    Start a LocalCluster whose processes ignore Ctrl-C (this process stops the batch).

    They inherit SIGINT ignored (Ctrl-C while it starts is ignored too).
    """
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        return distributed.LocalCluster(
            n_workers=workers or parse_workers('auto'), threads_per_worker=1,
            # Workers log a lost scheduler at ERROR with a traceback when the cluster
            # closes or after Ctrl-C; this process reports what failed in one line.
            processes=True, dashboard_address=None, silence_logs=logging.CRITICAL,
            # no dashboard; its HTTP server on a free loopback port (8787 may be taken)
            scheduler_kwargs={'dashboard': False, 'dashboard_address': '127.0.0.1:0'})
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)


class DaskEngine:
    """Chunks as tasks of a dask.distributed client (``address``: a scheduler or local)."""

    shared_failure = False   # a dead worker loses only the tasks it held
    chunk_runs = (100, 1000)  # runs per chunk (smallest, largest): a task costs ~4 ms here

    def __init__(self, address: str, workers: Optional[int] = None) -> None:
        dask, distributed = _import()
        self._distributed = distributed
        self._cluster = None
        self.client = None
        try:
            self._start(dask, distributed, address.strip(), workers)
        except BaseException:   # Ctrl-C while starting too: leave no cluster behind
            self.close()
            raise

    def _start(self, dask: Any, distributed: Any, address: str,
               workers: Optional[int]) -> None:
        # A task whose worker dies is reported to us at once; we run it again once.
        with dask.config.set({'distributed.scheduler.allowed-failures': 0,
                              'distributed.comm.timeouts.connect': f'{CONNECT_TIMEOUT_S}s',
                              **QUIET}):
            if address == 'local':
                self._cluster = _local_cluster(distributed, workers)
                address = self._cluster.scheduler_address
            elif not ADDRESS.match(address):
                raise ConfigError(f'--dask {address!r} is neither local nor a scheduler '
                                  'address tcp://HOST:PORT')
            try:
                self.client = distributed.Client(address, timeout=CONNECT_TIMEOUT_S)
            except (OSError, ValueError, TypeError) as err:
                reason = str(err).splitlines()[0] if str(err) else type(err).__name__
                raise ConfigError(f'cannot reach the dask scheduler {address}: '
                                  f'{reason}') from None
        info = self.client.scheduler_info()
        self.workers = max(1, sum(w.get('nthreads', 1) for w in info['workers'].values()))
        try:
            self.client.run(_warm)
        except ImportError as err:
            raise ConfigError(f'the workers of {address} cannot import synchro_ros '
                              f'({err}): install it there, the same version') from None

    def submit(self, part: Any, options: RunOptions, want: str) -> Any:
        """Start one chunk (a slice of the batch); return its future."""
        return self.client.submit(run_part, part, options, want,
                                  os.environ.get(KILL_HOOK), pure=False)

    def wait(self, futures: Iterable[Any], timeout_s: float) -> List[Any]:
        """Return the futures that finished within ``timeout_s``."""
        futures = list(futures)
        try:
            done, _ = self._distributed.wait(futures, timeout=timeout_s,
                                             return_when='FIRST_COMPLETED')
        except self._distributed.TimeoutError:
            return []
        except TimeoutError:
            return []
        return list(done)

    def lost(self, error: BaseException) -> bool:
        """Tell whether ``error`` means the chunk's worker died."""
        return isinstance(error, (self._distributed.KilledWorker,
                                  self._distributed.comm.CommClosedError))

    def recover(self) -> None:
        """Nothing to do: the scheduler replaces nothing, the other workers go on."""

    def _close_cluster(self) -> None:
        """Close the LocalCluster we started, if any."""
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def close(self) -> None:
        """Close the client (and the LocalCluster we started)."""
        try:
            if self.client is not None:
                self.client.close()
                self.client = None
        finally:
            self._close_cluster()
