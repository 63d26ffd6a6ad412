"""
Measured shifts for calibration: read sessions, map their names, cut out the shifts.

A session is any rosbag2 MCAP file with a ``sensor_msgs/msg/JointState`` topic and the
applied knob force. Ours need no mapping: the twin's ``joint_states`` (header stamps,
simulation time) and its ``applied_command`` channel (the knob force as the model took
it); the sensors of each ``model_config`` give the latency and whether speeds come
from encoder counts. Other files name their topic, joints and force in a map file
(:func:`load_map`); times are then log times unless the map says ``time: stamp``.

A shift starts where the knob force rises above ``force_threshold_n`` and ends where
it has stayed below it for ``RELEASE_S``; force without a synchronization (the slip
never falls below ``SYNC_END_FRACTION`` of its start) is not a shift. Its window
starts ``pre_s`` before (not before a reset or the previous shift, so the idle
deceleration shows the drag) and is fitted up to the end of synchronization: up to the
last sample before the slip (gear minus output speed) falls below
``SYNC_END_FRACTION`` of the slip at the window start (the lock-up itself, where the
cone torque turns within a sample, is left out).
"""

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

import numpy as np
from synchro_ros.errors import ConfigError, SessionFileError, short_repr
from synchro_ros.io import cdr, session_reader, twin_session
from synchro_ros.io.config import load_yaml

JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
FLOAT64_TYPE = 'std_msgs/msg/Float64'
SYNC_END_FRACTION = 0.1
MIN_SLIP_RAD_S = 5.0          # a shift with less slip at its start has nothing to fit
RELEASE_S = 0.02              # force below the threshold this long ends a shift
ROLES = ('clutch_gear', 'output_shaft', 'sleeve')
MAP_KEYS = {'joint_states_topic', 'joints', 'force_topic', 'force_joint', 'force_scale',
            'force_threshold_n', 'time', 'latency_s', 'encoder_speed', 'torque_measured',
            'pre_s'}


@dataclass(frozen=True)
class FitMap:
    """How to read a session (defaults: our own names; see docs/interfaces.md)."""

    joint_states_topic: str = ''          # '' = the one JointState topic
    joints: Tuple[Tuple[str, str], ...] = tuple((r, r) for r in ROLES)
    force_topic: str = ''                 # Float64 knob force; '' = ours (applied_command)
    force_joint: str = ''                 # or: the effort of this joint is the knob force
    force_scale: float = 1.0              # knob force [N] = scale * recorded value
    force_threshold_n: float = 5.0
    time: str = 'log'                     # 'log' or 'stamp' (foreign files)
    latency_s: float = 0.0
    encoder_speed: bool = False           # speeds are count differences (mean over a sample)
    torque_measured: bool = True          # clutch_gear effort = cone torque [N*m]
    pre_s: float = 0.3

    def joint(self, role: str) -> str:
        """Return the file's name of one of our joints ('' if not mapped)."""
        return dict(self.joints).get(role, '')


def load_map(path: Path) -> FitMap:
    """
    Read a map file (YAML); every key optional.

    :raises ConfigError: for an unreadable file, an unknown key or a bad value
    """
    doc = load_yaml(Path(path), 'map file') or {}
    where = f'map file {short_repr(str(path), 120)}'
    if not isinstance(doc, dict):
        raise ConfigError(f'{where} is not a mapping')
    unknown = sorted(set(map(str, doc)) - MAP_KEYS)
    if unknown:
        raise ConfigError(f'{where}: unknown key(s) {", ".join(unknown)} (known: '
                          f'{", ".join(sorted(MAP_KEYS))})')
    out: Dict[str, Any] = {}
    joints = doc.get('joints', {})
    if not isinstance(joints, dict) or not all(
            k in ROLES and isinstance(v, str) and v for k, v in joints.items()):
        raise ConfigError(f'{where}: joints must map {", ".join(ROLES)} to joint names, got '
                          f'{short_repr(joints)}')
    out['joints'] = tuple({**dict(FitMap.joints), **joints}.items())
    for key in ('joint_states_topic', 'force_topic', 'force_joint'):
        if key in doc:
            if not isinstance(doc[key], str):
                raise ConfigError(f'{where}: {key} must be a string')
            out[key] = doc[key]
    for key, lo, hi in (('force_scale', -1e6, 1e6), ('force_threshold_n', 0.0, 1e5),
                        ('latency_s', 0.0, 1.0), ('pre_s', 0.0, 10.0)):
        if key in doc:
            value = doc[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value) or not lo <= value <= hi or \
                    (key == 'force_scale' and value == 0):
                raise ConfigError(f'{where}: {key} = {short_repr(value)} is not in [{lo:g}, '
                                  f'{hi:g}]' + (' and not 0' if key == 'force_scale' else ''))
            out[key] = float(value)
    for key in ('encoder_speed', 'torque_measured'):
        if key in doc:
            if not isinstance(doc[key], bool):
                raise ConfigError(f'{where}: {key} must be true or false')
            out[key] = doc[key]
    if 'time' in doc:
        if doc['time'] not in ('log', 'stamp'):
            raise ConfigError(f'{where}: time must be log or stamp')
        out['time'] = doc['time']
    if out.get('force_topic') and out.get('force_joint'):
        raise ConfigError(f'{where}: give force_topic or force_joint, not both')
    return FitMap(**out)


@dataclass(frozen=True)
class MeasuredShift:
    """
    One shift as measured; times from the window start [s].

    ``gear_speed`` and ``output_speed`` [rad/s] always; ``sleeve_position`` [m] and
    ``gear_torque`` [N*m] where measured (else None). The model starts at t = 0: the
    first sample, or a reset before it (then ``t[0] > 0`` and ``force0_n`` is the knob
    force until the first sample). ``force_n[k]`` is the knob force from ``t[k]`` to
    ``t[k + 1]``. ``n_fit`` samples are fitted (up to sync end).
    """

    source: str
    t: np.ndarray
    gear_speed: np.ndarray
    output_speed: np.ndarray
    sleeve_position: Optional[np.ndarray]
    gear_torque: Optional[np.ndarray]
    force_n: np.ndarray
    n_fit: int
    encoder_speed: bool
    force0_n: float = 0.0


@dataclass
class _Series:
    """A session's samples on one time base [s]."""

    t: np.ndarray
    signals: Dict[str, np.ndarray]       # role.kind -> values
    force_t: np.ndarray                  # change times of the knob force
    force_n: np.ndarray
    resets: List[float]                  # times the model restarted (ours)
    latency_s: float
    encoder_speed: bool


def read_shifts(path: Path, fit_map: Optional[FitMap] = None) -> List[MeasuredShift]:
    """
    Return the shifts of one session.

    :raises SessionFileError: for a damaged file or one without what a fit needs
    """
    path = Path(path)
    fit_map = fit_map or FitMap()
    summary = session_reader.read_summary(path)
    series = _read_series(path, summary, fit_map)
    return _cut(series, fit_map, str(path))


def _pick_joint_topic(summary, fit_map: FitMap, path: Path) -> str:
    candidates = [t.topic for t in summary.topics if t.type_name == JOINT_STATE_TYPE]
    if fit_map.joint_states_topic:
        if fit_map.joint_states_topic not in candidates:
            raise SessionFileError(f'{path} has no JointState topic '
                                   f'{fit_map.joint_states_topic!r} (it has {candidates})')
        return fit_map.joint_states_topic
    if len(candidates) != 1:
        raise SessionFileError(f'{path} has {len(candidates)} JointState topics '
                               f'{candidates}: name one in the map file (joint_states_topic)')
    return candidates[0]


def _read_series(path: Path, summary, fit_map: FitMap) -> _Series:
    joint_topic = _pick_joint_topic(summary, fit_map, path)
    by_type = {t.topic: t.type_name for t in summary.topics}
    mapped_force = bool(fit_map.force_topic or fit_map.force_joint)
    own = [] if mapped_force else [
        t for t, ty in by_type.items()
        if t.endswith('/applied_command') and ty == twin_session.COMMAND_TYPE]
    configs = [t for t, ty in by_type.items() if t.endswith('/model_config')
               and ty == twin_session.CONFIG_TYPE] if own else []
    if fit_map.force_topic and by_type.get(fit_map.force_topic) != FLOAT64_TYPE:
        raise SessionFileError(f'{path} has no std_msgs/msg/Float64 topic '
                               f'{fit_map.force_topic!r}')
    if not (own or fit_map.force_topic or fit_map.force_joint):
        raise SessionFileError(f'{path} has no applied force: not a twin session '
                               '(applied_command); name force_topic or force_joint in a map '
                               'file')
    stamp = bool(own) or fit_map.time == 'stamp'
    rows, forces, resets, sensors, offsets_ns = [], [], [], [], []
    topics = [joint_topic] + own + configs + ([fit_map.force_topic] if fit_map.force_topic
                                              else [])
    for msg in session_reader.iter_messages(path, topics=topics):
        if msg.topic == joint_topic:
            with session_reader.damaged(path, f'{joint_topic} is not a JointState'):
                rows.append((msg.log_time_ns, cdr.decode_joint_state(msg.data)))
        elif msg.topic in own:
            t0, _, knob, _ = twin_session.decode_command(msg.data)
            forces.append((t0, knob))
        elif msg.topic in configs:
            cfg = twin_session.decode_config(msg.data)
            resets.append(cfg['time_offset_s'])
            sensors.append(cfg['sensor_params'])
            offsets_ns.append(cfg['stamp_offset_ns'])
        else:
            with session_reader.damaged(path, f'{fit_map.force_topic} is not a Float64'):
                forces.append((msg.log_time_ns * 1e-9, cdr.decode_float64(msg.data)))
    if not rows:
        raise SessionFileError(f'{path}: {joint_topic} has no messages')
    if offsets_ns:   # a twin's stamps: the stamp of simulated time 0 + simulated time
        rows = [(log_ns, (msg[0] - offsets_ns[0], *msg[1:])) for log_ns, msg in rows]
    t, signals = _signals(rows, fit_map, stamp, path)
    if fit_map.force_joint:
        forces = list(zip(t, signals.pop('force.effort')))
    latency, encoder = fit_map.latency_s, fit_map.encoder_speed
    used = [s for s in sensors if s is not None]
    if used:    # the twin's sensors: its latency, speeds from counts
        latency, encoder = used[0].latency_s, used[0].encoder_pulses_per_rev > 0
    forces.sort()
    return _Series(t - latency, signals, np.array([f[0] for f in forces], float),
                   fit_map.force_scale * np.array([f[1] for f in forces], float),
                   sorted(resets), latency, encoder)


def _signals(rows: list, fit_map: FitMap, stamp: bool, path: Path
             ) -> Tuple[np.ndarray, Dict[str, np.ndarray]]:
    wanted = [(role, fit_map.joint(role)) for role in ROLES]
    if fit_map.force_joint:
        wanted.append(('force', fit_map.force_joint))
    names = rows[0][1][1]
    index = {}
    for role, name in wanted:
        if name not in names:
            if role == 'sleeve':
                continue
            raise SessionFileError(f'{path}: joint {name!r} ({role}) is not in the JointState '
                                   f'names {names}; map it in the map file (joints)')
        index[role] = names.index(name)
    times, columns = [], {}
    kinds = {'clutch_gear': ('velocity', 'effort'), 'output_shaft': ('velocity',),
             'sleeve': ('position',), 'force': ('effort',)}
    slot = {'position': 2, 'velocity': 3, 'effort': 4}
    for log_ns, msg in rows:
        if msg[1] != names:
            continue       # a message with other joints is not this stream
        times.append(msg[0] * 1e-9 if stamp else log_ns * 1e-9)
        for role, i in index.items():
            for kind in kinds[role]:
                values = msg[slot[kind]]
                columns.setdefault(f'{role}.{kind}', []).append(
                    values[i] if i < len(values) else math.nan)
    t = np.array(times, float)
    order = np.argsort(t, kind='stable')
    signals = {k: np.array(v, float)[order] for k, v in columns.items()}
    if not fit_map.torque_measured or not np.isfinite(signals['clutch_gear.effort']).all():
        signals.pop('clutch_gear.effort')
    for key in ('clutch_gear.velocity', 'output_shaft.velocity'):
        if not np.isfinite(signals[key]).all():
            raise SessionFileError(f'{path}: {key} has missing or non-finite values')
    return t[order], signals


def _cut(series: _Series, fit_map: FitMap, source: str) -> List[MeasuredShift]:
    t, f_t, f_n = series.t, series.force_t, series.force_n
    if len(f_t) == 0:
        return []
    shifts, previous_end = [], -math.inf
    for onset, end in _force_spans(f_t, np.abs(f_n) > fit_map.force_threshold_n, t[-1]):
        reset = max([r for r in series.resets if r <= onset], default=-math.inf)
        start = max(onset - fit_map.pre_s, reset, previous_end)
        shift = _window(series, start, start == reset, onset, end,
                        f'{source}#{len(shifts) + 1}')
        previous_end = end
        if shift is not None:
            shifts.append(shift)
    return shifts


def _force_spans(f_t: np.ndarray, on: np.ndarray, t_end: float) -> List[Tuple[float, float]]:
    """
    Return (onset, end) of each span of force above the threshold.

    A span ends only once the force stayed below the threshold for ``RELEASE_S`` (a
    noisy force that dips below it for a sample does not end the shift).
    """
    spans: List[Tuple[float, float]] = []
    onset, below = None, None
    for t, high in zip(f_t, on):
        if high:
            onset, below = (t if onset is None else onset), None
        elif onset is not None:
            below = t if below is None else below
            if t - below >= RELEASE_S:
                spans.append((onset, below))
                onset, below = None, None
    if onset is not None:
        spans.append((onset, below if below is not None else t_end))
    return spans


def _force_at(series: _Series, times: np.ndarray) -> np.ndarray:
    """Return the knob force in force at each time (the last value before; 0 before any)."""
    idx = np.searchsorted(series.force_t, times + 1e-9, side='right') - 1
    return np.where(idx >= 0, series.force_n[np.maximum(idx, 0)], 0.0)


def _window(series: _Series, start: float, at_reset: bool, onset: float, end: float,
            source: str) -> Optional[MeasuredShift]:
    """
    Return the shift measured in ``[start, end]`` (None if it holds no shift to fit).

    The model starts at the first sample, in neutral; or, when the window starts at a
    reset of the twin (the model then is in neutral), at the reset itself, which no
    sample shows (a force applied from the reset on is then fitted too).
    """
    t = series.t
    keep = np.nonzero((t > start) & (t <= end))[0]
    if len(keep) < 10 or (t[keep[0]] >= onset and not at_reset):
        return None
    sig = {k: v[keep] for k, v in series.signals.items()}
    gear, out = sig['clutch_gear.velocity'], sig['output_shaft.velocity']
    slip = gear - out
    slip0 = float(np.median(slip[:5]))
    if abs(slip0) < MIN_SLIP_RAD_S:
        return None
    tk = t[keep]
    synced = np.nonzero(np.abs(slip) < SYNC_END_FRACTION * abs(slip0))[0]
    synced = synced[tk[synced] > onset]
    if not len(synced):
        return None         # force, but no synchronization: not a shift
    # Up to the sample before: at lock-up the cone torque turns within one sample.
    n_fit = int(synced[0])
    t0 = start if at_reset else tk[0]
    return MeasuredShift(source, tk - t0, gear, out, sig.get('sleeve.position'),
                         sig.get('clutch_gear.effort'), _force_at(series, tk), n_fit,
                         series.encoder_speed, float(_force_at(series, np.array([t0]))[0]))
