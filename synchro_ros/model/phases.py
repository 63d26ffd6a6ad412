"""The phases of a shift: one IntEnum, one table of names and descriptions."""

from enum import IntEnum
from typing import Dict, Tuple


class Phase(IntEnum):
    """Phase of the synchronizer (a state of the hybrid model, not a time slice)."""

    NEUTRAL = 0
    FIRST_FREE_FLY = 1
    PRESYNC = 2
    SYNCHRONIZATION = 3
    RING_UNBLOCKING = 4
    SECOND_FREE_FLY = 5
    SECOND_BUMP_START = 6
    GEAR_TURNING = 7
    LAST_FREE_FLY = 8
    ENGAGED = 9
    CLASH = 10

    @property
    def public_name(self) -> str:
        """Return the name published on the ``phase`` topic."""
        return PHASE_TABLE[self][0]

    @classmethod
    def from_name(cls, name: str) -> 'Phase':
        """
        Return the phase with this public name.

        :raises KeyError: for an unknown name
        """
        return _BY_NAME[name]


PHASE_TABLE: Dict[Phase, Tuple[str, str]] = {
    Phase.NEUTRAL: ('neutral', 'sleeve at rest, detent seated'),
    Phase.FIRST_FREE_FLY: ('first_free_fly', 'sleeve and struts push the ring across its gap '
                           '(also the return to neutral after a pull-back)'),
    Phase.PRESYNC: ('presync', 'strut force loads the cone, ring turns to its index position, '
                    'detent releases'),
    Phase.SYNCHRONIZATION: ('synchronization', 'sleeve blocked on the ring chamfers, full force '
                            'on the cone'),
    Phase.RING_UNBLOCKING: ('ring_unblocking', 'index torque turns the locked ring and gear back, '
                            'sleeve passes the ring teeth'),
    Phase.SECOND_FREE_FLY: ('second_free_fly',
                            'cone unloaded, sleeve travels to the dog chamfers'),
    Phase.SECOND_BUMP_START: ('second_bump_start', 'sleeve chamfers reach the dog chamfers'),
    Phase.GEAR_TURNING: ('gear_turning', 'sleeve turns the clutch gear into the tooth gaps'),
    Phase.LAST_FREE_FLY: ('last_free_fly', 'sleeve slides to its end stop'),
    Phase.ENGAGED: ('engaged', 'gear locked to the hub through the dog teeth'),
    Phase.CLASH: ('clash', 'the shift failed: unblocked or dog contact while slipping'),
}

_BY_NAME = {name: phase for phase, (name, _) in PHASE_TABLE.items()}

PHASE_NAMES = tuple(PHASE_TABLE[p][0] for p in Phase)

# Phases in which a shift is under way (its report is pending).
SHIFTING = frozenset(Phase(i) for i in range(1, 9))
