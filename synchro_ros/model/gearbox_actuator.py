"""
The internal shift actuator of the live gearbox: a shift robot or AMT on select and shift.

Given a target (a gear, or None for neutral) it moves the gearbox as the scripted
driver of ``gearbox_runner`` does, with a force profile from
:class:`ActuatorParams`: open the clutch (when it operates it), pull the knob towards
neutral, select the target plane (once in neutral), push into the target gear, then
release and close the clutch.  A clash pulls the sleeve back to neutral; a shift not
done within ``timeout_s`` is ended (``pull_out_blocked``, ``sync_timeout`` or
``timeout``) and the actuator lets go.  Its outputs add to the driver's hand.
"""

from dataclasses import dataclass
import math
from typing import List, Optional, Tuple

from synchro_ros.errors import ConfigError
from synchro_ros.model.gearbox import Gearbox
from synchro_ros.model.gearbox_gate import rail_of

# Stages in order; 'idle' when no request is under way.
STAGES = ('idle', 'declutch', 'pull', 'select', 'push', 'back', 'release')


@dataclass(frozen=True)
class ActuatorParams:
    """Force profile of the shift actuator (at the knob) and its clutch timing."""

    shift_force_n: float = 70.0          # shift-axis force, pull and push
    select_force_n: float = 25.0         # select-axis force across the gate
    force_rate_n_per_s: float = 1500.0   # rise of the shift force
    clutch_time_s: float = 0.05          # clutch opening / closing time
    settle_s: float = 0.1                # after engagement, before the next request
    timeout_s: float = 2.0               # a shift not done by then is ended
    operates_clutch: bool = True         # opens the clutch for its shifts (an AMT)

    def __post_init__(self) -> None:
        """Refuse non-finite or out-of-range values."""
        for name, lo, hi in (('shift_force_n', 1.0, 1000.0), ('select_force_n', 1.0, 1000.0),
                             ('force_rate_n_per_s', 1.0, 1e6), ('clutch_time_s', 0.0, 2.0),
                             ('settle_s', 0.0, 10.0), ('timeout_s', 0.01, 30.0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value) or not lo <= value <= hi:
                raise ConfigError(f'actuator.{name} = {value!r} is out of range [{lo}, {hi}]')


class ShiftActuator:
    """
    Drive one requested shift at a time on a :class:`Gearbox`.

    :param params: the force profile.
    """

    def __init__(self, params: ActuatorParams = ActuatorParams()) -> None:
        self.p = params
        self.stage = 'idle'
        self.target: Optional[int] = None
        self.t_stage = 0.0
        self.t_start = 0.0
        self._src_plane: Optional[int] = None
        self._clutch0 = 1.0

    @property
    def busy(self) -> bool:
        """Return True until the requested gear (or neutral) is reached."""
        return self.stage not in ('idle', 'release')

    def request(self, box: Gearbox, target: Optional[int]) -> None:
        """
        Start moving to ``target`` (None: neutral); the caller has checked it.

        Taken while the last shift releases too: the clutch opens again from where it is.
        """
        self._clutch0 = self._clutch(box.t - self.t_stage) if self.stage == 'release' else 1.0
        self.target = target
        self.t_start = self.t_stage = box.t
        self._src_plane = None if box.gear is None else rail_of(box.gear, box.p.n_gears).sleeve
        self.stage = 'declutch' if self.p.operates_clutch else 'pull'

    def inputs(self, box: Gearbox) -> Tuple[float, float, float]:
        """Return the actuator's (shift force, select force, clutch) for the next step."""
        if self.stage == 'idle':
            return 0.0, 0.0, 1.0
        p, sel = self.p, box.p.selector
        age = box.t - self.t_stage
        ramp = min(age * p.force_rate_n_per_s, p.shift_force_n)
        force = select = 0.0
        plane = self._target_plane(box)
        hold = sel.centring_stiffness_n_per_m * box.selector.plane_m(plane)
        if self.stage == 'pull':
            force = -self._sign(box, box.active) * ramp if box.phase != 'neutral' else 0.0
            if self._src_plane is not None:
                select = sel.centring_stiffness_n_per_m * box.selector.plane_m(self._src_plane)
        elif self.stage == 'select':
            error = box.selector.plane_m(plane) - box.selector.position_m
            select = hold + math.copysign(p.select_force_n, error) \
                if abs(error) > 0.25 * sel.band_m else hold
        elif self.stage in ('push', 'back'):
            sign = self._sign(box, self.target if self.stage == 'push' else box.active)
            force = (sign if self.stage == 'push' else -sign) * ramp
            select = hold
        return force, select, self._clutch(age)

    def advance(self, box: Gearbox, reports: List[dict]) -> List[Tuple[str, Optional[int]]]:
        """
        Move to the next stage when this one is done (after a step).

        :param reports: the reports the step made (a clash sends the sleeve back).
        :return: the shifts to end now, as (outcome, to_gear) for ``Gearbox.close_shift``.
        """
        closes: List[Tuple[str, Optional[int]]] = []
        if self.stage == 'idle':
            return closes
        age = box.t - self.t_stage
        if any(r.get('outcome') == 'clash' for r in reports) and self.stage == 'push':
            return self._go('back', box)
        if self.stage == 'back' and age > self.p.timeout_s:
            return self._go('release', box)     # the sleeve does not come back: let go
        if self.stage not in ('release', 'back') and box.t - self.t_start > self.p.timeout_s:
            outcome = 'pull_out_blocked' if box.phase in ('engaged', 'pull_out') else \
                'sync_timeout' if box.phase == 'engaging' else 'timeout'
            closes.append((outcome, self.target))
            # A sleeve left between neutral and the gear is pulled back to neutral.
            self._go('back' if box.phase in ('engaging', 'clash') else 'release', box)
            return closes
        nxt = self._next(box, age)
        if nxt == 'release' and self.target is None and self.stage == 'pull':
            closes.append(('neutral', None))
        if nxt is not None:
            self._go(nxt, box)
        return closes

    def _next(self, box: Gearbox, age: float) -> Optional[str]:
        p = self.p
        if self.stage == 'declutch' and age >= p.clutch_time_s:
            return 'pull'
        if self.stage == 'pull' and box.phase == 'neutral':
            if self.target is None:
                return 'release'
            same = box.selector.selected() == self._target_plane(box)
            return 'push' if same else 'select'
        if self.stage == 'select' and box.selector.selected() == self._target_plane(box) \
                and abs(box.selector.velocity_m_s) < 0.05:
            return 'push'
        if self.stage == 'push' and box.phase == 'engaged':
            return 'release'
        if self.stage == 'back' and box.phase == 'neutral':
            return 'release'
        if self.stage == 'release' and age >= p.clutch_time_s + p.settle_s:
            return 'idle'
        return None

    def _go(self, stage: str, box: Gearbox) -> list:
        self.stage, self.t_stage = stage, box.t
        return []

    def _clutch(self, age: float) -> float:
        if not self.p.operates_clutch:
            return 1.0
        fade = min(age / self.p.clutch_time_s, 1.0) if self.p.clutch_time_s > 0 else 1.0
        if self.stage == 'declutch':
            return self._clutch0 * (1.0 - fade)
        if self.stage == 'release':
            return fade
        return 0.0

    def _target_plane(self, box: Gearbox) -> int:
        if self.target is None:
            return box.p.selector.neutral_plane
        return rail_of(self.target, box.p.n_gears).sleeve

    @staticmethod
    def _sign(box: Gearbox, gear: Optional[int]) -> float:
        return rail_of(gear, box.p.n_gears).sign if gear is not None else 0.0
