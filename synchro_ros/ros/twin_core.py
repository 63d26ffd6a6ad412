"""
Hold the arithmetic of ``synchro_twin``, free of rclpy.

Real-time scheduling, the stepping thread, command filtering and the process setup
of ``main`` (the message formats are in :mod:`synchro_ros.io.twin_session`). The scheduler never
integrates a wall-clock interval: it tells the node how many whole fixed steps of
simulated time are due, given the steady clock.
"""

from collections import deque
from dataclasses import dataclass
import gc
import math
import threading
import time
from typing import Any, Callable, List, Optional, Tuple


class RealTimeScheduler:
    """
    Count the fixed simulation steps due at a steady-clock time.

    Simulated time target = simulated time at the anchor + (wall time - wall anchor)
    x ``real_time_factor``. Each call of :meth:`due` returns the whole steps that
    bring the simulation up to the target, at most ``max_steps``; a call with more
    than one step due is an overrun, steps beyond ``max_steps`` are dropped (the
    simulation then lags the wall clock, and the anchor moves so it never spirals).

    ``max_steps`` is ``max_catchup_s`` of simulated time whatever the factor, or the
    steps of one tick at the factor if more (the stepping loop ticks once per wall
    period ``period_s``, so a tick is due ``real_time_factor`` steps).

    :param period_s: simulated time per step [s].
    :param real_time_factor: simulated seconds per wall second (> 0).
    :param max_catchup_s: most simulated time made up in one call [s].
    """

    def __init__(self, period_s: float, real_time_factor: float = 1.0,
                 max_catchup_s: float = 0.1) -> None:
        if not (period_s > 0.0 and math.isfinite(period_s)):
            raise ValueError(f'period_s = {period_s!r} must be positive')
        if not (real_time_factor > 0.0 and math.isfinite(real_time_factor)):
            raise ValueError(f'real_time_factor = {real_time_factor!r} must be positive')
        self.period_s = period_s
        self.real_time_factor = real_time_factor
        self.max_steps = max(1, math.ceil(real_time_factor - 1e-9),
                             int(max_catchup_s / period_s + 1e-9))
        self.overruns = 0
        self.dropped_steps = 0
        self._wall0: Optional[float] = None
        self._steps = 0  # steps taken since the anchor

    def start(self, wall_s: float) -> None:
        """
        Anchor at wall time ``wall_s`` (start, resume, rate change).

        :param wall_s: steady-clock time [s].
        """
        self._wall0 = wall_s
        self._steps = 0

    @property
    def started(self) -> bool:
        """Return True once anchored."""
        return self._wall0 is not None

    def due(self, wall_s: float) -> int:
        """
        Return the steps to take now and account for them as taken.

        :param wall_s: steady-clock time [s].
        :return: number of fixed steps, 0 when early.
        """
        if self._wall0 is None:
            self.start(wall_s)
        target = (wall_s - self._wall0) * self.real_time_factor / self.period_s
        # A tick that fires a hair early must still count; 1e-6 of a step absorbs jitter.
        n = int(math.floor(target + 1e-6)) - self._steps
        if n <= 0:
            return 0
        if n > 1:
            self.overruns += 1
        if n > self.max_steps:
            self.dropped_steps += n - self.max_steps
            n = self.max_steps
            self.start(wall_s)  # give up on the backlog: restart from now
            self._steps = -n
        self._steps += n
        return n

    def give_back(self, steps: int) -> None:
        """
        Return ``steps`` of the last :meth:`due` not taken (a tick out of its budget).

        They are due again at the next call, within the ``max_steps`` cap.

        :param steps: the steps not taken.
        """
        self._steps -= steps


class StepLoop:
    """
    Call ``tick`` once per period of the steady clock, in a thread of its own.

    The deadlines lie on a fixed grid from the start, so the rate does not drift. A
    tick that ends past the next deadline is followed at once by the next one; when
    the loop is more than a period behind, it skips the missed deadlines and starts a
    new grid (the :class:`RealTimeScheduler` in ``tick`` counts the steps they were
    due). A change of :attr:`period_s` starts a new grid at the next deadline.

    Compared with an rclpy timer, this saves the executor's wake-up per period (the
    wait-set rebuild and callback dispatch in Python), which at 1 kHz costs most of a
    core and sets the jitter of the stream.

    :param tick: called with no arguments at every deadline.
    :param period_s: the period [s].
    :param on_error: called with the exception if ``tick`` raises; the loop then ends.
    :param name: the thread's name.
    """

    def __init__(self, tick: Callable[[], None], period_s: float,
                 on_error: Callable[[BaseException], None], name: str = 'step_loop') -> None:
        self.period_s = period_s
        self._tick = tick
        self._on_error = on_error
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        """Start the thread (once)."""
        self._thread.start()

    @property
    def running(self) -> bool:
        """Return True while the thread runs."""
        return self._thread.is_alive()

    @property
    def stopping(self) -> bool:
        """Return True once :meth:`stop` was called (a long tick should end early)."""
        return self._stop.is_set()

    def stop(self, timeout_s: float = 5.0) -> None:
        """
        Stop the loop and wait for a tick under way to end (idempotent).

        :param timeout_s: the longest wait for the thread [s].
        """
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)

    def _run(self) -> None:
        stop = self._stop
        period = self.period_s
        deadline = time.monotonic()
        try:
            while not stop.is_set():
                if self.period_s != period:
                    period, deadline = self.period_s, time.monotonic()
                deadline += period
                delay = deadline - time.monotonic()
                if delay > 0.0:
                    if stop.wait(delay):
                        return
                elif delay < -period:
                    deadline = time.monotonic()
                self._tick()
        except Exception as exc:  # noqa: B902 - handed to the owner, who reports it
            self._on_error(exc)


class RateMeter:
    """
    Measure simulated seconds per wall second over a sliding window.

    :param window_s: wall-time window [s].
    """

    def __init__(self, window_s: float = 1.0) -> None:
        self.window_s = window_s
        self._samples: deque = deque()

    def add(self, wall_s: float, sim_s: float) -> None:
        """
        Record simulated time ``sim_s`` reached at wall time ``wall_s``.

        :param wall_s: steady-clock time [s].
        :param sim_s: simulated time [s].
        """
        self._samples.append((wall_s, sim_s))
        while len(self._samples) > 2 and wall_s - self._samples[1][0] >= self.window_s:
            self._samples.popleft()

    def factor(self) -> float:
        """Return the achieved real-time factor, NaN until two samples exist."""
        if len(self._samples) < 2:
            return math.nan
        (w0, s0), (w1, s1) = self._samples[0], self._samples[-1]
        return (s1 - s0) / (w1 - w0) if w1 > w0 else math.nan

    def reset(self) -> None:
        """Forget the samples (pause, reset)."""
        self._samples.clear()


@dataclass
class CommandFilter:
    """
    Keep the last valid command; reject non-finite and out-of-range values.

    :param max_knob_force_n: largest accepted abs(knob force) [N].
    :param max_sleeve_velocity_m_s: largest accepted abs(sleeve velocity) [m/s].
    :param timeout_s: a command older than this falls back to zero; 0 = never.
    :param max_sleeve_position_m: largest accepted sleeve position target [m] (the
        smallest is 0, neutral).
    :param position_gain_1_s: the position servo's gain: sleeve velocity commanded per
        metre of position error [1/s].

    A sleeve position target (``joint_commands``) is held by a position loop around
    the velocity servo: at each tick the velocity command is ``position_gain_1_s`` x
    (target - sleeve position), within +-``max_sleeve_velocity_m_s``. A velocity
    command ends it; a position target ends a held velocity command.
    """

    max_knob_force_n: float = 1000.0
    max_sleeve_velocity_m_s: float = 1.0
    timeout_s: float = 0.5
    max_sleeve_position_m: float = 9.0e-3
    position_gain_1_s: float = 40.0
    received: int = 0
    rejected: int = 0
    timeouts: int = 0
    knob_force_n: float = 0.0
    sleeve_velocity_m_s: float = 0.0
    _force_at: Optional[float] = None
    _velocity_at: Optional[float] = None
    sleeve_position_m: Optional[float] = None   # the position target, None: none
    _position_at: Optional[float] = None
    last_rejection: str = ''

    def offer(self, kind: str, value: float, wall_s: float, source: str = '') -> bool:
        """
        Take a command if it is valid.

        :param kind: ``force``, ``velocity`` or ``position``.
        :param value: the commanded value [N], [m/s] or [m].
        :param wall_s: steady-clock time of reception [s].
        :param source: the topic named in a rejection (default: the kind's own topic).
        :return: True if accepted; False if rejected (counted, never applied).
        """
        self.received += 1
        topic = source or {'force': 'shift_force', 'velocity': 'sleeve_velocity'}.get(kind, kind)
        if kind == 'position':
            if not (math.isfinite(value) and 0.0 <= value <= self.max_sleeve_position_m):
                return self.refuse(f'{topic} position = {value!r} m rejected (range 0 .. '
                                   f'{self.max_sleeve_position_m} m)')
            self.sleeve_position_m, self._position_at = float(value), wall_s
            self.sleeve_velocity_m_s, self._velocity_at = 0.0, None
            return True
        limit = self.max_knob_force_n if kind == 'force' else self.max_sleeve_velocity_m_s
        unit = 'N' if kind == 'force' else 'm/s'
        if not math.isfinite(value) or abs(value) > limit:
            return self.refuse(f'{topic} = {value!r} {unit} rejected (limit +-{limit} {unit})')
        if kind == 'force':
            self.knob_force_n, self._force_at = float(value), wall_s
        else:
            self.sleeve_velocity_m_s, self._velocity_at = float(value), wall_s
            self.sleeve_position_m = self._position_at = None
        return True

    def refuse(self, reason: str) -> bool:
        """Count a rejected command (already counted as received) and keep its reason."""
        self.rejected += 1
        self.last_rejection = reason
        return False

    def current(self, wall_s: float, sleeve_x_m: float = 0.0) -> Tuple[float, float]:
        """
        Return (knob force, sleeve velocity) at ``wall_s``, zeroing stale commands.

        :param wall_s: steady-clock time [s].
        :param sleeve_x_m: the sleeve position now [m] (for a position target).
        :return: the command to apply.
        """
        if self._position_at is not None:
            if self.timeout_s > 0.0 and wall_s - self._position_at > self.timeout_s:
                self.sleeve_position_m = self._position_at = None
                self.sleeve_velocity_m_s = 0.0
                self.timeouts += 1
            else:
                v_max = self.max_sleeve_velocity_m_s
                v = self.position_gain_1_s * (self.sleeve_position_m - sleeve_x_m)
                self.sleeve_velocity_m_s = max(-v_max, min(v_max, v))
        if self.timeout_s > 0.0:
            if self._force_at is not None and wall_s - self._force_at > self.timeout_s:
                self.knob_force_n, self._force_at = 0.0, None
                self.timeouts += 1
            if self._velocity_at is not None and wall_s - self._velocity_at > self.timeout_s:
                self.sleeve_velocity_m_s, self._velocity_at = 0.0, None
                self.timeouts += 1
        return self.knob_force_n, self.sleeve_velocity_m_s

    def clear(self) -> None:
        """Drop the held command (at reset)."""
        self.knob_force_n = self.sleeve_velocity_m_s = 0.0
        self._force_at = self._velocity_at = None
        self.sleeve_position_m = self._position_at = None


def take_queued(subscriptions: List[Tuple[str, Any]], msg_type: Any,
                offer: Callable[[str, float], None], most: int) -> None:
    """
    Take what is queued on the command subscriptions and offer each value, in order.

    :param subscriptions: (kind, rclpy subscription handle) pairs, not in an executor.
    :param msg_type: their message type (a ``data`` field).
    :param offer: called with (kind, value) for each message.
    :param most: most messages taken per subscription (the QoS depth).
    """
    for kind, sub in subscriptions:
        with sub:
            for _ in range(most):
                taken = sub.take_message(msg_type, False)
                if taken is None:
                    break
                offer(kind, taken[0].data)


def parse_args(extra: List[str]) -> Tuple[Optional[List[str]], bool, bool]:
    """
    Return the namespaces (see :func:`parse_namespaces`), ``--allow-duplicate``, ``--lifecycle``.

    :param extra: the non-ROS arguments.
    :raises ValueError: for anything else.
    """
    flags = ('--allow-duplicate', '--lifecycle')
    return (parse_namespaces([a for a in extra if a not in flags]),
            '--allow-duplicate' in extra, '--lifecycle' in extra)


def parse_namespaces(extra: List[str]) -> Optional[List[str]]:
    """
    Return the namespaces of ``--namespaces /a,/b`` (None without the option).

    :param extra: the non-ROS arguments.
    :raises ValueError: for anything else, or a bad or repeated namespace.
    """
    if not extra:
        return None
    if len(extra) == 2 and extra[0] == '--namespaces':
        value = extra[1]
    elif len(extra) == 1 and extra[0].startswith('--namespaces='):
        value = extra[0].split('=', 1)[1]
    else:
        raise ValueError(f'unknown argument(s) {" ".join(extra)} (parameters go after '
                         '--ros-args: -p NAME:=VALUE)')
    names = ['/' + n.strip().strip('/') for n in value.split(',') if n.strip()]
    if not names or any(n == '/' for n in names) or len(set(names)) != len(names):
        raise ValueError(f'--namespaces {value!r}: give distinct namespaces, e.g. /s1,/s2')
    return names


def settle_gc() -> None:
    """Freeze the heap built so far out of the collector; collect young objects less often."""
    # After setup (rclpy, numpy, numba, the model) the heap holds some 10^5 long-lived
    # objects; a full collection walks them all and shows as a multi-millisecond pause
    # in the 1 kHz stream. Freeze them out of the collector and collect the young
    # generations less often (the tick allocates little that forms cycles).
    gc.collect()
    gc.freeze()
    gc.set_threshold(50_000, 50, 100)
