"""
Sensors on the twin's ``joint_states``: white noise, encoder quantization, latency.

A pure, seeded and deterministic model of what a rig's instruments would report:

- ``speed_noise_rad_s``: white noise (standard deviation) on the speeds of the four
  rotating joints (``clutch_gear``, ``synchro_ring``, ``output_shaft``, ``driveline``);
- ``position_noise_m``: white noise on the sleeve position;
- ``force_noise_n``: white noise on the sleeve effort (the axial force); the torque
  efforts of the rotating joints are reported as they are;
- ``encoder_pulses_per_rev`` (0 = off): each rotating joint has an encoder of that many
  counts per revolution; angles are reported in whole counts (the ring's relative to the
  hub: its count minus the hub's), speeds are the count difference over the interval
  since the previous sample (resolution ``2*pi / (N * interval)``); the first sample of
  a model (after a reset) has no earlier count and carries the true speed;
- ``latency_s``: a sample is published this long after it was measured (the newest
  measurement at least ``latency_s`` old; before there is one, the first).

The noise of a sample is a function of ``seed``, the measurement stamp [ns] and the
channel alone (a counter-based generator: splitmix64 and Box-Muller), so re-simulation
applies the same sensors to the re-simulated truth and gets the same values, whatever
was or was not recorded in between.
"""

from collections import deque
from dataclasses import asdict, dataclass, fields
import math
from typing import Any, Deque, Dict, List, Mapping, Optional, Sequence, Tuple

from synchro_ros.errors import ConfigError

PREFIX = 'sensors.'
# name -> (default, unit, lo, hi, description): the one table of the sensor parameters.
SENSOR_PARAMS: Dict[str, Tuple[Any, str, Optional[float], Optional[float], str]] = {
    'enabled': (False, '-', None, None, 'joint_states carries sensed values (noise, '
                'encoder, latency) instead of the model state'),
    'speed_noise_rad_s': (0.0, 'rad/s', 0.0, 1000.0, 'white noise (std dev) on the speeds'),
    'position_noise_m': (0.0, 'm', 0.0, 0.1, 'white noise (std dev) on the sleeve position'),
    'force_noise_n': (0.0, 'N', 0.0, 1e5, 'white noise (std dev) on the sleeve force'),
    'encoder_pulses_per_rev': (0, '-', 0, 10 ** 7, 'encoder counts per revolution '
                               '(angle and speed quantization); 0 = off'),
    'latency_s': (0.0, 's', 0.0, 1.0, 'delay between measurement and publication'),
    'seed': (0, '-', 0, 2 ** 31 - 1, 'seed of the sensor noise'),
}
ROTATING = (0, 1, 3, 4)       # JOINT_NAMES indices of the rotating joints
SLEEVE = 2
HUB = 3                       # the ring's angle is relative to the hub (output shaft)
_MASK = (1 << 64) - 1
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class SensorParams:
    """The ``sensors.*`` parameters, validated (ranges in :data:`SENSOR_PARAMS`)."""

    enabled: bool = False
    speed_noise_rad_s: float = 0.0
    position_noise_m: float = 0.0
    force_noise_n: float = 0.0
    encoder_pulses_per_rev: int = 0
    latency_s: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for f in fields(self):
            reason = check_value(PREFIX + f.name, getattr(self, f.name))
            if reason:
                raise ConfigError(reason)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> 'SensorParams':
        """
        Build from ``sensors.<name>`` keys (others ignored; missing ones default).

        :raises ConfigError: naming the first invalid value.
        """
        return cls(**{f.name: values[PREFIX + f.name] for f in fields(cls)
                      if PREFIX + f.name in values})

    def to_mapping(self) -> Dict[str, Any]:
        """Return ``sensors.<name>`` -> value."""
        return {PREFIX + k: v for k, v in asdict(self).items()}


def check_value(name: str, value: Any) -> Optional[str]:
    """
    Check one ``sensors.*`` value against its type and range.

    :return: None if valid, else a reason naming parameter, range and value.
    """
    default, unit, lo, hi, _ = SENSOR_PARAMS[name[len(PREFIX):]]
    if isinstance(default, bool):
        return None if isinstance(value, bool) else f'{name} = {value!r} is not true/false'
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value) or not lo <= value <= hi or \
            (isinstance(default, int) and not float(value).is_integer()):
        kind = 'an integer ' if isinstance(default, int) else ''
        return f'{name} = {value!r} is not {kind}in range [{lo}, {hi}] {unit}'.replace(' -', '')
    return None


def _splitmix(x: int) -> int:
    x = (x + 0x9E3779B97F4A7C15) & _MASK
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _MASK
    return x ^ (x >> 31)


def gaussian(seed: int, stamp_ns: int, channel: int) -> float:
    """Return a standard normal number that depends only on its three arguments."""
    key = _splitmix(_splitmix(seed) ^ (stamp_ns & _MASK)) ^ (channel * 0xD1B54A32D192ED03)
    a, b = _splitmix(key), _splitmix(key ^ 0xA5A5A5A5A5A5A5A5)
    u1 = ((a >> 11) + 1) * 2.0 ** -53          # (0, 1]
    u2 = (b >> 11) * 2.0 ** -53
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(_TWO_PI * u2)


Arrays = Tuple[List[float], List[float], List[float]]


class JointSensors:
    """
    The sensors of one model run (a fresh one at every reset); see the module text.

    :param params: the sensor parameters (``enabled`` is not consulted here).
    """

    def __init__(self, params: SensorParams) -> None:
        self.params = params
        n = params.encoder_pulses_per_rev
        self._quantum = _TWO_PI / n if n else 0.0
        self._latency_ns = round(params.latency_s * 1e9)
        self._last: Optional[Tuple[int, List[int]]] = None    # stamp, counts
        self._queue: Deque[Tuple[int, Arrays]] = deque()

    def sense(self, stamp_ns: int, position: Sequence[float], velocity: Sequence[float],
              effort: Sequence[float]) -> Arrays:
        """
        Measure the true joint arrays at ``stamp_ns``; return what is published then.

        :param stamp_ns: the sample's stamp [ns] (strictly increasing).
        :param position: true positions, JOINT_NAMES order (ring relative to the hub).
        :param velocity: true velocities.
        :param effort: true efforts.
        :return: the published positions, velocities and efforts.
        """
        measured = self._measure(stamp_ns, list(position), list(velocity), list(effort))
        queue = self._queue
        queue.append((stamp_ns, measured))
        due = stamp_ns - self._latency_ns
        while len(queue) > 1 and queue[1][0] <= due:
            queue.popleft()
        return queue[0][1]

    def _measure(self, stamp_ns: int, pos: List[float], vel: List[float],
                 eff: List[float]) -> Arrays:
        p = self.params
        if self._quantum:
            self._encode(stamp_ns, pos, vel)
        if p.speed_noise_rad_s:
            for i in ROTATING:
                vel[i] += p.speed_noise_rad_s * gaussian(p.seed, stamp_ns, i)
        if p.position_noise_m:
            pos[SLEEVE] += p.position_noise_m * gaussian(p.seed, stamp_ns, 5)
        if p.force_noise_n:
            eff[SLEEVE] += p.force_noise_n * gaussian(p.seed, stamp_ns, 6)
        return pos, vel, eff

    def _encode(self, stamp_ns: int, pos: List[float], vel: List[float]) -> None:
        q = self._quantum
        absolute = [pos[0], pos[1] + pos[HUB], 0.0, pos[3], pos[4]]
        counts = [math.floor(absolute[i] / q) if i != SLEEVE else 0 for i in range(5)]
        last, self._last = self._last, (stamp_ns, counts)
        for i in ROTATING:
            pos[i] = counts[i] * q
            if last is not None and stamp_ns > last[0]:
                vel[i] = (counts[i] - last[1][i]) * q / ((stamp_ns - last[0]) * 1e-9)
        pos[1] = (counts[1] - counts[HUB]) * q
