"""
Find shifts in a measured stream: where one starts, where it ends and how.

A state machine over samples (time, speeds, sleeve position and force), free of any
I/O. In neutral the sleeve is near 0 and the shift force small ("quiet"); a shift
starts with ``debounce`` samples in a row that are not quiet, and its start is the
last quiet sample before them. The speeds there come from a straight line through the
quiet samples up to it (which averages noise and follows a coasting shaft); a speed
jump, as at a reset, makes the samples before it void (a shift that starts right at a
jump starts at the first sample after it). The shift ends ``engaged`` when
the sleeve stays beyond the engaged position for ``debounce`` samples, ``aborted``
when it is back in neutral and quiet for ``quiet_samples`` (a start that never moved
the sleeve is a false start, not a shift), ``timeout`` after ``max_shift_s``, ``lost``
at a gap in the stream longer than ``max_gap_s``. After an end the watcher waits for
neutral again.
"""

from collections import deque
from dataclasses import dataclass, field
from typing import Deque, List, Optional, Tuple

# A sample: (t_s, gear_speed, output_speed, sleeve_position_m, force_n, cone_torque_nm).
Sample = Tuple[float, float, float, float, float, float]

WAIT, ARMED, SHIFTING = 'wait_neutral', 'armed', 'shifting'


@dataclass
class Start:
    """
    A shift start: the samples from it to now, and the speeds at it.

    :param t_s: time of the start.
    :param gear_speed_rad_s: clutch gear speed at the start (mean over quiet samples).
    :param output_speed_rad_s: output shaft speed at the start.
    :param samples: the start sample and those after it so far.
    """

    t_s: float
    gear_speed_rad_s: float
    output_speed_rad_s: float
    samples: List[Sample] = field(default_factory=list)


@dataclass
class WatchLimits:
    """
    Thresholds of :class:`ShiftWatch`.

    :param start_force_n: a larger shift force is not quiet.
    :param start_position_m: a larger sleeve position is out of neutral.
    :param engaged_position_m: a sleeve beyond this is engaged.
    :param debounce: samples in a row that make a start or an engagement.
    :param quiet_samples: quiet samples that make neutral (and average the speeds).
    :param max_shift_s: longest shift before ``timeout``.
    :param max_gap_s: longest gap between samples before ``lost``.
    :param speed_jump_rad_s: a larger change of a speed from one quiet sample to the next
        is a jump (a reset): the quiet samples before it are forgotten.
    """

    start_force_n: float
    start_position_m: float
    engaged_position_m: float
    debounce: int = 3
    quiet_samples: int = 20
    max_shift_s: float = 5.0
    max_gap_s: float = 0.25
    speed_jump_rad_s: float = 10.0


def _at(samples: Deque[Sample], index: int, t: float) -> float:
    """Return field ``index`` at time ``t`` from a straight line through ``samples``."""
    n = len(samples)
    tm = sum(q[0] for q in samples) / n
    vm = sum(q[index] for q in samples) / n
    den = sum((q[0] - tm) ** 2 for q in samples)
    if n < 3 or den <= 0.0:
        return vm
    slope = sum((q[0] - tm) * (q[index] - vm) for q in samples) / den
    return vm + slope * (t - tm)


class ShiftWatch:
    """
    Follow a measured stream sample by sample; see the module text.

    :param limits: the thresholds.
    """

    def __init__(self, limits: WatchLimits) -> None:
        self.limits = limits
        self.state = WAIT
        self.false_starts = 0
        self._quiet: Deque[Sample] = deque(maxlen=limits.quiet_samples)
        self._loud: List[Sample] = []
        self._run = 0          # samples in a row meeting the end condition
        self._moved = False
        self._t0 = 0.0
        self._last_t: Optional[float] = None

    def _is_quiet(self, s: Sample) -> bool:
        lim = self.limits
        return abs(s[3]) < lim.start_position_m and abs(s[4]) < lim.start_force_n

    def offer(self, s: Sample) -> Tuple[Optional[Start], Optional[str]]:
        """
        Take one sample (time rising).

        :return: (a :class:`Start` when a shift starts with this sample, the outcome
            when the shift in progress ends with it: ``engaged``, ``aborted``,
            ``timeout`` or ``lost``).
        """
        gap = self._last_t is not None and s[0] - self._last_t > self.limits.max_gap_s
        self._last_t = s[0]
        if gap:
            ended = self.state == SHIFTING
            self._to_wait()
            if ended:
                return None, 'lost'
        if self.state == SHIFTING:
            return None, self._shifting(s)
        quiet = self._is_quiet(s)
        if self.state == WAIT:
            self._add_quiet(s) if quiet else self._quiet.clear()
            if len(self._quiet) == self.limits.quiet_samples:
                self.state = ARMED
            return None, None
        return self._armed(s, quiet), None

    def _jumped(self, s: Sample) -> bool:
        # A jump of a speed from the sample before (a reset of a rig or twin) makes the
        # samples before it void for the start of a shift.
        prev = self._loud[-1] if self._loud else self._quiet[-1] if self._quiet else None
        return prev is not None and max(abs(s[1] - prev[1]), abs(s[2] - prev[2])) > \
            self.limits.speed_jump_rad_s

    def _add_quiet(self, s: Sample) -> None:
        if self._jumped(s):
            self._quiet.clear()
        self._quiet.append(s)

    def _armed(self, s: Sample, quiet: bool) -> Optional[Start]:
        if self._jumped(s):
            self._quiet.clear()
            self._loud.clear()
        if quiet:
            self._quiet.append(s)
            self._loud.clear()
            return None
        self._loud.append(s)
        if len(self._loud) < self.limits.debounce:
            return None
        if self._quiet:   # from the last quiet sample, its speeds from the quiet run
            last = self._quiet[-1]
            start = Start(last[0], _at(self._quiet, 1, last[0]), _at(self._quiet, 2, last[0]),
                          [last] + self._loud)
        else:             # loud since a jump: from the first sample after it
            last = self._loud[0]
            start = Start(last[0], last[1], last[2], list(self._loud))
        self.state, self._t0, self._run = SHIFTING, last[0], 0
        self._moved = any(abs(q[3]) >= self.limits.start_position_m for q in self._loud)
        self._loud = []
        self._quiet.clear()
        return start

    def _shifting(self, s: Sample) -> Optional[str]:
        lim = self.limits
        if abs(s[3]) >= lim.start_position_m:
            self._moved = True
        if s[0] - self._t0 > lim.max_shift_s:
            self._to_wait()
            return 'timeout'
        if s[3] >= lim.engaged_position_m:
            self._run += 1
            if self._run >= lim.debounce:
                self._to_wait()
                return 'engaged'
            return None
        if self._is_quiet(s):
            self._quiet.append(s)
            if len(self._quiet) == lim.quiet_samples:   # back in neutral: armed again
                moved = self._moved
                self.state, self._run, self._loud = ARMED, 0, []
                if moved:
                    return 'aborted'
                self.false_starts += 1
                return 'false_start'
        else:
            self._quiet.clear()
        self._run = 0
        return None

    def _to_wait(self) -> None:
        self.state = WAIT
        self._quiet.clear()
        self._loud = []
        self._run = 0
