"""
Requests to the live gearbox, checked and counted, free of rclpy.

``gear_request`` (a gear or ``N``), ``lever_force`` (the driver's hand at the knob)
and ``clutch`` (0 open ... 1 closed).  A bad request is refused with a reason, counted
under its kind and never applied.
"""

from dataclasses import dataclass, field
import math
from typing import Dict, Optional, Tuple

from synchro_ros.errors import ConfigError
from synchro_ros.io.gearbox_twin_session import parse_gear
from synchro_ros.model.gearbox import Gearbox
from synchro_ros.model.gearbox_actuator import ShiftActuator

REJECTIONS = ('unknown_gear', 'while_shifting', 'already_in_gear', 'model_failed',
              'non_finite', 'out_of_range')


@dataclass
class GearboxRequests:
    """
    The requests in force and the refusals.

    :param max_lever_force_n: largest accepted abs(lever_force.x) and abs(.y) [N].
    :param timeout_s: a lever force older than this falls back to zero; 0 = never.
    """

    max_lever_force_n: float = 1000.0
    timeout_s: float = 0.5
    received: int = 0
    rejected: Dict[str, int] = field(default_factory=lambda: dict.fromkeys(REJECTIONS, 0))
    last_rejection: str = ''
    lever_timeouts: int = 0
    lever_n: Tuple[float, float] = (0.0, 0.0)
    clutch: float = 1.0
    _lever_at: Optional[float] = None

    @property
    def rejected_total(self) -> int:
        """Return the number of refused requests."""
        return sum(self.rejected.values())

    def _refuse(self, kind: str, reason: str) -> str:
        self.rejected[kind] += 1
        self.last_rejection = reason
        return reason

    def gear(self, text: str, box: Gearbox, actuator: ShiftActuator) -> Tuple[str, bool]:
        """
        Take a ``gear_request``; start the actuator if it is acceptable.

        :return: (reason, accepted): the reason of a refusal, or what was started.
        """
        self.received += 1
        try:
            target = parse_gear(text, box.p.n_gears)
        except ConfigError as err:
            return self._refuse('unknown_gear', f'gear_request refused: {err}'), False
        label = 'N' if target is None else str(target)
        if box.status != 'running':
            return self._refuse('model_failed', f'gear_request {label} refused: the model '
                                'failed (call ~/reset)'), False
        # Under way: the actuator's shift, or the driver's hand moving the sleeve. A sleeve
        # left off neutral with nobody on the knob (after a failed shift) is taken over.
        if actuator.busy or (box.gear_label == 'shifting' and self.lever_n != (0.0, 0.0)):
            return self._refuse('while_shifting', f'gear_request {label} refused: a shift '
                                f'is under way ({box.phase})'), False
        if box.gear_label == label:
            return self._refuse('already_in_gear', f'gear_request {label} refused: '
                                f'already in {label}'), False
        actuator.request(box, target)
        return f'shifting {box.gear_label} -> {label}', True

    def lever(self, x: float, y: float, z: float, wall_s: float) -> Optional[str]:
        """Take a ``lever_force``; return the reason of a refusal, None if taken."""
        self.received += 1
        if not all(math.isfinite(v) for v in (x, y, z)):
            return self._refuse('non_finite', f'lever_force ({x!r}, {y!r}, {z!r}) refused: '
                                'not finite')
        limit = self.max_lever_force_n
        if abs(x) > limit or abs(y) > limit:
            return self._refuse('out_of_range', f'lever_force ({x!r}, {y!r}) N refused: '
                                f'limit +-{limit:g} N')
        self.lever_n, self._lever_at = (float(x), float(y)), wall_s
        return None

    def clutch_pedal(self, value: float) -> Optional[str]:
        """Take a ``clutch`` value; return the reason of a refusal, None if taken."""
        self.received += 1
        if not math.isfinite(value):
            return self._refuse('non_finite', f'clutch {value!r} refused: not finite')
        if not 0.0 <= value <= 1.0:
            return self._refuse('out_of_range', f'clutch {value!r} refused: outside '
                                '[0, 1] (0 open, 1 closed)')
        self.clutch = float(value)
        return None

    def current_lever(self, wall_s: float) -> Tuple[float, float]:
        """Return the lever force in force at ``wall_s``, zeroing a stale one."""
        if self.timeout_s > 0.0 and self._lever_at is not None and \
                wall_s - self._lever_at > self.timeout_s:
            self.lever_n, self._lever_at = (0.0, 0.0), None
            self.lever_timeouts += 1
        return self.lever_n

    def clear(self) -> None:
        """Drop the held lever force and close the clutch (at reset)."""
        self.lever_n, self._lever_at, self.clutch = (0.0, 0.0), None, 1.0
