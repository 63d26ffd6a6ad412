"""
Re-simulate a gearbox session (``synchro_gearbox`` or ``synchro_sim gearbox --mcap``).

Each ``gearbox_config`` starts a fresh :class:`Gearbox` (a ``synchro_sim`` session has
none: its one configuration is in the metadata record); the recorded
``gearbox_command`` inputs are fed to it step by step, the shifts the node ended itself
(``gearbox_close``) are ended after the same steps, and every recorded
``joint_states`` message and shift report is compared with the re-simulation, as
:mod:`synchro_ros.io.resimulate` does for the synchronizer.
"""

import json
import math
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Tuple

from synchro_ros.errors import ConfigError, one_line, SessionFileError
from synchro_ros.io import cdr, gearbox_twin_session as gs, session_reader
from synchro_ros.io.resimulate import (_compare_joints, _compare_reports, _key,
                                       MAX_STEPS, ResimulationResult, STAMP_MATCH_S)
from synchro_ros.model.gearbox import Gearbox, GearboxInputs
from synchro_ros.model.gearbox_params import GearboxParams

_ARRAY = 'std_msgs/msg/Float64MultiArray'


def is_gearbox_session(path: Path) -> bool:
    """Return True if the session's ``synchro_ros`` metadata says ``mode`` gearbox."""
    meta = session_reader.read_summary(Path(path)).metadata.get('synchro_ros', {})
    return meta.get('mode') == 'gearbox'


def _offline_config(meta: Dict[str, str]) -> dict:
    """Return the configuration of a ``synchro_sim gearbox --mcap`` session (metadata)."""
    try:
        params = GearboxParams.from_mapping(json.loads(meta['model_parameters']))
        initial = json.loads(meta['initial_state'])
        scenario = json.loads(meta['mesh_angle_seed'])
        shifts = json.loads(meta['shifts'])
        return {'params': params, 'gear': int(shifts[0][0]) if shifts else None,
                'output_speed_rad_s': float(initial['initial.output_speed_rad_s']),
                'seed': int(scenario.get('seed', 0)),
                'mesh_angle_rad': scenario.get('mesh_angle_rad'), 'time_offset_s': 0.0}
    except (KeyError, TypeError, ValueError, IndexError, ConfigError) as err:
        raise SessionFileError(f'gearbox session metadata cannot rebuild the model '
                               f'({one_line(err, 120)})') from None


def _collect(path: Path) -> dict:
    summary = session_reader.read_summary(path)
    meta = summary.metadata.get('synchro_ros', {})
    kinds = {}
    for t in summary.topics:
        for suffix, kind in (('/gearbox_config', 'config'), ('/gearbox_command', 'command'),
                             ('/gearbox_close', 'close'), ('joint_states', 'joints'),
                             ('shift_report', 'reports')):
            if t.topic.endswith(suffix):
                kinds[t.topic] = kind
    got: Dict[str, list] = {k: [] for k in ('config', 'command', 'close', 'joints', 'reports')}
    if 'command' not in kinds.values():
        raise SessionFileError(f'{path} has no gearbox_command channel: it cannot be '
                               're-simulated')
    for msg in session_reader.iter_messages(path, topics=list(kinds)):
        kind = kinds[msg.topic]
        if kind == 'config':
            got[kind].append(gs.decode_config(msg.data))
        elif kind == 'command':
            if msg.type_name != _ARRAY:
                raise SessionFileError(f'{msg.topic} is not {_ARRAY}')
            got[kind].append(gs.decode_command(msg.data))
        elif kind == 'close':
            got[kind].append(gs.decode_close(msg.data))
        elif kind == 'joints':
            got[kind].append(cdr.decode_joint_state(msg.data))
        else:
            status = session_reader.decode_diagnostic_status(msg.data)
            got[kind].append((msg.log_time_ns, dict(status.values)))
    if not got['config']:
        got['config'] = [_offline_config(meta)]
    got['offline'] = meta.get('node') == '/synchro_sim'
    return got


def _plan(configs: list, commands: list, data_end_s: float) -> List[Tuple[dict, list]]:
    """Return ``(config, [(dt, inputs, steps)])`` per segment, as ``resimulate.plan``."""
    configs = sorted(configs, key=lambda c: c['time_offset_s'])
    commands = sorted(commands, key=lambda c: c[0])
    segments = []
    for k, cfg in enumerate(configs):
        t0 = cfg['time_offset_s']
        t1 = configs[k + 1]['time_offset_s'] if k + 1 < len(configs) else math.inf
        mine = [c for c in commands if t0 - STAMP_MATCH_S <= c[0] < t1 - STAMP_MATCH_S]
        runs = []
        for i, (t_start, dt, *inputs) in enumerate(mine):
            t_next = mine[i + 1][0] if i + 1 < len(mine) else max(data_end_s, t_start + dt)
            t_stop = min(t_next, t1)
            n = int(round((t_stop - t_start) / dt)) if dt > 0 else 0
            runs.append((t_start, dt, GearboxInputs(*inputs), max(n, 0)))
        segments.append((cfg, runs))
    return segments


def replay(got: dict, overrides: Optional[dict] = None, max_steps: int = MAX_STEPS
           ) -> Iterator[Tuple[float, Gearbox, list]]:
    """Yield (end time [s], the gearbox, the reports of the step) for every step."""
    data_end = max((j[0] for j in got['joints']), default=0) * 1e-9
    segments = _plan(got['config'], got['command'], data_end)
    total = sum(n for _, runs in segments for *_, n in runs)
    if total > max_steps:
        raise SessionFileError(f'the session asks for {total} model steps; at most '
                               f'{max_steps} are re-simulated (--max-steps)')
    closes = {}
    for t_s, outcome, to_gear in got['close']:
        closes.setdefault(_key(t_s), []).append((outcome, to_gear))
    for cfg, runs in segments:
        params = cfg['params']
        if overrides:
            try:
                params = GearboxParams.from_mapping(overrides, base=params)
            except ConfigError as err:
                raise SessionFileError(f'--set: {one_line(err, 200)}') from None
        box = Gearbox(params, cfg['output_speed_rad_s'], gear=cfg['gear'], seed=cfg['seed'],
                      mesh_angle_rad=cfg['mesh_angle_rad'])
        for t_start, dt, inputs, n in runs:
            for k in range(n if box.status == 'running' else 0):
                result = box.step(dt, inputs)
                t_end = t_start + (k + 1) * dt
                reports = list(result.reports)
                for outcome, to_gear in closes.get(_key(t_end), ()):
                    report = box.close_shift(outcome)
                    if report is not None:
                        report['to_gear'] = to_gear
                        reports.append(report)
                yield t_end, box, reports
                if box.status != 'running':
                    break


def _arrays(box: Gearbox, offline: bool) -> tuple:
    if not offline:
        return gs.joint_arrays(box)
    # synchro_sim gearbox --mcap (io.gearbox_session): speeds, the moving rail, selector.
    w_in = box.input_speed_rad_s
    ratios = box.p.gearbox.ratios
    velocity = [box.engine_speed_rad_s, w_in] + [w_in / r for r in ratios] + \
        [box.output_speed_rad_s, 0.0, 0.0]
    position = [0.0] * (len(velocity) - 2) + [sum(box.rail_positions_m()),
                                              box.selector.position_m]
    return position, velocity, [0.0] * len(velocity)


def resimulate_gearbox(path: Path, overrides: Optional[dict] = None,
                       max_steps: int = MAX_STEPS) -> ResimulationResult:
    """
    Re-run a gearbox session's inputs and compare (see :mod:`synchro_ros.io.resimulate`).

    :raises SessionFileError: if the file lacks what re-simulation needs or is damaged
    """
    got = _collect(Path(path))
    wanted = {_key(j[0] * 1e-9) for j in got['joints']}
    states, new_reports = {}, []
    result = ResimulationResult({})
    for t_end, box, reports in replay(got, overrides, max_steps):
        result.steps += 1
        key = _key(t_end)
        if key in wanted:
            states[key] = _arrays(box, got['offline'])
        new_reports.extend(reports)
    result.segments = len(got['config'])
    _compare_joints(result, got['joints'], states)
    first_ns = min(round(c['time_offset_s'] * 1e9) for c in got['config'])
    recorded = [values for t_ns, values in got['reports'] if t_ns >= first_ns]
    _compare_reports(result, recorded, new_reports)
    return result
