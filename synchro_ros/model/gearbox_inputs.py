"""What a gearbox step takes (the driver's or actuator's inputs) and what it returns."""

from dataclasses import dataclass, field
import math
from typing import List

from synchro_ros.errors import ConfigError


@dataclass(frozen=True)
class GearboxInputs:
    """Driver (or actuator) inputs of one step."""

    shift_force_n: float = 0.0    # knob, shift axis: + forward (odd gears), - back
    select_force_n: float = 0.0   # knob, select axis: + towards the higher planes
    clutch: float = 1.0           # 0 open ... 1 closed
    throttle_nm: float = 0.0      # engine torque demand on top of the governor


@dataclass
class GearboxStep:
    """What one step returns: time, phase, gear label, events and finished shift reports."""

    time_s: float
    phase: str
    gear: str
    events: List[tuple] = field(default_factory=list)     # (time_s, text)
    reports: List[dict] = field(default_factory=list)
    status: str = 'running'
    message: str = ''


def check_inputs(u: GearboxInputs) -> None:
    """Refuse non-finite inputs and a clutch outside [0, 1] (ConfigError)."""
    for name in ('shift_force_n', 'select_force_n', 'clutch', 'throttle_nm'):
        value = getattr(u, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                not math.isfinite(value):
            raise ConfigError(f'gearbox input {name} = {value!r} is not a finite number')
    if not 0.0 <= u.clutch <= 1.0:
        raise ConfigError(f'gearbox input clutch = {u.clutch!r} is out of range [0, 1]')
