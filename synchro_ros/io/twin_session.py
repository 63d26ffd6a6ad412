"""
What a synchro session holds beyond the graph's topics, so it can be re-simulated.

Besides the recorded topics (``joint_states``, ``phase``, ``shift_report``, commands,
``/diagnostics``), the twin writes channels of its own into the file (they are
not published on the graph):

- ``<node>/model_config`` (std_msgs/msg/String, JSON) at the start and at every reset:
  model parameters, initial speeds, mesh angle, seed, actuation mode and the twin's
  simulation time at that reset (``time_offset_s``) and the stamp of simulated time 0
  (``stamp_offset_ns``: header stamps are ``stamp_offset_ns`` + simulated time; 0 in
  files without the key);
- ``<node>/health`` (std_msgs/msg/String, JSON): the ring's health ledger
  (``io.health``) at the start of recording and after every shift;
- ``<node>/applied_command`` (std_msgs/msg/Float64MultiArray)
  ``[t_start_s, dt_s, knob_force_n, sleeve_velocity_m_s]``: from ``t_start_s`` on, the
  model takes steps of ``dt_s`` with this command until the next record, the next
  configuration or the end of the data; a record with ``dt_s = 0`` marks the end.
  The twin writes a record only when the command or the step changes.

Given the same parameters and the same steps the model is deterministic, so
re-running them reproduces the recorded states to rounding.
"""

import json
import math
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from synchro_ros.errors import ConfigError, one_line, SessionFileError, short_repr
from synchro_ros.io import cdr
from synchro_ros.io.qos_yaml import QosProfile, to_yaml
from synchro_ros.io.sensors import JointSensors, SensorParams
from synchro_ros.model import InitialState, mesh_angle, SynchroParams
from synchro_ros.model.state import (MAX_SPEED_RAD_S, PHI_SR, TH_D, TH_G, TH_O, V_SL, W_D,
                                     W_G, W_O, W_SR, X_SL)

JOINT_NAMES = ('clutch_gear', 'synchro_ring', 'sleeve', 'output_shaft', 'driveline')
CONFIG_TYPE = 'std_msgs/msg/String'
COMMAND_TYPE = 'std_msgs/msg/Float64MultiArray'
CONFIG_QOS = to_yaml([QosProfile(history='keep_last', depth=1, reliability='reliable',
                                 durability='transient_local')])
COMMAND_QOS = to_yaml([QosProfile(history='keep_last', depth=1000, reliability='reliable',
                                  durability='volatile')])


def config_topic(node_name: str) -> str:
    """Return the channel of model configurations for a twin node's full name."""
    return node_name.rstrip('/') + '/model_config'


def command_topic(node_name: str) -> str:
    """Return the channel of applied commands for a twin node's full name."""
    return node_name.rstrip('/') + '/applied_command'


def health_topic(node_name: str) -> str:
    """Return the channel of the ring's health ledger for a twin node's full name."""
    return node_name.rstrip('/') + '/health'


def joint_arrays(state: Sequence[float], forces: Mapping[str, float]
                 ) -> Tuple[List[float], List[float], List[float]]:
    """
    Map a model state to JointState position, velocity and effort (JOINT_NAMES order).

    ``synchro_ring``: position relative to the hub, velocity its absolute speed,
    effort the cone friction torque acting on it (reaction of the clutch gear's).
    ``clutch_gear`` effort is the cone torque on the gear, ``sleeve`` effort the axial
    force on the sleeve; ``output_shaft`` and ``driveline`` efforts the driveline torque.

    :param state: the model state (STATE_NAMES order).
    :param forces: the model forces (FORCE_NAMES keys).
    :return: positions, velocities, efforts.
    """
    cone = forces['cone_torque_nm']
    drive = forces['driveline_torque_nm']
    position = [state[TH_G], state[PHI_SR], state[X_SL], state[TH_O], state[TH_D]]
    velocity = [state[W_G], state[W_SR], state[V_SL], state[W_O], state[W_D]]
    effort = [cone, -cone, forces['sleeve_force_n'], drive, drive]
    return position, velocity, effort


_JOINT_STATE = cdr.JointStateEncoder(JOINT_NAMES)


def encode_joints(stamp_ns: int, state: Sequence[float], forces: Mapping[str, float],
                  sensors: Optional[JointSensors] = None) -> bytes:
    """
    Return the twin's joint_states message for a model state, as exact CDR.

    The twin publishes these bytes as they are and records the same bytes.

    :param stamp_ns: header stamp [ns].
    :param state: the model state (STATE_NAMES order).
    :param forces: the model forces (FORCE_NAMES keys).
    :param sensors: the sensors measuring it (None: the true values).
    :return: sensor_msgs/msg/JointState (see :func:`joint_arrays`).
    """
    arrays = joint_arrays(state, forces)
    if sensors is not None:
        arrays = sensors.sense(stamp_ns, *arrays)
    return _JOINT_STATE.encode(stamp_ns, *arrays)


def encode_config(params: SynchroParams, initial: InitialState,
                  mesh_angle_rad: Optional[float], seed: int, actuation_mode: str,
                  time_offset_s: float, stamp_offset_ns: int = 0,
                  sensors: Optional[SensorParams] = None) -> bytes:
    """
    Return the ``model_config`` message (JSON in a String).

    With sensors enabled it carries them (``sensors``: the ``sensors.*`` values), so
    re-simulation measures the re-simulated truth as the twin did.
    """
    mesh = mesh_angle.given(mesh_angle_rad)   # NaN: not given (drawn by the model)
    doc = {'model_parameters': params.to_mapping(),
           'initial': {'input_speed_rad_s': initial.input_speed_rad_s,
                       'output_speed_rad_s': initial.output_speed_rad_s},
           'mesh_angle_rad': mesh, 'seed': int(seed), 'actuation_mode': actuation_mode,
           'time_offset_s': time_offset_s, 'stamp_offset_ns': int(stamp_offset_ns)}
    if sensors is not None and sensors.enabled:
        doc['sensors'] = sensors.to_mapping()
    return cdr.encode_string(json.dumps(doc, sort_keys=True))


MAX_STAMP_NS = 2 ** 31 * 10 ** 9   # a header stamp holds int32 seconds
MIN_STEP_S = 1e-7        # the shortest step a command record may ask for
MAX_STEP_S = 1.0
# The largest command the twin can be configured to accept (the upper bounds of
# command.max_knob_force_n and command.max_sleeve_velocity_m_s): a record beyond is damaged.
MAX_KNOB_FORCE_N = 1e5
MAX_SLEEVE_VELOCITY_M_S = 100.0
ACTUATION_MODES = ('force', 'velocity')


def _number(value: Any, what: str, lo: float = -math.inf, hi: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value) or not lo <= value <= hi:
        raise SessionFileError(f'model_config: {what} = {short_repr(value)} is not a '
                               f'finite number in [{lo:g}, {hi:g}]')
    return float(value)


def decode_config(data: bytes) -> Dict[str, Any]:
    """
    Read a ``model_config`` message into plain values, every field validated.

    :raises SessionFileError: for bytes that are not such a record (bad JSON, a
        missing or mistyped field, a parameter out of range)
    """
    try:
        doc = json.loads(cdr.decode_string(data))
    except (ValueError, RecursionError) as err:
        raise SessionFileError(f'model_config is not JSON ({one_line(err, 80)})') from None
    if not isinstance(doc, dict) or not isinstance(doc.get('model_parameters'), dict) \
            or not isinstance(doc.get('initial'), dict):
        raise SessionFileError('model_config is not an object with model_parameters and '
                               'initial mappings')
    try:
        doc['params'] = SynchroParams.from_mapping(doc['model_parameters'])
    except (ConfigError, TypeError, AttributeError) as err:
        raise SessionFileError(f'model_config: {one_line(err, 200)}') from None
    ini = doc['initial']
    doc['initial_state'] = InitialState(
        _number(ini.get('input_speed_rad_s'), 'initial.input_speed_rad_s',
                -MAX_SPEED_RAD_S, MAX_SPEED_RAD_S),
        _number(ini.get('output_speed_rad_s'), 'initial.output_speed_rad_s',
                -MAX_SPEED_RAD_S, MAX_SPEED_RAD_S))
    mesh = doc.get('mesh_angle_rad')
    doc['mesh_angle_rad'] = None if mesh is None else _number(mesh, 'mesh_angle_rad')
    seed = doc.get('seed', 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2 ** 63:
        raise SessionFileError(f'model_config: seed = {short_repr(seed)} is not an integer '
                               'in [0, 2**63)')
    if doc.get('actuation_mode') not in ACTUATION_MODES:
        raise SessionFileError(f'model_config: actuation_mode = '
                               f'{short_repr(doc.get("actuation_mode"))} is not one of '
                               f'{", ".join(ACTUATION_MODES)}')
    doc['time_offset_s'] = _number(doc.get('time_offset_s'), 'time_offset_s', 0.0)
    doc['sensor_params'] = _sensors(doc.get('sensors'))
    offset = doc.get('stamp_offset_ns', 0)
    if isinstance(offset, bool) or not isinstance(offset, int) or \
            not 0 <= offset < MAX_STAMP_NS:
        raise SessionFileError(f'model_config: stamp_offset_ns = {short_repr(offset)} is not '
                               'an integer in [0, 2**31 s)')
    doc['stamp_offset_ns'] = offset
    return doc


def _sensors(value: Any) -> Optional[SensorParams]:
    """Return the recorded sensors (None: joint_states carries the truth)."""
    if value is None:
        return None
    try:
        if not isinstance(value, dict):
            raise TypeError('not a mapping')
        params = SensorParams.from_mapping(value)
    except (ConfigError, TypeError) as err:
        raise SessionFileError(f'model_config: sensors {one_line(err, 160)}') from None
    return params if params.enabled else None


def encode_command(t_start_s: float, dt_s: float, knob_force_n: float,
                   sleeve_velocity_m_s: float) -> bytes:
    """Return the ``applied_command`` message of one model step."""
    return cdr.encode_float64_array((t_start_s, dt_s, knob_force_n, sleeve_velocity_m_s))


def decode_command(data: bytes) -> Tuple[float, float, float, float]:
    """
    Read an ``applied_command`` message: (t_start_s, dt_s, knob_n, velocity_m_s).

    :raises SessionFileError: unless it holds four finite numbers, ``t_start_s >= 0``,
        ``dt_s`` either 0 (the end mark) or in [MIN_STEP_S, MAX_STEP_S], and the force
        and velocity within what the twin can accept (MAX_KNOB_FORCE_N,
        MAX_SLEEVE_VELOCITY_M_S)
    """
    values = cdr.decode_float64_array(data)
    if len(values) != 4 or not all(math.isfinite(v) for v in values):
        raise SessionFileError(f'applied_command {short_repr(values)} is not four finite '
                               'numbers')
    t, dt, knob, vel = values
    if t < 0 or not (dt == 0 or MIN_STEP_S <= dt <= MAX_STEP_S):
        raise SessionFileError(f'applied_command at t = {t:g} s: step {dt:g} s is not 0 or '
                               f'in [{MIN_STEP_S:g}, {MAX_STEP_S:g}] s')
    if abs(knob) > MAX_KNOB_FORCE_N or abs(vel) > MAX_SLEEVE_VELOCITY_M_S:
        raise SessionFileError(f'applied_command at t = {t:g} s: force {knob:g} N or '
                               f'velocity {vel:g} m/s beyond what a twin accepts '
                               f'(+-{MAX_KNOB_FORCE_N:g} N, +-{MAX_SLEEVE_VELOCITY_M_S:g} m/s)')
    return t, dt, knob, vel


def format_value(value: Any) -> str:
    """
    Return a report value as KeyValue text.

    :param value: a bool, number, string or None.
    :return: ``true``/``false``, ``repr`` of floats (full precision), ``''`` for None.
    """
    if value is None:
        return ''
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    return str(value)


def parse_value(text: str) -> Any:
    """
    Invert :func:`format_value`.

    :param text: KeyValue text.
    :return: bool, int, float, None (empty) or the string.
    """
    if text == '':
        return None
    if text in ('true', 'false'):
        return text == 'true'
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def with_start_stamp(report: Mapping[str, Any], zero_stamp_ns: int) -> Dict[str, Any]:
    """
    Return the report with ``shift_start_stamp_ns``: the header stamp of its start.

    Report times are relative to the shift start (``phase_start_s.*``) or to the model's
    reset (``shift_start_s``); this key places the shift on the stamps' timeline.

    :param report: a shift report of the model.
    :param zero_stamp_ns: the header stamp of the model's time 0 (its last reset) [ns].
    """
    out = dict(report)
    out['shift_start_stamp_ns'] = zero_stamp_ns + round(report['shift_start_s'] * 1e9)
    return out


def report_items(report: Mapping[str, Any]) -> List[Tuple[str, str]]:
    """
    Return the report as (key, text) pairs, report keys first in their order.

    :param report: a shift report of the model.
    :return: one pair per key.
    """
    return [(key, format_value(value)) for key, value in report.items()]


def report_summary(report: Mapping[str, Any]) -> str:
    """
    Return a one-line summary of a shift report.

    :param report: a shift report of the model.
    :return: e.g. ``engaged in 0.132 s (sync 0.099 s, peak sleeve force 762 N)``.
    """
    outcome = report.get('outcome', 'unknown')

    def num(key: str, fmt: str) -> str:
        value = report.get(key)
        return format(value, fmt) if isinstance(value, (int, float)) else '-'

    if outcome == 'engaged':
        return (f'engaged in {num("shift_time_s", ".3f")} s (sync {num("sync_time_s", ".3f")}'
                f' s, peak sleeve force {num("peak_sleeve_force_n", ".0f")} N)')
    if outcome == 'clash':
        return (f'clash ({report.get("mesh_situation", "none")}, delta omega at sync start '
                f'{num("delta_omega_at_sync_start_rad_s", ".1f")} rad/s)')
    return f'{outcome}: shift ended before engagement'


def parse_report(values: Sequence[Tuple[str, str]]) -> Dict[str, Any]:
    """
    Return a shift report from its (key, text) pairs.

    :param values: KeyValue pairs of a ``shift_report`` message.
    :return: key -> parsed value.
    """
    return {key: parse_value(text) for key, text in values}
