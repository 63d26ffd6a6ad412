"""
Re-simulate a recorded synchro session and compare it with the recording.

Each ``model_config`` message starts a fresh model with the recorded parameters; the
recorded ``applied_command`` steps are fed to it in order; every recorded
``joint_states`` message is compared with the re-simulated state at its stamp, and
every recorded shift report with the re-simulated one.  The largest deviation per
signal is reported; a deviation above ``atol + rtol * scale`` (scale: the largest
magnitude of that signal in the recording) fails.
"""

import bisect
from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Sequence, Set, Tuple

from synchro_ros.errors import SessionFileError
from synchro_ros.io import cdr, session_reader, twin_session
from synchro_ros.io.sensors import JointSensors
from synchro_ros.model import Command, Scenario, StepResult

JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
STAMP_MATCH_S = 1e-7
MAX_STEPS = 10_000_000   # model steps one re-simulation may take (a minute or more)


@dataclass
class SignalDeviation:
    """Largest deviation of one recorded signal from its re-simulation."""

    name: str
    max_abs: float = 0.0
    scale: float = 0.0
    samples: int = 0

    def limit(self, rtol: float, atol: float) -> float:
        """Return the allowed deviation."""
        return atol + rtol * self.scale


@dataclass
class ResimulationResult:
    """Deviations per signal, report mismatches and how much was compared."""

    signals: Dict[str, SignalDeviation]
    report_mismatches: List[str] = field(default_factory=list)
    steps: int = 0
    segments: int = 0
    reports_compared: int = 0

    def failures(self, rtol: float, atol: float) -> List[str]:
        """Return the signals (and report keys) beyond tolerance."""
        bad = [s.name for s in self.signals.values() if s.max_abs > s.limit(rtol, atol)]
        return bad + self.report_mismatches


def _collect(path: Path) -> Tuple[list, list, list, list]:
    summary = session_reader.read_summary(path)
    by_kind = {'config': [], 'command': [], 'joints': [], 'reports': []}
    names = {}
    for t in summary.topics:
        if t.topic.endswith('/model_config') and t.type_name == twin_session.CONFIG_TYPE:
            names[t.topic] = 'config'
        elif t.topic.endswith('/applied_command') and t.type_name == twin_session.COMMAND_TYPE:
            names[t.topic] = 'command'
        elif t.topic.endswith('joint_states') and t.type_name == JOINT_STATE_TYPE:
            names[t.topic] = 'joints'
        elif t.topic.endswith('shift_report'):
            names[t.topic] = 'reports'
    if not any(v == 'config' for v in names.values()) or \
            not any(v == 'command' for v in names.values()):
        raise SessionFileError(
            f'{path} has no model_config/applied_command channels: only sessions recorded '
            "by the twin's own recorder (or synchro_sim --mcap) can be re-simulated")
    for msg in session_reader.iter_messages(path, topics=list(names)):
        kind = names[msg.topic]
        if kind == 'config':
            config = twin_session.decode_config(msg.data)
            config['log_time_ns'] = msg.log_time_ns
            by_kind[kind].append(config)
        elif kind == 'command':
            by_kind[kind].append(twin_session.decode_command(msg.data))
        elif kind == 'joints':
            by_kind[kind].append(cdr.decode_joint_state(msg.data))
        else:
            status = session_reader.decode_diagnostic_status(msg.data)
            by_kind[kind].append((msg.log_time_ns, dict(status.values)))
    # A latched report of a shift that ended before the first configuration belongs to
    # no re-simulated segment (the recording started after it).
    first_ns = min((c['log_time_ns'] for c in by_kind['config']), default=0)
    reports = [values for t_ns, values in by_kind['reports'] if t_ns >= first_ns]
    # Header stamps are the stamp offset + simulated time (integers: exact).
    offset = by_kind['config'][0]['stamp_offset_ns'] if by_kind['config'] else 0
    joints = [(stamp_ns - offset, *rest) for stamp_ns, *rest in by_kind['joints']]
    return by_kind['config'], by_kind['command'], joints, reports


def resimulate(path: Path, overrides: Optional[dict] = None,
               max_steps: int = MAX_STEPS) -> ResimulationResult:
    """
    Re-run the session's commands and compare.

    :param path: an MCAP session written by the twin or ``synchro_sim --mcap``
    :param overrides: ``model.<group>.<name>`` values replacing the recorded ones (a
        what-if re-simulation; deviations then show their effect)
    :param max_steps: refuse a session that asks for more model steps than this
    :raises SessionFileError: if the file lacks what re-simulation needs, is damaged
        or asks for more than ``max_steps`` steps
    """
    configs, commands, joints, reports = _collect(Path(path))
    wanted = {_key(j[0] * 1e-9) for j in joints}
    states: Dict[int, Tuple[List[float], List[float], List[float]]] = {}
    new_reports: List[Dict[str, object]] = []
    result = ResimulationResult({})
    data_end = max((j[0] for j in joints), default=0) * 1e-9
    offset = configs[0]['stamp_offset_ns']
    for t_end_s, res in replay(configs, commands, overrides, data_end_s=data_end,
                               max_steps=max_steps):
        result.steps += 1
        key = _key(t_end_s)
        if key in wanted:
            states[key] = twin_session.joint_arrays(res.state, res.forces)
        zero_ns = offset + round((t_end_s - res.time_s) * 1e9)   # stamp of the segment's 0
        new_reports.extend(twin_session.with_start_stamp(r, zero_ns)   # every shift that
                           for r in res.reports)                     # ended, in order
    result.segments = len(configs)
    _measure(configs, joints, states)
    _compare_joints(result, joints, states)
    _compare_reports(result, reports, new_reports)
    return result


def plan(configs: list, commands: list, data_end_s: float = math.inf) -> list:
    """
    Return the segments of a re-simulation: ``(config, [(dt, knob, vel, steps)])``.

    Each configuration starts a segment; each command record of its segment holds for
    ``steps`` steps of its ``dt`` until the next record, the segment's end or
    ``data_end_s`` (the last recorded stamp, for a file whose recording was cut off).
    """
    configs = sorted(configs, key=lambda c: c['time_offset_s'])
    commands = sorted(commands, key=lambda c: c[0])
    segments = []
    for k, cfg in enumerate(configs):
        t0 = cfg['time_offset_s']
        t1 = configs[k + 1]['time_offset_s'] if k + 1 < len(configs) else math.inf
        mine = [c for c in commands if t0 - STAMP_MATCH_S <= c[0] < t1 - STAMP_MATCH_S]
        runs = []
        for i, (t_start, dt, knob, vel) in enumerate(mine):
            t_stop = min(mine[i + 1][0] if i + 1 < len(mine) else math.inf, t1, data_end_s)
            n = int(round((t_stop - t_start) / dt)) if dt > 0 and math.isfinite(t_stop) else 0
            runs.append((dt, knob, vel, max(n, 0)))
        segments.append((cfg, runs))
    return segments


def replay(configs: list, commands: list, overrides: Optional[dict] = None,
           with_start: bool = False, data_end_s: float = math.inf,
           max_steps: int = MAX_STEPS) -> Iterator[Tuple[float, StepResult]]:
    """
    Yield (twin simulation time at the step's end [s], step result) for every step.

    The steps are those of :func:`plan`; each configuration starts a fresh model.
    ``with_start`` also yields each fresh model's state before its first step.

    :raises SessionFileError: before the first step, if the plan has more than
        ``max_steps`` steps
    """
    segments = plan(configs, commands, data_end_s)
    total = sum(n for _, runs in segments for *_, n in runs)
    if total > max_steps:
        raise SessionFileError(f'the session asks for {total} model steps; at most '
                               f'{max_steps} are re-simulated (--max-steps)')
    for cfg, runs in segments:
        t0 = cfg['time_offset_s']
        params = cfg['params']
        if overrides:
            params = type(params).from_mapping(overrides, base=params)
        sync = Scenario(cfg['initial_state'], cfg['mesh_angle_rad'], cfg['seed'],
                        cfg['actuation_mode']).model(params)
        if with_start:
            yield t0, StepResult(0.0, sync.phase, tuple(sync.y), dict(sync.f))
        for dt, knob, vel, n in runs:
            for _ in range(n if sync.status == 'running' else 0):
                res = sync.step(dt, Command(knob, vel))
                yield t0 + res.time_s, res
                if res.status != 'running':
                    break


def session_states(path: Path, keys: Optional[Set[int]] = None,
                   max_steps: int = MAX_STEPS) -> Dict[int, StepResult]:
    """
    Re-simulate a session; return the step results keyed by ``stamp_key(end time)``.

    Gives what the session does not record (ring temperature, every force).

    :param keys: keep only these keys (e.g. those of the recorded stamps); all if None.
    :param max_steps: refuse a session that asks for more model steps than this.
    :raises SessionFileError: if the file cannot be re-simulated
    """
    configs, commands, joints, _ = _collect(Path(path))
    return _states(configs, commands, joints, keys, max_steps)


def _states(configs: list, commands: list, joints: list, keys: Optional[Set[int]],
            max_steps: int) -> Dict[int, StepResult]:
    data_end = max((j[0] for j in joints), default=0) * 1e-9
    steps = replay(configs, commands, with_start=True, data_end_s=data_end,
                   max_steps=max_steps)
    out = {}
    for t, res in steps:
        key = _key(t)
        if keys is None or key in keys:
            out[key] = res
    return out


def states_at_stamps(path: Path, stamps_ns: Sequence[int],
                     max_steps: int = MAX_STEPS) -> List[Optional[StepResult]]:
    """
    Re-simulate a session; return the step result at each recorded header stamp.

    :param stamps_ns: ``joint_states`` header stamps of the session [ns].
    :return: one result per stamp, None where no re-simulated step ends there.
    :raises SessionFileError: if the file cannot be re-simulated
    """
    configs, commands, joints, _ = _collect(Path(path))
    offset = configs[0]['stamp_offset_ns']
    keys = [_key((s - offset) * 1e-9) for s in stamps_ns]
    states = _states(configs, commands, joints, set(keys), max_steps)
    return [states.get(k) for k in keys]


def stamp_key(t_s: float) -> int:
    """Return the key of ``session_states`` for a simulation time [s]."""
    return _key(t_s)


def _key(t_s: float) -> int:
    return int(round(t_s / STAMP_MATCH_S))


def _measure(configs: list, joints: list, states: dict) -> None:
    """
    Pass the re-simulated truth through each segment's recorded sensors, as the twin did.

    The twin measured every sample it published, in order, with fresh sensors at every
    reset; the recorded samples are those samples, so feeding their re-simulated truth
    to the same sensors gives the recorded values (to rounding).
    """
    stamp_offset_ns = configs[0]['stamp_offset_ns'] if configs else 0   # the sensors saw
    configs = sorted(configs, key=lambda c: c['time_offset_s'])          # header stamps
    offsets = [c['time_offset_s'] for c in configs]
    segment, sensors = None, None
    for stamp_ns, *_ in sorted(joints, key=lambda j: j[0]):
        # A sample stamped at a reset is the old model's last one.
        k = bisect.bisect_left(offsets, stamp_ns * 1e-9 - STAMP_MATCH_S / 2) - 1
        if k != segment:
            segment = k
            params = configs[k].get('sensor_params') if k >= 0 else None
            sensors = JointSensors(params) if params is not None else None
        key = _key(stamp_ns * 1e-9)
        if sensors is not None and key in states:
            states[key] = sensors.sense(stamp_offset_ns + stamp_ns, *states[key])


def _compare_joints(result: ResimulationResult, joints: list, states: dict) -> None:
    for stamp_ns, names, *arrays in joints:
        resim = states.get(_key(stamp_ns * 1e-9))
        if resim is None:
            continue
        for kind, recorded, simulated in zip(('position', 'velocity', 'effort'), arrays,
                                             resim):
            for name, a, b in zip(names, recorded, simulated):
                key = f'{name}.{kind}'
                dev = result.signals.setdefault(key, SignalDeviation(key))
                dev.max_abs = max(dev.max_abs, abs(a - b))
                dev.scale = max(dev.scale, abs(a))
                dev.samples += 1
    if not result.signals:
        raise SessionFileError('no recorded joint_states match a re-simulated step time')


def _compare_reports(result: ResimulationResult, recorded: list, simulated: list) -> None:
    for rec, sim in zip(recorded, simulated):
        result.reports_compared += 1
        for key, text in rec.items():
            value = sim.get(key)
            if isinstance(value, int) and not isinstance(value, bool):
                same = text == str(value)     # integers (stamps) exactly
            elif isinstance(value, bool) or not isinstance(value, (int, float)):
                same = text == ('' if value is None else
                                str(value).lower() if isinstance(value, bool) else str(value))
            else:
                try:
                    same = math.isclose(float(text), value, rel_tol=1e-6, abs_tol=1e-9)
                except ValueError:
                    same = False
            if not same:
                result.report_mismatches.append(f'report.{key}')
    if len(recorded) != len(simulated):
        result.report_mismatches.append(
            f'report count {len(recorded)} recorded, {len(simulated)} re-simulated')
