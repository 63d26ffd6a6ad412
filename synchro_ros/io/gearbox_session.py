"""
Write a gearbox shift sequence as a synchro session file (``synchro_sim gearbox --mcap``).

The file is a session like the single synchronizer's, written by the same
``SessionWriter``: the ``synchro_ros`` metadata record (``mode`` = ``gearbox``, the
gearbox parameters, shifts and shift plan), ``/joint_states`` at every sample (engine,
input shaft, every idler, output shaft, the moving rail and the selector), ``/gear``
when it changes, ``/shift_report`` per shift and, under ``/synchro_sim/``, the inputs
of every step (``gearbox_command``: t, dt, shift force, select force, clutch,
throttle).  Log times are simulation times.  ``synchro_info`` lists its shifts.
"""

from pathlib import Path
from typing import Optional

from synchro_ros.io import cdr, topic_qos
from synchro_ros.io.offline_session import NODE, report_message
from synchro_ros.io.session_writer import session_metadata, SessionWriter, WriterConfig
from synchro_ros.model.gearbox_params import GearboxParams
from synchro_ros.model.gearbox_runner import GearboxRun, ShiftPlan

COMMAND_TOPIC = f'{NODE}/gearbox_command'
COMMAND_FIELDS = ('t_start_s', 'dt_s', 'shift_force_n', 'select_force_n', 'clutch',
                  'throttle_nm')


def joint_names(params: GearboxParams) -> tuple:
    """Return the joint names of a gearbox session's ``joint_states``."""
    idlers = tuple(f'idler_{m}' for m in range(1, params.n_gears + 1))
    return ('engine', 'input_shaft') + idlers + ('output_shaft', 'shift_rail', 'selector')


def write_gearbox_run(path: Path, run: GearboxRun, params: GearboxParams,
                      output_speed_rad_s: float, plan: ShiftPlan, seed: int,
                      mesh_angle_rad: Optional[float], compression: str = 'zstd') -> Path:
    """
    Write ``run`` (recorded with its series) to the new file ``path``.

    :raises SessionFileError: if the file exists or cannot be written
    """
    path = Path(path)
    shifts = [[r['from_gear'], r['to_gear']] for r in run.reports]
    meta = session_metadata(params.to_mapping(),
                            {'initial.output_speed_rad_s': output_speed_rad_s},
                            {'mesh_angle_rad': mesh_angle_rad, 'seed': seed},
                            extra={'mode': 'gearbox', 'node': NODE, 'shifts': shifts,
                                   'shift_plan': dict(vars(plan)),
                                   'command_fields': list(COMMAND_FIELDS)})
    config = WriterConfig(directory=path.parent or Path('.'), compression=compression)
    writer = SessionWriter(config, metadata={'synchro_ros': meta}, name=path.stem,
                           allow_suffix=False)
    with writer:
        for topic, type_name, qos in (
                (COMMAND_TOPIC, 'std_msgs/msg/Float64MultiArray', topic_qos.STREAM_YAML),
                ('/joint_states', 'sensor_msgs/msg/JointState', topic_qos.STREAM_YAML),
                ('/gear', 'std_msgs/msg/String', topic_qos.LATCHED_YAML),
                ('/shift_report', 'diagnostic_msgs/msg/DiagnosticStatus',
                 topic_qos.LATCHED_YAML)):
            writer.add_topic(topic, type_name, qos)
        _write_samples(writer, run, params, plan)
    return writer.files[0]


def _ns(t_s: float) -> int:
    return int(round(t_s * 1e9))


def _write_samples(writer: SessionWriter, run: GearboxRun, params: GearboxParams,
                   plan: ShiftPlan) -> None:
    s, names = run.series, joint_names(params)
    ratios = params.gearbox.ratios
    last_gear = None
    reports = sorted(run.reports, key=lambda r: r.get('shift_start_s') or 0.0)
    ends = [(r.get('shift_start_s') or 0.0) + (r.get('total_shift_time_s') or 0.0)
            for r in reports]
    k = 0
    for i, t in enumerate(s['time_s']):
        stamp = _ns(t)
        writer.add_message(COMMAND_TOPIC, cdr.encode_float64_array(
            (t - plan.sample_s, plan.sample_s, s['shift_force_n'][i], s['select_force_n'][i],
             s['clutch'][i], plan.throttle_nm)), stamp)
        w_in = s['input_speed_rad_s'][i]
        velocity = [s['engine_speed_rad_s'][i], w_in] + [w_in / r for r in ratios] + \
            [s['output_speed_rad_s'][i], 0.0, 0.0]
        position = [0.0] * (len(names) - 2) + [s['rail_position_m'][i],
                                               s['selector_position_m'][i]]
        writer.add_message('/joint_states', cdr.encode_joint_state(
            stamp, names, position, velocity, [0.0] * len(names)), stamp)
        if s['gear'][i] != last_gear:
            writer.add_message('/gear', cdr.encode_string(s['gear'][i]), stamp)
            last_gear = s['gear'][i]
        while k < len(reports) and ends[k] <= t + 1e-12:
            writer.add_message('/shift_report', report_message(reports[k]), stamp)
            k += 1
    for report in reports[k:]:
        writer.add_message('/shift_report', report_message(report), _ns(s['time_s'][-1]))
