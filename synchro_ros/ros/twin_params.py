"""
Parameter table of ``synchro_twin`` and its validation, free of rclpy.

The node declares every entry of :data:`NODE_PARAMS` plus every model parameter of
:func:`synchro_ros.model.param_specs`. Defaults are layered: built-in (or the preset,
for ``model.*`` and ``initial.*``), then the params file (``config/synchro_twin.yaml``,
ROS layout), then ``--ros-args`` overrides, which rclpy applies on top.
"""

from dataclasses import dataclass
import math
import os
from pathlib import Path
from typing import Any, Dict, Iterable, Mapping, Optional, Tuple

from synchro_ros.errors import ConfigError
from synchro_ros.io.config import load_yaml
from synchro_ros.io.measured_joints import parse_mapping
from synchro_ros.io.sensors import PREFIX as SENSORS, SENSOR_PARAMS
from synchro_ros.io.twin_session import MAX_KNOB_FORCE_N, MAX_SLEEVE_VELOCITY_M_S
from synchro_ros.model import InitialState, param_specs, ParamSpec, SynchroParams
from synchro_ros.model.state import MAX_SPEED_RAD_S

# When a change made at run time takes effect.
NOW, RESET, START = 'now', 'at the next reset', 'at start only'


@dataclass(frozen=True)
class NodeParam:
    """
    One node (non-model) parameter.

    :param name: the ROS parameter name.
    :param default: built-in default; its Python type is the parameter type.
    :param unit: SI unit or ``-``.
    :param lo: inclusive minimum (numbers), None for none.
    :param hi: inclusive maximum (numbers), None for none.
    :param description: one line for the ParameterDescriptor.
    :param choices: allowed strings, empty for any.
    :param applies: :data:`NOW`, :data:`RESET` or :data:`START` (read-only at run time).
    """

    name: str
    default: Any
    unit: str
    lo: Optional[float]
    hi: Optional[float]
    description: str
    choices: Tuple[str, ...] = ()
    applies: str = NOW


DEFAULT_RECORDED_TOPICS = ('joint_states', 'phase', 'shift_report', 'shift_force',
                           'sleeve_velocity', '/diagnostics')

NODE_PARAMS: Tuple[NodeParam, ...] = (
    NodeParam('params_file', '', '-', None, None,
              'node parameter YAML (empty: the installed config/synchro_twin.yaml)',
              applies=START),
    NodeParam('preset', 'passenger_car', '-', None, None,
              'model preset: passenger_car, heavy_truck or a path to a model YAML',
              applies=START),
    NodeParam('initial.input_speed_rad_s', 300.0, 'rad/s', -MAX_SPEED_RAD_S, MAX_SPEED_RAD_S,
              'clutch gear speed at reset', applies=RESET),
    NodeParam('initial.output_speed_rad_s', 210.0, 'rad/s', -MAX_SPEED_RAD_S, MAX_SPEED_RAD_S,
              'output shaft speed at reset', applies=RESET),
    NodeParam('publish_rate_hz', 500.0, 'Hz', 1.0, 2000.0,
              'joint_states rate and stepping period (simulation time)'),
    NodeParam('physics.max_step_s', 0.002, 's', 1e-5, 0.1,
              'longest model step: a publish period is split into equal steps no longer '
              'than this'),
    NodeParam('real_time_factor', 1.0, '-', 0.0, 100.0,
              'simulation seconds per wall second, 0 or at least 0.01; 0 = as fast as '
              'possible'),
    NodeParam('clock.publish', False, '-', None, None,
              'publish /clock (the twin becomes the time source)', applies=START),
    NodeParam('stamp.origin', 'ros_time', '-', None, None,
              'header stamps: ros_time = the node clock at start + simulated time; zero = '
              'simulated time alone (with clock.publish: always simulated time)',
              ('ros_time', 'zero'), START),
    NodeParam('clock.max_jump_s', 10.0, 's', 1e-3, 1e6,
              'session log times ignore a clock step backwards or forward by more than '
              'this', applies=START),
    NodeParam('command_timeout_s', 0.5, 's', 0.0, 3600.0,
              'command falls back to zero when none arrived for this long; 0 = never'),
    NodeParam('command.max_knob_force_n', 1000.0, 'N', 1.0, MAX_KNOB_FORCE_N,
              'shift_force commands beyond +-this are rejected; at run time only lowered'),
    NodeParam('command.max_sleeve_velocity_m_s', 1.0, 'm/s', 1e-3, MAX_SLEEVE_VELOCITY_M_S,
              'sleeve_velocity commands beyond +-this are rejected; at run time only '
              'lowered'),
    NodeParam('command.position_gain_1_s', 40.0, '1/s', 0.1, 1e4,
              'joint_commands position targets: sleeve velocity commanded per metre of '
              'position error (velocity actuation)'),
    NodeParam('actuation.mode', 'force', '-', None, None,
              'force: knob force through the linkage; velocity: sleeve velocity servo',
              ('force', 'velocity'), RESET),
    NodeParam('mesh_angle_rad', math.nan, 'rad', None, None,
              'sleeve-to-gap angle at the second bump in [0, 2*pi/N); NaN = random',
              applies=RESET),
    NodeParam('seed', 0, '-', 0, 2 ** 31 - 1, 'seed of the mesh-angle generator',
              applies=RESET),
    NodeParam('recording.enabled', False, '-', None, None,
              'record the session from start (also ~/start_recording)', applies=START),
    NodeParam('recording.directory', '.', '-', None, None,
              'the only directory session files are created in; at run time only under '
              'recording.root'),
    NodeParam('recording.root', '', '-', None, None,
              'recording.directory can never leave this directory (empty: '
              'recording.directory at start)', applies=START),
    NodeParam('recording.topics', list(DEFAULT_RECORDED_TOPICS), '-', None, None,
              'topics recorded (relative names resolve in the namespace); at run time only '
              "the twin's own, /diagnostics and those given at start"),
    NodeParam('recording.compression', 'zstd', '-', None, None,
              'chunk compression of session files', ('zstd', 'lz4', 'none')),
    NodeParam('recording.bag_folder', False, '-', None, None,
              'write each session as a rosbag2 bag folder (NAME/NAME_0.mcap and '
              'metadata.yaml), from the next start of recording'),
    NodeParam('recording.max_loss_s', 1.0, 's', 0.01, 3600.0,
              'most recorded data a crash may lose (chunks are flushed at half of it)'),
    NodeParam('foxglove.enabled', False, '-', None, None,
              'serve the live view (Foxglove WebSocket; needs the foxglove-sdk package)',
              applies=START),
    NodeParam('foxglove.host', '127.0.0.1', '-', None, None,
              'address the live view binds to (127.0.0.1: this machine only)', applies=START),
    NodeParam('foxglove.port', 8765, '-', 0, 65535,
              'TCP port of the live view (0: any free port, logged)', applies=START),
    NodeParam('foxglove.max_rate_hz', 0.0, 'Hz', 0.0, 2000.0,
              'most messages a second the live view sends per channel (latched topics: '
              'all); 0 = every message', applies=START),
    NodeParam('shadow.enabled', False, '-', None, None,
              'shadow mode: follow a measured synchronizer instead of stepping on commands',
              applies=START),
    NodeParam('shadow.joint_states_topic', 'measured/joint_states', '-', None, None,
              'the measured sensor_msgs/JointState', applies=START),
    NodeParam('shadow.joint_map', ['clutch_gear=clutch_gear', 'sleeve=sleeve',
                                   'output_shaft=output_shaft'], '-', None, None,
              'OURS=THEIRS joint names of the measurement', applies=START),
    NodeParam('shadow.force_topic', '', '-', None, None,
              'measured knob force (std_msgs/Float64); empty: the measured sleeve effort',
              applies=START),
    NodeParam('shadow.cone_torque_from_effort', True, '-', None, None,
              'the clutch_gear effort is the cone torque (else mu from deceleration)',
              applies=START),
    NodeParam('shadow.sync_time_tolerance', 0.15, '-', 0.001, 10.0,
              'relative sync-time residual beyond which the shadow warns'),
    NodeParam('shadow.min_friction_coefficient', 0.0, '-', 0.0, 1.0,
              'a cone friction estimate below this warns (wear, wrong oil)'),
    NodeParam('health.state_file', '', '-', None, None,
              'JSON file the health ledger is kept in across restarts (empty: none)',
              applies=START),
) + tuple(NodeParam(SENSORS + name, default, unit, lo, hi, text, applies=RESET)
          for name, (default, unit, lo, hi, text) in SENSOR_PARAMS.items())

NODE_PARAM_BY_NAME: Dict[str, NodeParam] = {p.name: p for p in NODE_PARAMS}
# Smallest real-time factor above 0: smaller ones would hold the twin still for hours.
MIN_REAL_TIME_FACTOR = 0.01
# Limits a peer may lower at run time but never raise above their start values.
LOWER_ONLY = ('command.max_knob_force_n', 'command.max_sleeve_velocity_m_s')
FRICTION_TABLE = ('model.cone.friction_table_slip_rad_s', 'model.cone.friction_table_mu')
MODEL_SPECS: Dict[str, ParamSpec] = {s.key: s for s in param_specs()}


def _unit(unit: str) -> str:
    return '' if unit == '-' else f' {unit}'


def describe(name: str) -> str:
    """
    Return ``name``'s description with its unit and range, for a ParameterDescriptor.

    :param name: a node or model parameter name.
    :return: one line of text.
    """
    if name in MODEL_SPECS:
        s = MODEL_SPECS[name]
        extra = range_text(name)
        return f'{s.description} ({extra}; applies {RESET})'
    p = NODE_PARAM_BY_NAME[name]
    extra = range_text(name) if p.choices or p.lo is not None else p.unit
    return f'{p.description} ({extra}; applies {p.applies})'


def range_text(name: str) -> str:
    """
    Return the allowed values of ``name`` as text, e.g. ``[1.0, 2000.0] Hz``.

    :param name: a node or model parameter name.
    :return: range or choices; ``any`` when unconstrained.
    """
    if name in MODEL_SPECS:
        s = MODEL_SPECS[name]
        return f'one of {list(s.choices)}' if s.choices else \
            f'[{s.min}, {s.max}]{_unit(s.unit)}'
    p = NODE_PARAM_BY_NAME.get(name)
    if p is None:
        return 'any'
    if p.choices:
        return f'one of {list(p.choices)}'
    if p.lo is not None:
        return f'[{p.lo}, {p.hi}]{_unit(p.unit)}'
    return 'any'


def check_node_value(name: str, value: Any) -> Optional[str]:
    """
    Check one node parameter value.

    :param name: a name in :data:`NODE_PARAMS`.
    :param value: the proposed value (already of the declared ROS type).
    :return: None if valid, else a reason naming parameter, range and value.
    """
    p = NODE_PARAM_BY_NAME[name]
    if p.choices and value not in p.choices:
        return f'{name} = {value!r} is not one of {list(p.choices)}'
    if p.lo is not None:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                not math.isfinite(value) or not p.lo <= value <= p.hi:
            return f'{name} = {value!r} is out of range [{p.lo}, {p.hi}]{_unit(p.unit)}'
    if name == 'recording.topics' and not all(isinstance(t, str) and t for t in value):
        return f'{name} = {value!r} must be a list of topic names'
    if name == 'real_time_factor' and 0.0 < value < MIN_REAL_TIME_FACTOR:
        return f'{name} = {value!r} is below {MIN_REAL_TIME_FACTOR} (0 = as fast as possible)'
    if name == 'mesh_angle_rad' and math.isinf(value):
        return f'{name} = {value!r} is not an angle (NaN = random)'
    if name in ('recording.directory', 'recording.root') and '\0' in value:
        return f'{name} = {value!r} is not a directory path'
    if name == 'foxglove.host' and (not value or any(c.isspace() for c in value)):
        return f'{name} = {value!r} is not a host name or address'
    if name in ('shadow.joint_states_topic', 'health.state_file') and \
            (not isinstance(value, str) or '\0' in value):
        return f'{name} = {value!r} is not a topic or path'
    if name == 'shadow.joint_map':
        try:
            parse_mapping(value)
        except ConfigError as err:
            return str(err)
    if name == 'shadow.joint_states_topic' and not value:
        return f'{name} = {value!r} is not a topic name'
    if name == 'recording.directory' and not value:
        return f'{name} = {value!r} is not a directory path'
    return None


def recording_root(values: Mapping[str, Any]) -> str:
    """
    Return the directory recordings are confined to: ``recording.root`` or the start directory.

    :param values: the parameter values at start.
    :return: an absolute path with symbolic links resolved.
    """
    return os.path.realpath(values['recording.root'] or values['recording.directory'])


def directory_reason(directory: str, root: str) -> Optional[str]:
    """
    Check that ``directory`` lies in ``root`` (both with symbolic links resolved).

    :param directory: a ``recording.directory`` value (relative: to the working directory).
    :param root: the recording root.
    :return: None if inside, else a reason naming both.
    """
    real, top = os.path.realpath(directory), os.path.realpath(root)
    if os.path.commonpath([real, top]) != top:
        return f'recording.directory = {directory!r} is outside recording.root = {root!r}'
    return None


def run_time_reason(name: str, value: Any, start_values: Mapping[str, Any]) -> Optional[str]:
    """
    Check a change made at run time against the rules that confine a peer.

    A valid value (:func:`check_node_value`) may still be refused here: the command
    limits above their start values, a recording directory outside ``recording.root``.

    :param name: a name in :data:`NODE_PARAMS`.
    :param value: the proposed value.
    :param start_values: the parameter values at start.
    :return: None if allowed, else the reason.
    """
    if name in LOWER_ONLY and value > start_values[name]:
        p = NODE_PARAM_BY_NAME[name]
        return (f'{name} = {value!r}{_unit(p.unit)} is above its start value '
                f'{start_values[name]!r}{_unit(p.unit)}: at run time it can only be lowered')
    if name == 'recording.directory':
        return directory_reason(value, recording_root(start_values))
    return None


def each_table_alone(values: Mapping[str, Any],
                     changed: Iterable[str] = ()) -> Tuple[Mapping[str, Any], ...]:
    """
    Return the values to validate a friction table with, each list on its own.

    SetParameters sets one parameter at a time, so a new table of another length is
    inconsistent until its second list arrives. While the two lengths differ, each
    list is checked with a partner of its own length (``friction_coefficient`` as mu,
    0, 1, 2, ... rad/s as slip); the pair is checked at the next reset. A list that
    no partner can fit (one entry, slips not rising, a value out of range) is refused,
    and two lists set in one call are checked as the pair they are.

    :param values: parameter name -> value with both ``FRICTION_TABLE`` keys.
    :param changed: the names set in this call.
    :return: ``(values,)`` when the lengths agree, else two variants to validate.
    """
    slip_key, mu_key = FRICTION_TABLE
    slips, mus = tuple(values[slip_key] or ()), tuple(values[mu_key] or ())
    if len(slips) == len(mus) or set(FRICTION_TABLE) <= set(changed):
        return (values,)
    mu0 = values['model.cone.friction_coefficient']
    return ({**values, mu_key: (mu0,) * len(slips)},
            {**values, slip_key: tuple(float(k) for k in range(len(mus)))})


def model_mapping(values: Mapping[str, Any]) -> Dict[str, Any]:
    """
    Convert ROS parameter values of ``model.*`` keys into model values.

    :param values: parameter name -> value (ROS types: arrays as lists, unset as None).
    :return: the ``model.*`` entries with arrays as tuples and unset arrays empty.
    """
    out = {}
    for key, value in values.items():
        if key not in MODEL_SPECS:
            continue
        if isinstance(MODEL_SPECS[key].default, tuple):
            value = tuple(value) if value is not None else ()
        out[key] = value
    return out


def build_model(values: Mapping[str, Any]) -> Tuple[SynchroParams, InitialState]:
    """
    Build and validate model parameters and initial speeds from parameter values.

    :param values: parameter name -> value, containing every ``model.*`` key.
    :return: the model parameters and the initial state.
    :raises ConfigError: naming the first invalid parameter, its range and value.
    """
    params = SynchroParams.from_mapping(model_mapping(values))
    initial = InitialState(float(values['initial.input_speed_rad_s']),
                           float(values['initial.output_speed_rad_s']))
    return params, initial


def load_params_file(path: Path, node_names: Iterable[str] = ('synchro_twin',)) -> Dict[str, Any]:
    """
    Read a ROS parameter YAML file and return this node's parameters, flattened.

    :param path: the YAML file (``<node>: ros__parameters: {...}``).
    :param node_names: the section names that apply (node name, ``/ns/name``, ``/**``).
    :return: parameter name -> value; nested mappings become dotted names.
    :raises ConfigError: for an unreadable or malformed file, or unknown parameters.
    """
    doc = load_yaml(path, 'params file') or {}
    if not isinstance(doc, dict):
        raise ConfigError(f'params file {str(path)!r} is not a mapping')
    out: Dict[str, Any] = {}
    names = set(node_names) | {'/**'}
    for section, body in doc.items():
        if section not in names and section.lstrip('/') not in names:
            continue
        if not isinstance(body, dict) or not isinstance(body.get('ros__parameters'), dict):
            raise ConfigError(f'params file {str(path)!r}: section {section!r} has no '
                              'ros__parameters mapping')
        out.update(_flatten(body['ros__parameters']))
    unknown = sorted(k for k in out if k not in NODE_PARAM_BY_NAME and k not in MODEL_SPECS
                     and k != 'use_sim_time')
    if unknown:
        raise ConfigError(f'params file {str(path)!r}: unknown parameter(s) ' + ', '.join(unknown))
    return out


def coerce(name: str, value: Any) -> Any:
    """
    Convert a YAML or command-line value to the declared type of ``name``.

    Integers become floats for float parameters (``publish_rate_hz:=1000`` works).

    :param name: a node or model parameter name.
    :param value: the value as written.
    :return: the value with the declared type, or unchanged if it cannot be converted.
    """
    default = MODEL_SPECS[name].default if name in MODEL_SPECS else \
        NODE_PARAM_BY_NAME[name].default if name in NODE_PARAM_BY_NAME else None
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if isinstance(default, tuple) and isinstance(value, (list, tuple)):
        return [float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                for v in value]
    return value


def _flatten(mapping: Mapping[str, Any], prefix: str = '') -> Dict[str, Any]:
    out: Dict[str, Any] = {}
    for key, value in mapping.items():
        if isinstance(value, Mapping):
            out.update(_flatten(value, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out
