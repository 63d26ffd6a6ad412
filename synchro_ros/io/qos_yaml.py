"""
Channel metadata ``offered_qos_profiles``: the YAML text rosbag2 (Jazzy) writes.

Jazzy (metadata version 9) writes policy names (``keep_last``, ``reliable``,
``transient_local``, ``automatic``) and durations as ``sec``/``nsec``; an infinite
duration is ``sec: 9223372036, nsec: 854775807``. Older writers used integers, and
Foxy-era RMWs reported other "infinite" values; :func:`from_yaml` reads all of them.
"""

from dataclasses import dataclass
from typing import List, Sequence

from synchro_ros.errors import ConfigError
import yaml

DURATION_INFINITE_NS = 0x7FFFFFFFFFFFFFFF
_NS_PER_S = 1_000_000_000

# Integer encodings of metadata versions <= 8 (the rmw enum values).
_HISTORY = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
_RELIABILITY = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                4: 'best_available'}
_DURABILITY = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
               4: 'best_available'}
_LIVELINESS = {0: 'system_default', 1: 'automatic', 2: 'manual_by_node', 3: 'manual_by_topic',
               4: 'unknown', 5: 'best_available'}
# "Infinite" as Foxy-era RMWs reported it, read as infinite (rosbag2 does the same).
_FOXY_INFINITE = {(0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF),
                  (DURATION_INFINITE_NS // _NS_PER_S, DURATION_INFINITE_NS % _NS_PER_S)}


@dataclass(frozen=True)
class QosProfile:
    """
    One offered QoS profile, with policy names as rmw spells them.

    Durations are integer nanoseconds; :data:`DURATION_INFINITE_NS` is infinite.
    """

    history: str = 'keep_last'
    depth: int = 0
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline_ns: int = DURATION_INFINITE_NS
    lifespan_ns: int = DURATION_INFINITE_NS
    liveliness: str = 'automatic'
    liveliness_lease_duration_ns: int = DURATION_INFINITE_NS
    avoid_ros_namespace_conventions: bool = False


def _duration_lines(key: str, duration_ns: int) -> List[str]:
    sec, nsec = divmod(int(duration_ns), _NS_PER_S)
    return [f'  {key}:', f'    sec: {sec}', f'    nsec: {nsec}']


def to_yaml(profiles: Sequence[QosProfile]) -> str:
    """
    Return the ``offered_qos_profiles`` text of a list of profiles.

    The layout is yaml-cpp's ``Dump`` of rosbag2's node: block sequence, two-space
    indent, no trailing newline; an empty list is ``[]``.

    :param profiles: the offered profiles, one per publisher.
    :return: the YAML text.
    """
    if not profiles:
        return '[]'
    lines: List[str] = []
    for p in profiles:
        lines.append(f'- history: {p.history}')
        lines.append(f'  depth: {int(p.depth)}')
        lines.append(f'  reliability: {p.reliability}')
        lines.append(f'  durability: {p.durability}')
        lines.extend(_duration_lines('deadline', p.deadline_ns))
        lines.extend(_duration_lines('lifespan', p.lifespan_ns))
        lines.append(f'  liveliness: {p.liveliness}')
        lines.extend(_duration_lines('liveliness_lease_duration',
                                     p.liveliness_lease_duration_ns))
        avoid = 'true' if p.avoid_ros_namespace_conventions else 'false'
        lines.append(f'  avoid_ros_namespace_conventions: {avoid}')
    return '\n'.join(lines)


def _policy(value: object, table: dict, key: str) -> str:
    if isinstance(value, bool):
        raise ConfigError(f'offered_qos_profiles: {key} must be a name or an integer, '
                          f'got {value!r}')
    if isinstance(value, int):
        return table.get(value, 'unknown')
    if isinstance(value, str):
        return value
    raise ConfigError(f'offered_qos_profiles: bad {key}: {value!r}')


def _duration_ns(value: object, key: str) -> int:
    if value is None:
        return DURATION_INFINITE_NS
    try:
        sec, nsec = int(value['sec']), int(value['nsec'])
    except (TypeError, KeyError, ValueError) as exc:
        raise ConfigError(f'offered_qos_profiles: bad {key}: {value!r}') from exc
    if (sec, nsec) in _FOXY_INFINITE:
        return DURATION_INFINITE_NS
    return min(sec * _NS_PER_S + nsec, DURATION_INFINITE_NS)


def from_yaml(text: str) -> List[QosProfile]:
    """
    Parse ``offered_qos_profiles`` text written by any rosbag2 version.

    :param text: the metadata value (may be empty).
    :return: the profiles, possibly empty.
    :raises ConfigError: if the text is not a list of profiles.
    """
    if not text or not text.strip():
        return []
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f'offered_qos_profiles is not YAML: {exc}') from exc
    if data is None:
        return []
    if not isinstance(data, list) or not all(isinstance(d, dict) for d in data):
        raise ConfigError(f'offered_qos_profiles is not a list of profiles: {text[:80]!r}')
    return [
        QosProfile(
            history=_policy(d.get('history', 'keep_last'), _HISTORY, 'history'),
            depth=int(d.get('depth', 0)),
            reliability=_policy(d.get('reliability', 'reliable'), _RELIABILITY, 'reliability'),
            durability=_policy(d.get('durability', 'volatile'), _DURABILITY, 'durability'),
            deadline_ns=_duration_ns(d.get('deadline'), 'deadline'),
            lifespan_ns=_duration_ns(d.get('lifespan'), 'lifespan'),
            liveliness=_policy(d.get('liveliness', 'automatic'), _LIVELINESS, 'liveliness'),
            liveliness_lease_duration_ns=_duration_ns(
                d.get('liveliness_lease_duration'), 'liveliness_lease_duration'),
            avoid_ros_namespace_conventions=bool(d.get('avoid_ros_namespace_conventions',
                                                       False)),
        )
        for d in data
    ]
