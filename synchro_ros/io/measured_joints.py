"""
Measured ``sensor_msgs/JointState`` for shadow mode: decoded, mapped, validated.

A peer's message is taken apart from its CDR bytes (:func:`synchro_ros.io.cdr
.decode_joint_state`) and checked before the model sees it. Joints are found by name:
ours (``clutch_gear``, ``sleeve``, ``output_shaft``) unless a mapping renames them
(``OURS=THEIRS``). A message is refused, and counted by its reason, when its bytes do
not decode (``malformed``), when a needed joint is missing or its arrays do not have
one entry per name (``joints``), when a needed value is not finite (``non_finite``)
or beyond what a synchronizer does (``out_of_range``: a speed over the model's limit,
the sleeve beyond 1 m, a force over 1 MN), or when its stamp is not later than the
last one taken (``time_backwards``).
"""

import math
from typing import Dict, Mapping, Optional, Sequence, Tuple

from synchro_ros.errors import ConfigError, SessionFileError
from synchro_ros.io import cdr
from synchro_ros.model.state import MAX_SPEED_RAD_S

NEEDED = ('clutch_gear', 'sleeve', 'output_shaft')
REASONS = ('malformed', 'joints', 'non_finite', 'out_of_range', 'time_backwards')
MAX_POSITION_M = 1.0          # a sleeve position beyond is no synchronizer's
MAX_FORCE_N = 1e6
# (t_s, gear speed, output speed, sleeve position, sleeve force, cone torque (NaN: none))
Measured = Tuple[float, float, float, float, float, float]


class Refused(Exception):
    """A measured message the shadow does not take; ``reason`` is one of ``REASONS``."""

    def __init__(self, reason: str, text: str) -> None:
        super().__init__(text)
        self.reason = reason


def parse_mapping(entries: Sequence[str]) -> Dict[str, str]:
    """
    Return our joint name -> measured joint name from ``OURS=THEIRS`` entries.

    :param entries: e.g. ``['clutch_gear=input_gear', 'sleeve=fork']``; others keep ours.
    :raises ConfigError: for an entry that is not ``OURS=THEIRS`` with one of our joints.
    """
    out = {name: name for name in NEEDED}
    for entry in entries:
        ours, sep, theirs = entry.partition('=')
        if not sep or ours.strip() not in NEEDED or not theirs.strip():
            raise ConfigError(f'shadow.joint_map entry {entry!r} is not OURS=THEIRS with OURS '
                              f'one of {", ".join(NEEDED)}')
        out[ours.strip()] = theirs.strip()
    return out


class MeasuredJoints:
    """
    Decode and validate measured joint states.

    :param mapping: our joint name -> the measured message's name (:func:`parse_mapping`).
    :param need_force: the sleeve effort is required (no separate force topic).
    """

    def __init__(self, mapping: Mapping[str, str], need_force: bool = True) -> None:
        self.mapping = dict(mapping)
        self.need_force = need_force
        self.refused: Dict[str, int] = dict.fromkeys(REASONS, 0)
        self.taken = 0
        self.last_refusal = ''
        self._last_ns: Optional[int] = None
        self._index: Dict[Tuple[str, ...], Tuple[int, int, int]] = {}

    def _indices(self, names: Sequence[str]) -> Tuple[int, int, int]:
        key = tuple(names)
        found = self._index.get(key)
        if found is None:
            where = {n: i for i, n in enumerate(names)}
            missing = [self.mapping[j] for j in NEEDED if self.mapping[j] not in where]
            if missing:
                raise Refused('joints', f'joint(s) {", ".join(missing)} missing')
            found = tuple(where[self.mapping[j]] for j in NEEDED)
            if len(self._index) < 16:
                self._index[key] = found
        return found

    def take(self, data: bytes) -> Optional[Measured]:
        """
        Return the sample of one message, or None when it is refused (counted).

        :param data: the CDR bytes of a ``sensor_msgs/msg/JointState``.
        """
        try:
            sample = self._parse(data)
        except Refused as refusal:
            self.refused[refusal.reason] += 1
            self.last_refusal = f'{refusal.reason}: {refusal}'
            return None
        self.taken += 1
        return sample

    def _parse(self, data: bytes) -> Measured:
        try:
            stamp, names, pos, vel, eff = cdr.decode_joint_state(data)
        except SessionFileError as err:
            raise Refused('malformed', str(err)) from None
        n = len(names)
        if len(pos) != n or len(vel) != n or (eff and len(eff) != n):
            raise Refused('joints', f'{n} names with {len(pos)} positions, {len(vel)} '
                                    f'velocities and {len(eff)} efforts')
        gear, sleeve, out = self._indices(names)
        if self.need_force and not eff:
            raise Refused('joints', 'no efforts (the sleeve force is needed)')
        force = eff[sleeve] if eff else math.nan
        torque = eff[gear] if eff else math.nan
        values = (vel[gear], vel[out], pos[sleeve]) + ((force,) if self.need_force else ())
        if not all(math.isfinite(v) for v in values):
            raise Refused('non_finite', 'a needed value is not finite')
        if max(abs(vel[gear]), abs(vel[out])) > MAX_SPEED_RAD_S or \
                abs(pos[sleeve]) > MAX_POSITION_M or \
                (self.need_force and abs(force) > MAX_FORCE_N):
            raise Refused('out_of_range', f'a speed beyond {MAX_SPEED_RAD_S:g} rad/s, the '
                                          f'sleeve beyond {MAX_POSITION_M:g} m or its force '
                                          f'beyond {MAX_FORCE_N:g} N')
        if not math.isfinite(torque) or abs(torque) > MAX_FORCE_N:
            torque = math.nan             # no usable cone torque in this sample
        if self._last_ns is not None and stamp <= self._last_ns:
            raise Refused('time_backwards', f'stamp {stamp * 1e-9:.6f} s is not after '
                                            f'{self._last_ns * 1e-9:.6f} s')
        self._last_ns = stamp
        return (stamp * 1e-9, vel[gear], vel[out], pos[sleeve], force, torque)
