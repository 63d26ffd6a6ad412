"""
Sequence-figure data from a gearbox session (``synchro_gearbox`` or ``synchro_sim gearbox``).

Reads ``joint_states`` (engine, input and output shaft speeds; the sleeves' positions,
summed into the one rail that moves; the selector), ``gear`` (shading: in gear,
neutral, shifting) and ``gearbox_command`` (the knob forces and the clutch the model
took, held between records).  Times are the joint states' stamps (simulation time).
The result is the series :func:`synchro_ros.plotting.gearbox_plot.draw_sequence` takes.
"""

import bisect
from pathlib import Path
from typing import Dict, List, Optional

from synchro_ros.errors import SessionFileError
from synchro_ros.io import cdr, gearbox_twin_session as gs, session_reader

_PHASE = {'N': 'neutral', 'shifting': 'engaging'}


def _pick(topics: List[str], suffix: str, namespace: Optional[str]) -> Optional[str]:
    found = [t for t in topics if t.endswith(suffix) and
             (namespace is None or t.startswith(namespace.rstrip('/') + '/'))]
    return found[0] if found else None


def from_session(path: Path, namespace: Optional[str] = None) -> Dict[str, list]:
    """
    Return the sequence series of a gearbox session.

    :raises SessionFileError: if the session has no gearbox joint_states
    """
    summary = session_reader.read_summary(Path(path))
    topics = [t.topic for t in summary.topics]
    joints = _pick(topics, '/joint_states', namespace)
    gear = _pick(topics, '/gear', namespace)
    command = _pick(topics, '/gearbox_command', None)
    if joints is None:
        raise SessionFileError(f'{path} has no joint_states to draw')
    gears, commands, samples = [], [], []
    wanted = [t for t in (joints, gear, command) if t]
    for msg in session_reader.iter_messages(Path(path), wanted):
        if msg.topic == gear:
            gears.append((msg.log_time_ns, cdr.decode_string(msg.data)))
        elif msg.topic == command:
            commands.append(gs.decode_command(msg.data))
        else:
            samples.append((msg.log_time_ns, cdr.decode_joint_state(msg.data)))
    if not samples:
        raise SessionFileError(f'{path}: {joints} holds no messages')
    return _series(samples, gears, sorted(commands))


def _series(samples: list, gears: list, commands: list) -> Dict[str, list]:
    out: Dict[str, list] = {k: [] for k in (
        'time_s', 'phase', 'gear', 'input_speed_rad_s', 'engine_speed_rad_s',
        'output_speed_rad_s', 'rail_position_m', 'selector_position_m', 'shift_force_n',
        'select_force_n', 'clutch')}
    gear_times = [t for t, _ in gears]
    starts = [c[0] for c in commands]
    for log_ns, (stamp_ns, names, position, velocity, _) in samples:
        index = {n: i for i, n in enumerate(names)}
        if not {'engine', 'input_shaft', 'output_shaft', 'selector'} <= set(index):
            raise SessionFileError('joint_states without the gearbox joints (engine, '
                                   'input_shaft, output_shaft, selector)')
        t = stamp_ns * 1e-9
        k = bisect.bisect_right(gear_times, log_ns) - 1
        label = gears[k][1] if k >= 0 else 'N'
        c = bisect.bisect_right(starts, t - 0.5e-9) - 1
        shift, select, clutch = commands[c][2:5] if c >= 0 else (0.0, 0.0, 1.0)
        rails = sum(position[i] for n, i in index.items()
                    if n.startswith('sleeve_') or n == 'shift_rail')
        for key, value in (('time_s', t), ('gear', label),
                           ('phase', _PHASE.get(label, 'engaged')),
                           ('input_speed_rad_s', velocity[index['input_shaft']]),
                           ('engine_speed_rad_s', velocity[index['engine']]),
                           ('output_speed_rad_s', velocity[index['output_shaft']]),
                           ('rail_position_m', rails),
                           ('selector_position_m', position[index['selector']]),
                           ('shift_force_n', shift), ('select_force_n', select),
                           ('clutch', clutch)):
            out[key].append(value)
    return out
