"""
Guard ``synchro_twin`` against what shares its machine and its graph, free of rclpy.

A lock the stepping thread hands to a waiting executor callback between steps, a
filter that keeps a peer's clock from moving session log times backwards or far
forward, and the check for a second node of the twin's own name at start.
"""

import os
import threading
import time
from typing import Any, Callable, List, Optional, Tuple

DUPLICATE_WINDOW_S = 4.0   # discovery time for a twin of the same name (FastDDS: 0.2-3 s)


class HandOffLock:
    """
    A reentrant lock that the stepping thread hands to a waiting thread between steps.

    Python's locks are not fair: a thread that releases a lock and takes it again at
    once (the stepping thread between model steps) keeps it, and the waiting executor
    starves. A thread that wants the lock registers as waiting; the holder calls
    :meth:`hand_off` between steps, which, if someone waits, releases the lock, lets
    the waiter take it (sleeping, so the waiter also gets the GIL) and takes it back
    once the waiter is done. Use as ``with lock:``.
    """

    def __init__(self) -> None:
        self._lock = threading.RLock()
        self._count = threading.Lock()
        self.waiting = 0    # threads blocked in acquire (read without a lock: an int)

    def acquire(self) -> None:
        """Take the lock, registered as waiting until it is held."""
        if self._lock.acquire(blocking=False):
            return
        with self._count:
            self.waiting += 1
        try:
            self._lock.acquire()
        finally:
            with self._count:
                self.waiting -= 1

    def release(self) -> None:
        """Release the lock (once per acquire)."""
        self._lock.release()

    def __enter__(self) -> 'HandOffLock':
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self._lock.release()

    def hand_off(self, timeout_s: float = 0.05) -> bool:
        """
        Let a waiting thread run under the lock, then take it back (holder only).

        :param timeout_s: longest wait for the waiter to take the lock [s].
        :return: True if a thread was waiting.
        """
        if not self.waiting:
            return False
        self._lock.release()
        try:
            deadline = time.monotonic() + timeout_s
            while self.waiting and time.monotonic() < deadline:
                time.sleep(5e-5)    # releases the GIL: the waiter runs
        finally:
            self._lock.acquire()
        return True


class SaneClock:
    """
    Pass a time source on, ignoring its steps backwards and its jumps forward.

    The log time of a session comes from a clock a peer can drive (``use_sim_time``
    and ``/clock``). Each reading is compared with the previous one: a step backwards,
    or one forward by more than ``max_jump_ns`` beyond the steady clock's advance
    since (so a wall clock read after a long pause is no jump), is counted in
    :attr:`jumps_ignored` and not followed, while what the source does after it is
    (an offset absorbs the jump). The result never goes backwards. Thread-safe (the
    stepping thread and the executor both read it).

    :param source: the raw time source [ns].
    :param max_jump_ns: the largest forward step beyond the steady clock's [ns].
    :param steady_ns: the steady clock [ns].
    """

    def __init__(self, source: Callable[[], int], max_jump_ns: int,
                 steady_ns: Callable[[], int] = time.monotonic_ns) -> None:
        self._source = source
        self._steady_ns = steady_ns
        self.max_jump_ns = max_jump_ns
        self.jumps_ignored = 0
        self._lock = threading.Lock()
        self._last: Optional[Tuple[int, int]] = None    # (raw, steady) of the last reading
        self._offset = 0                                # result - raw

    def __call__(self) -> int:
        """Return the filtered time [ns]."""
        with self._lock:    # read inside: two readers must not cross
            raw, steady = self._source(), self._steady_ns()
            if self._last is not None:
                step = raw - self._last[0]
                if step < 0 or step - (steady - self._last[1]) > self.max_jump_ns:
                    self.jumps_ignored += 1
                    self._offset -= step
            self._last = (raw, steady)
            return raw + self._offset


class DuplicateCheck:
    """
    Find other nodes with the fully qualified names of ours during a discovery window.

    Two twins of one name in one namespace both run and answer each other's commands,
    pauses and services; the one starting second refuses to run.

    :param fqns: our nodes' fully qualified names.
    :param window_s: how long after start to look [s].
    """

    def __init__(self, fqns: List[str], window_s: float = DUPLICATE_WINDOW_S) -> None:
        self.fqns = list(fqns)
        self._end = time.monotonic() + window_s

    @property
    def expired(self) -> bool:
        """Return True once the window has passed."""
        return time.monotonic() >= self._end

    def found(self, graph: List[Tuple[str, str]]) -> str:
        """
        Return a one-line refusal if a name of ours is on ``graph`` twice, else ''.

        :param graph: (name, namespace) of every node discovered, ours included.
        """
        names = [ns.rstrip('/') + '/' + name for name, ns in graph]
        twice = [fqn for fqn in self.fqns if names.count(fqn) > 1]
        if not twice:
            return ''
        return (f'another node named {twice[0]} is already on the graph (ROS_DOMAIN_ID '
                f'{os.environ.get("ROS_DOMAIN_ID", "0")}): two twins of one name share every '
                'command, pause and service; start this one in another namespace '
                '(--ros-args -r __ns:=/NS) or pass --allow-duplicate')


def spin(executor: Any, nodes: List[Any], stop: threading.Event,
         duplicates: Optional[DuplicateCheck]) -> str:
    """
    Spin ``executor`` until ``stop`` is set or a node's stepping thread failed.

    While ``duplicates`` looks (its window), the loop wakes every 50 ms to read the
    graph; after it, it waits without a timeout (with one, rclpy builds and destroys a
    timeout Timer on every wake-up; give the nodes a timer to bound the wait).

    :param executor: the rclpy executor of ``nodes``.
    :param nodes: the twins (``failure``, ``get_node_names_and_namespaces``).
    :param stop: set by the signal handlers.
    :param duplicates: the duplicate check, None for none.
    :return: the refusal if a node of one of our names turned up, else ''.
    """
    while not stop.is_set() and not any(node.failure for node in nodes):
        if duplicates is None:
            executor.spin_once()
            continue
        executor.spin_once(timeout_sec=0.05)
        refusal = duplicates.found(nodes[0].get_node_names_and_namespaces())
        if refusal:
            return refusal
        duplicates = None if duplicates.expired else duplicates
    return ''
