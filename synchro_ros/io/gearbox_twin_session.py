"""
What the live gearbox (``synchro_gearbox``) publishes and records, free of rclpy.

``joint_states`` of a gearbox: see :func:`joint_names` and :func:`joint_arrays`.  A
session of the live gearbox holds, beside the graph's topics, three channels of the
node's own (not published on the graph), so that it re-simulates exactly:

- ``<node>/gearbox_config`` (std_msgs/msg/String, JSON) at start and every reset:
  ``mode`` = ``gearbox``, the gearbox parameters, the initial gear and output speed,
  seed, mesh angle and the node's simulation time then (``time_offset_s``);
- ``<node>/gearbox_command`` (std_msgs/msg/Float64MultiArray) ``[t_start_s, dt_s,
  shift_force_n, select_force_n, clutch, throttle_nm]``: the inputs the model took (the
  actuator's and the driver's summed) from ``t_start_s`` on, in steps of ``dt_s``,
  until the next record; ``dt_s = 0`` marks the end.  Written when the inputs change;
- ``<node>/gearbox_close`` (std_msgs/msg/String, JSON ``{"t_s", "outcome",
  "to_gear"}``): a shift the node ended after the step ending at ``t_s`` (actuator
  timeout, a shift to neutral).
"""

import json
import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

from synchro_ros.errors import ConfigError, one_line, SessionFileError, short_repr
from synchro_ros.io import cdr
from synchro_ros.io.twin_session import MAX_KNOB_FORCE_N, MAX_STEP_S, MIN_STEP_S
from synchro_ros.model.gearbox import Gearbox
from synchro_ros.model.gearbox_gate import rail_of
from synchro_ros.model.gearbox_params import GearboxParams
from synchro_ros.model.state import MAX_SPEED_RAD_S, TH_D, TH_O, V_SL, W_D, W_O, W_SR

COMMAND_FIELDS = ('t_start_s', 'dt_s', 'shift_force_n', 'select_force_n', 'clutch',
                  'throttle_nm')
# The actuator's largest shift or select force; with the lever's (at most
# MAX_KNOB_FORCE_N) the largest force a record may hold: beyond, it is damaged.
MAX_ACTUATOR_FORCE_N = 1000.0
MAX_COMMAND_FORCE_N = MAX_KNOB_FORCE_N + MAX_ACTUATOR_FORCE_N


def config_topic(node: str) -> str:
    """Return the configuration channel of a gearbox node's full name."""
    return node.rstrip('/') + '/gearbox_config'


def command_topic(node: str) -> str:
    """Return the input channel of a gearbox node's full name."""
    return node.rstrip('/') + '/gearbox_command'


def close_topic(node: str) -> str:
    """Return the channel of the shifts the node ended itself."""
    return node.rstrip('/') + '/gearbox_close'


def sleeve_name(params: GearboxParams, sleeve: int) -> str:
    """Return the joint name of a sleeve, e.g. ``sleeve_1_2`` (``sleeve_7`` alone)."""
    low = 2 * sleeve + 1
    return f'sleeve_{low}_{low + 1}' if low + 1 <= params.n_gears else f'sleeve_{low}'


def joint_names(params: GearboxParams) -> Tuple[str, ...]:
    """Return the joint names of the live gearbox's ``joint_states``."""
    n = params.n_gears
    return (('engine', 'input_shaft') + tuple(f'idler_{m}' for m in range(1, n + 1))
            + tuple(f'ring_{m}' for m in range(1, n + 1))
            + tuple(sleeve_name(params, k) for k in range(params.n_sleeves))
            + ('selector', 'output_shaft', 'driveline'))


def joint_arrays(box: Gearbox) -> Tuple[List[float], List[float], List[float]]:
    """
    Return position, velocity and effort in :func:`joint_names` order.

    Shafts, idlers and rings: speed [rad/s]; ``output_shaft`` and ``driveline`` also
    their angle (the rest 0: not tracked).  A ring turns with the hub (keyed to the
    sleeve) except the one of the active synchronizer, whose own speed is given.
    Sleeves and selector: position [m] (+ towards the odd gear; selector across the
    planes, 0 at the neutral plane), axial speed [m/s]; the moving sleeve's effort is
    its axial force [N].
    """
    p, y, n = box.p, box.sync.y, box.p.n_gears
    w_in, w_o = box.input_speed_rad_s, float(y[W_O])
    rings = [w_o] * n
    rings[box.active - 1] = float(y[W_SR])
    sleeves = box.rail_positions_m()
    sleeve_v, sleeve_f = [0.0] * p.n_sleeves, [0.0] * p.n_sleeves
    rail = rail_of(box.active, n)
    if box.phase in ('engaging', 'clash'):
        sleeve_v[rail.sleeve] = rail.sign * float(y[V_SL])
        sleeve_f[rail.sleeve] = rail.sign * float(box.sync.F[1])
    elif box.phase in ('pull_out', 'crossing'):
        sleeve_v[rail.sleeve] = rail.sign * box.sleeve.velocity_m_s
    idlers = [box.idler_speed_rad_s(m) for m in range(1, n + 1)]
    zeros = [0.0] * (2 + 2 * n)
    position = zeros + sleeves + [box.selector.position_m, float(y[TH_O]), float(y[TH_D])]
    velocity = [box.engine_speed_rad_s, w_in] + idlers + rings + sleeve_v + \
        [box.selector.velocity_m_s, w_o, float(y[W_D])]
    effort = zeros + sleeve_f + [0.0, 0.0, 0.0]
    return position, velocity, effort


def parse_gear(text: str, n_gears: int) -> Optional[int]:
    """
    Return the gear of ``N`` / ``1`` ... ``n_gears`` (None for neutral).

    :raises ConfigError: for anything else
    """
    value = str(text).strip()
    if value.upper() == 'N':
        return None
    if value.isdigit() and 1 <= int(value) <= n_gears:
        return int(value)
    raise ConfigError(f'{short_repr(text, 40)} is not a gear (N, 1 ... {n_gears})')


def encode_config(params: GearboxParams, preset: str, gear: Optional[int],
                  output_speed_rad_s: float, seed: int, mesh_angle_rad: Optional[float],
                  time_offset_s: float) -> bytes:
    """Return the ``gearbox_config`` message of a fresh model."""
    doc = {'mode': 'gearbox', 'preset': preset, 'model_parameters': params.to_mapping(),
           'initial': {'gear': gear, 'output_speed_rad_s': output_speed_rad_s},
           'seed': seed, 'mesh_angle_rad': mesh_angle_rad, 'time_offset_s': time_offset_s}
    return cdr.encode_string(json.dumps(doc, sort_keys=True))


def _number(value: Any, what: str, lo: float = -math.inf, hi: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value) or not lo <= value <= hi:
        raise SessionFileError(f'gearbox_config: {what} = {short_repr(value)} is not a '
                               f'finite number in [{lo:g}, {hi:g}]')
    return float(value)


def _json(data: bytes, what: str) -> Any:
    try:
        return json.loads(cdr.decode_string(data))
    except (ValueError, RecursionError, IndexError) as err:
        raise SessionFileError(f'{what} is not JSON ({one_line(err, 80)})') from None


def decode_config(data: bytes) -> Dict[str, Any]:
    """
    Read a ``gearbox_config`` message, every field validated (``params`` built).

    :raises SessionFileError: for anything that is not such a record
    """
    doc = _json(data, 'gearbox_config')
    if not isinstance(doc, dict) or doc.get('mode') != 'gearbox' or \
            not isinstance(doc.get('model_parameters'), dict) or \
            not isinstance(doc.get('initial'), dict):
        raise SessionFileError('gearbox_config is not an object with mode gearbox, '
                               'model_parameters and initial')
    try:
        doc['params'] = GearboxParams.from_mapping(doc['model_parameters'])
    except (ConfigError, TypeError, AttributeError, ValueError) as err:
        raise SessionFileError(f'gearbox_config: {one_line(err, 200)}') from None
    ini = doc['initial']
    gear = ini.get('gear')
    if gear is not None and (isinstance(gear, bool) or not isinstance(gear, int) or
                             not 1 <= gear <= doc['params'].n_gears):
        raise SessionFileError(f'gearbox_config: initial gear {short_repr(gear)} is not '
                               f'null or 1 ... {doc["params"].n_gears}')
    doc['gear'] = gear
    doc['output_speed_rad_s'] = _number(ini.get('output_speed_rad_s'),
                                        'initial.output_speed_rad_s', 0.0, MAX_SPEED_RAD_S)
    mesh = doc.get('mesh_angle_rad')
    doc['mesh_angle_rad'] = None if mesh is None else _number(mesh, 'mesh_angle_rad')
    seed = doc.get('seed', 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2 ** 63:
        raise SessionFileError(f'gearbox_config: seed = {short_repr(seed)} is not an '
                               'integer in [0, 2**63)')
    doc['time_offset_s'] = _number(doc.get('time_offset_s'), 'time_offset_s', 0.0)
    return doc


def encode_command(values: Sequence[float]) -> bytes:
    """Return a ``gearbox_command`` message (the fields of :data:`COMMAND_FIELDS`)."""
    return cdr.encode_float64_array(values)


def decode_command(data: bytes) -> Tuple[float, ...]:
    """
    Read a ``gearbox_command`` message.

    :raises SessionFileError: unless six finite numbers, ``t_start_s >= 0``, ``dt_s``
        0 or in [MIN_STEP_S, MAX_STEP_S], ``clutch`` in [0, 1] and the forces within
        +-MAX_COMMAND_FORCE_N
    """
    try:
        values = tuple(cdr.decode_float64_array(data))
    except (ValueError, IndexError) as err:
        raise SessionFileError(f'gearbox_command is damaged ({one_line(err, 80)})') from None
    if len(values) != len(COMMAND_FIELDS) or not all(math.isfinite(v) for v in values):
        raise SessionFileError(f'gearbox_command {short_repr(values)} is not '
                               f'{len(COMMAND_FIELDS)} finite numbers')
    t, dt, shift_n, select_n, clutch = values[:5]
    if t < 0 or not (dt == 0 or MIN_STEP_S <= dt <= MAX_STEP_S) or not 0 <= clutch <= 1 \
            or max(abs(shift_n), abs(select_n)) > MAX_COMMAND_FORCE_N:
        raise SessionFileError(f'gearbox_command at t = {t:g} s: step {dt:g} s, clutch '
                               f'{clutch:g} or force {shift_n:g} / {select_n:g} N out of '
                               'range')
    return values


def encode_close(t_s: float, outcome: str, to_gear: Optional[int]) -> bytes:
    """Return a ``gearbox_close`` message."""
    return cdr.encode_string(json.dumps({'t_s': t_s, 'outcome': outcome, 'to_gear': to_gear}))


def decode_close(data: bytes) -> Tuple[float, str, Optional[int]]:
    """
    Read a ``gearbox_close`` message: (t_s, outcome, to_gear).

    :raises SessionFileError: for anything else
    """
    doc = _json(data, 'gearbox_close')
    if not isinstance(doc, dict) or not isinstance(doc.get('outcome'), str):
        raise SessionFileError('gearbox_close is not an object with an outcome')
    gear = doc.get('to_gear')
    if gear is not None and (isinstance(gear, bool) or not isinstance(gear, int)):
        raise SessionFileError(f'gearbox_close: to_gear {short_repr(gear)} is not a gear')
    return _number(doc.get('t_s'), 'gearbox_close t_s', 0.0), doc['outcome'], gear
