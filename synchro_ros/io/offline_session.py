"""
Write an offline simulation as a synchro session file (``synchro_sim --mcap``).

The file has what a recorded twin session has: ``/joint_states`` at every sample,
``/phase`` on every transition, ``/shift_report``, the twin channels of
``twin_session`` (so it can be re-simulated) and the ``synchro_ros`` metadata record.
Log times are simulation times.
"""

from pathlib import Path
from typing import Any, List, Mapping, Optional

from synchro_ros.io import cdr, topic_qos, twin_session
from synchro_ros.io.session_writer import session_metadata, SessionWriter, WriterConfig
from synchro_ros.model import FORCE_NAMES, InitialState, SimulationResult, SynchroParams

NODE = '/synchro_sim'


def report_message(report: Mapping[str, Any], node: str = NODE) -> bytes:
    """Return the ``shift_report`` DiagnosticStatus of a shift report."""
    level = topic_qos.outcome_level(str(report.get('outcome', '')))
    return cdr.encode_diagnostic_status(level, f'{node}/shift',
                                        twin_session.report_summary(report),
                                        node.strip('/'), twin_session.report_items(report))


def write_simulation(path: Path, result: SimulationResult, params: SynchroParams,
                     initial: InitialState, mesh_angle_rad: Optional[float], seed: int,
                     actuation_mode: str = 'force', compression: str = 'zstd') -> Path:
    """
    Write ``result`` to the new file ``path`` (never overwritten).

    :raises SessionFileError: if the file exists or cannot be written
    """
    path = Path(path)
    meta = session_metadata(params.to_mapping(),
                            {'initial.input_speed_rad_s': initial.input_speed_rad_s,
                             'initial.output_speed_rad_s': initial.output_speed_rad_s},
                            {'mesh_angle_rad': mesh_angle_rad, 'seed': seed},
                            extra={'actuation.mode': actuation_mode, 'node': NODE})
    config = WriterConfig(directory=path.parent or Path('.'), compression=compression)
    writer = SessionWriter(config, metadata={'synchro_ros': meta}, name=path.stem,
                           allow_suffix=False)
    with writer:
        topics = ((twin_session.config_topic(NODE), twin_session.CONFIG_TYPE,
                   twin_session.CONFIG_QOS),
                  (twin_session.command_topic(NODE), twin_session.COMMAND_TYPE,
                   twin_session.COMMAND_QOS),
                  ('/joint_states', 'sensor_msgs/msg/JointState', topic_qos.STREAM_YAML),
                  ('/phase', 'std_msgs/msg/String', topic_qos.LATCHED_YAML),
                  ('/shift_report', 'diagnostic_msgs/msg/DiagnosticStatus',
                   topic_qos.LATCHED_YAML))
        for topic, type_name, qos in topics:
            writer.add_topic(topic, type_name, qos)
        writer.add_message(topics[0][0], twin_session.encode_config(
            params, initial, mesh_angle_rad, seed, actuation_mode, 0.0), 0)
        for t, dt, knob, vel in result.commands:
            writer.add_message(topics[1][0], twin_session.encode_command(t, dt, knob, vel),
                               _ns(t))
        _write_samples(writer, result)
    return writer.files[0]


def _ns(t_s: float) -> int:
    return int(round(t_s * 1e9))


def _write_samples(writer: SessionWriter, result: SimulationResult) -> None:
    from synchro_ros.model import PHASE_NAMES
    names = list(result.states)
    phase_times: List[float] = [e.time_s for e in result.events]
    last_phase = None
    for i, t in enumerate(result.time_s):
        state = [result.states[n][i] for n in names]
        forces = {k: result.forces[k][i] for k in FORCE_NAMES}
        writer.add_message('/joint_states', twin_session.encode_joints(_ns(t), state, forces),
                           _ns(t))
        phase = PHASE_NAMES[result.phase[i]]
        if phase != last_phase:
            writer.add_message('/phase', cdr.encode_string(phase), _ns(t))
            last_phase = phase
    if result.report is not None:
        end = phase_times[-1] if phase_times else float(result.time_s[-1])
        writer.add_message('/shift_report', report_message(result.report),
                           max(_ns(end), _ns(float(result.time_s[-1]))))
