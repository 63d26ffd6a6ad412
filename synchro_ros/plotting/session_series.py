"""
Shift-diagram data from an MCAP session of the twin (no ROS needed).

Reads ``<ns>/joint_states`` (sleeve position and effort = axial force, clutch_gear and
output_shaft velocity, clutch_gear effort = cone torque), ``<ns>/shift_force`` (knob
force, held between commands), ``<ns>/phase`` and ``<ns>/shift_report``, decoded by
:mod:`synchro_ros.io.cdr` (either byte order). Times are the joint states'
``header.stamp``, from the first one in the shift; phase changes, which carry no stamp, are placed
by their log time on that time base. The twin publishes no ring temperature, so that
panel stays empty.
"""

from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from synchro_ros.errors import ConfigError
from synchro_ros.io import cdr
from synchro_ros.io.session_reader import decode_diagnostic_status, iter_messages
from synchro_ros.plotting.diagram import build, DiagramData, phase_spans

SETTLE_S = 0.05   # shown after the shift report
LEAD_S = 0.02     # shown before the first free fly


@dataclass(frozen=True)
class JointSample:
    """One decoded sensor_msgs/msg/JointState."""

    stamp_ns: int
    name: List[str]
    position: List[float]
    velocity: List[float]
    effort: List[float]


def decode_joint_state(data: bytes) -> JointSample:
    """
    Decode CDR bytes of sensor_msgs/msg/JointState.

    :raises SessionFileError: for truncated bytes
    """
    stamp_ns, names, position, velocity, effort = cdr.decode_joint_state(data)
    return JointSample(stamp_ns, names, position, velocity, effort)


def _value(text: str) -> Any:
    if text == '':
        return None
    if text in ('true', 'false'):
        return text == 'true'
    try:
        return float(text)
    except ValueError:
        return text


def _prefix(topics: List[str], namespace: Optional[str]) -> str:
    if namespace is not None:
        ns = namespace.strip('/')
        return f'/{ns}' if ns else ''
    found = sorted(t[:-len('/joint_states')] for t in topics if t.endswith('/joint_states'))
    if len(found) == 1:
        return found[0]
    if not found:
        raise ConfigError('the session has no joint_states topic')
    raise ConfigError(f'the session holds several twins ({", ".join(f or "/" for f in found)})'
                      '; choose one with --namespace')


def _messages(path: str, namespace: Optional[str]) -> Dict[str, List[Tuple[int, bytes]]]:
    all_topics = sorted({m.topic for m in iter_messages(path)})
    prefix = _prefix(all_topics, namespace)
    wanted = {f'{prefix}/{name}': name
              for name in ('joint_states', 'phase', 'shift_report', 'shift_force')}
    out: Dict[str, List[Tuple[int, bytes]]] = {name: [] for name in wanted.values()}
    for msg in iter_messages(path, topics=[t for t in wanted if t in all_topics]):
        out[wanted[msg.topic]].append((msg.log_time_ns, msg.data))
    if not out['joint_states']:
        raise ConfigError(f'{path}: no messages on {prefix}/joint_states')
    return out


def _window(reports: List[int], phases: List[Tuple[int, str]], shift: int
            ) -> Tuple[Optional[int], Optional[int]]:
    """Return the log-time window [ns] of shift number ``shift`` (1-based)."""
    if not reports:
        if shift != 1:
            raise ConfigError(f'--shift {shift}: the session holds no shift report')
        return None, None
    if not 1 <= shift <= len(reports):
        raise ConfigError(f'--shift {shift}: the session holds {len(reports)} shift(s)')
    end = reports[shift - 1]
    before = reports[shift - 2] if shift > 1 else -1
    starts = [t for t, name in phases if name == 'first_free_fly' and before < t <= end]
    start = starts[0] - int(LEAD_S * 1e9) if starts else max(before, 0)
    return max(start, before), end + int(SETTLE_S * 1e9)


def from_session(path: str, namespace: Optional[str] = None, shift: int = 1) -> DiagramData:
    """
    Return the diagram data of shift number ``shift`` (1-based) of an MCAP session.

    :raises ConfigError: for a missing topic, namespace or shift
    :raises SessionFileError: if the file cannot be read
    """
    msgs = _messages(path, namespace)
    phases = [(t, cdr.decode_string(d)) for t, d in msgs['phase']]
    reports = [(t, decode_diagnostic_status(d)) for t, d in msgs['shift_report']]
    lo, hi = _window([t for t, _ in reports], phases, shift)
    joints = [(t, decode_joint_state(d)) for t, d in msgs['joint_states']
              if (lo is None or lo <= t <= hi)]
    if not joints:
        raise ConfigError(f'{path}: no joint states in shift {shift}')
    log = np.array([t for t, _ in joints], dtype=float)
    # Relative to the first stamp in integers: a ROS-time stamp (1.8e9 s) as a float
    # keeps only about 0.2 us.
    stamp = np.array([(j.stamp_ns - joints[0][1].stamp_ns) * 1e-9 for _, j in joints])
    columns = _joint_columns([j for _, j in joints])
    columns['knob_force_n'] = _held([(t, cdr.decode_float64(d)) for t, d in msgs['shift_force']],
                                    log)
    names = _phase_at(phases, log)
    report = None
    if reports:
        report = {k: _value(v) for k, v in reports[shift - 1][1].values}
    note = _add_resimulated(path, [j.stamp_ns for _, j in joints], columns)
    data = build(stamp, columns, phase_spans(stamp, names), _title(path, shift), report)
    data.notes.append(note)
    return data


def _add_resimulated(path: str, stamps_ns: List[int], columns: Dict[str, np.ndarray]) -> str:
    """Fill ring temperature and the applied knob force from a re-simulation, if possible."""
    from synchro_ros.errors import SynchroError
    from synchro_ros.io import resimulate
    try:
        rows = resimulate.states_at_stamps(path, stamps_ns)
    except SynchroError:
        return ('session: ring temperature is not published; knob force = shift_force '
                'commands held; time = joint_states stamp')
    columns['ring_temperature_k'] = np.array(
        [r.value('ring_temperature_k') if r else np.nan for r in rows])
    columns['knob_force_n'] = np.array(
        [r.forces['knob_force_n'] if r else np.nan for r in rows])
    return ('session: ring temperature and knob force from re-simulating the recorded '
            'steps; time = joint_states stamp')


def _title(path: str, shift: int) -> str:
    return f'{path.rsplit("/", 1)[-1]} shift {shift}'


def _joint_columns(samples: List[JointSample]) -> Dict[str, np.ndarray]:
    def series(joint: str, field_: str) -> np.ndarray:
        out = np.full(len(samples), np.nan)
        for i, s in enumerate(samples):
            values = getattr(s, field_)
            if joint in s.name and s.name.index(joint) < len(values):
                out[i] = values[s.name.index(joint)]
        return out
    return {
        'sleeve_position_m': series('sleeve', 'position'),
        'sleeve_force_n': series('sleeve', 'effort'),
        'clutch_gear_speed_rad_s': series('clutch_gear', 'velocity'),
        'output_speed_rad_s': series('output_shaft', 'velocity'),
        'cone_torque_nm': series('clutch_gear', 'effort'),
    }


def _held(commands: List[Tuple[int, float]], log: np.ndarray) -> np.ndarray:
    """Return the last command at or before each log time (0 before the first)."""
    if not commands:
        return np.full(log.shape, np.nan)
    times = np.array([t for t, _ in commands], dtype=float)
    values = np.array([0.0] + [v for _, v in commands])
    return values[np.searchsorted(times, log, side='right')]


def _phase_at(phases: List[Tuple[int, str]], log: np.ndarray) -> List[str]:
    """Return the phase in force at each log time (``neutral`` before the first)."""
    times = np.array([t for t, _ in phases], dtype=float)
    names = ['neutral'] + [n for _, n in phases]
    return [names[i] for i in np.searchsorted(times, log, side='right')]
