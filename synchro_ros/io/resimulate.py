"""
Re-simulate a recorded synchro session and compare it with the recording.

Each ``model_config`` message starts a fresh model with the recorded parameters; the
recorded ``applied_command`` steps are fed to it in order; every recorded
``joint_states`` message is compared with the re-simulated state at its stamp, and
every recorded shift report with the re-simulated one.  The largest deviation per
signal is reported; a deviation above ``atol + rtol * scale`` (scale: the largest
magnitude of that signal in the recording) fails.
"""

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Tuple

from synchro_ros.errors import SessionFileError
from synchro_ros.io import cdr, session_reader, twin_session
from synchro_ros.model import Command, Scenario, StepResult

JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
STAMP_MATCH_S = 1e-7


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
    return by_kind['config'], by_kind['command'], by_kind['joints'], reports


def resimulate(path: Path, overrides: Optional[dict] = None) -> ResimulationResult:
    """
    Re-run the session's commands and compare.

    :param path: an MCAP session written by the twin or ``synchro_sim --mcap``
    :param overrides: ``model.<group>.<name>`` values replacing the recorded ones (a
        what-if re-simulation; deviations then show their effect)
    :raises SessionFileError: if the file lacks what re-simulation needs
    """
    configs, commands, joints, reports = _collect(Path(path))
    states: Dict[int, Tuple[List[float], List[float], List[float]]] = {}
    new_reports: List[Dict[str, object]] = []
    result = ResimulationResult({})
    data_end = max((j[0] for j in joints), default=0) * 1e-9
    for t_end_s, res in replay(configs, commands, overrides, data_end_s=data_end):
        result.steps += 1
        states[_key(t_end_s)] = twin_session.joint_arrays(res.state, res.forces)
        if res.report is not None:
            new_reports.append(res.report)
    result.segments = len(configs)
    _compare_joints(result, joints, states)
    _compare_reports(result, reports, new_reports)
    return result


def replay(configs: list, commands: list, overrides: Optional[dict] = None,
           with_start: bool = False, data_end_s: float = math.inf
           ) -> Iterator[Tuple[float, StepResult]]:
    """
    Yield (twin simulation time at the step's end [s], step result) for every step.

    Each configuration starts a fresh model; each command record of its segment holds
    for steps of its ``dt`` until the next record, the segment's end or ``data_end_s``
    (the last recorded stamp, for a file whose recording was cut off).
    ``with_start`` also yields each fresh model's state before its first step.
    """
    configs = sorted(configs, key=lambda c: c['time_offset_s'])
    commands = sorted(commands, key=lambda c: c[0])
    for k, cfg in enumerate(configs):
        t0 = cfg['time_offset_s']
        t1 = configs[k + 1]['time_offset_s'] if k + 1 < len(configs) else math.inf
        params = cfg['params']
        if overrides:
            params = type(params).from_mapping(overrides, base=params)
        sync = Scenario(cfg['initial_state'], cfg['mesh_angle_rad'], cfg['seed'],
                        cfg['actuation_mode']).model(params)
        if with_start:
            yield t0, StepResult(0.0, sync.phase, tuple(sync.y), dict(sync.f))
        mine = [c for c in commands if t0 - STAMP_MATCH_S <= c[0] < t1 - STAMP_MATCH_S]
        for i, (t_start, dt, knob, vel) in enumerate(mine):
            t_stop = min(mine[i + 1][0] if i + 1 < len(mine) else math.inf, t1, data_end_s)
            n = int(round((t_stop - t_start) / dt)) if dt > 0 and math.isfinite(t_stop) else 0
            for _ in range(n if sync.status == 'running' else 0):
                res = sync.step(dt, Command(knob, vel))
                yield t0 + res.time_s, res
                if res.status != 'running':
                    break


def session_states(path: Path) -> Dict[int, StepResult]:
    """
    Re-simulate a session; return every step result keyed by ``stamp_key(end time)``.

    Gives what the session does not record (ring temperature, every force).

    :raises SessionFileError: if the file cannot be re-simulated
    """
    configs, commands, joints, _ = _collect(Path(path))
    data_end = max((j[0] for j in joints), default=0) * 1e-9
    steps = replay(configs, commands, with_start=True, data_end_s=data_end)
    return {_key(t): res for t, res in steps}


def stamp_key(t_s: float) -> int:
    """Return the key of ``session_states`` for a simulation time [s]."""
    return _key(t_s)


def _key(t_s: float) -> int:
    return int(round(t_s / STAMP_MATCH_S))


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
            if isinstance(value, bool) or not isinstance(value, (int, float)):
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


def format_result(result: ResimulationResult, rtol: float, atol: float) -> str:
    """Return the per-signal table and the verdict."""
    lines = [f'{"signal":<24} {"max deviation":>14} {"allowed":>11} {"samples":>8}']
    for s in sorted(result.signals.values(), key=lambda s: s.name):
        lines.append(f'{s.name:<24} {s.max_abs:14.3e} {s.limit(rtol, atol):11.3e} '
                     f'{s.samples:8d}')
    bad = result.failures(rtol, atol)
    lines.append(f'{result.steps} model steps in {result.segments} segment(s), '
                 f'{result.reports_compared} shift report(s) compared')
    lines.append('FAIL: ' + ', '.join(bad) if bad else 'PASS: the session re-simulates')
    return '\n'.join(lines)


def run(path: Path, args: object) -> int:
    """
    Re-simulate for ``synchro_replay --resimulate``; print the table.

    :return: 0 within tolerance, 1 beyond it, 2 if the file cannot be re-simulated
    """
    import sys
    from synchro_ros.errors import SynchroError
    rtol = getattr(args, 'rtol', 1e-6)
    atol = getattr(args, 'atol', 1e-9)
    overrides = {}
    for item in getattr(args, 'set', None) or []:
        key, sep, value = item.partition('=')
        if not sep:
            print(f'synchro_replay: error: --set {item!r} is not KEY=VALUE', file=sys.stderr)
            return 2
        overrides[key.strip()] = value.strip()
    try:
        result = resimulate(path, overrides)
    except SynchroError as err:
        print(f'synchro_replay: error: {err}', file=sys.stderr)
        return 2
    print(format_result(result, rtol, atol))
    return 1 if result.failures(rtol, atol) else 0
