"""
Parameter table of ``synchro_gearbox`` and its validation, free of rclpy.

Every parameter is read at start (``~/reset`` rebuilds the gearbox from the same
values); none changes at run time.  Entries are :class:`NodeParam` like the twin's.
"""

import math
from typing import Any, Dict, Mapping, Optional, Tuple

from synchro_ros.errors import ConfigError
from synchro_ros.io.gearbox_config import GEARBOX_PRESETS
from synchro_ros.io.gearbox_twin_session import MAX_ACTUATOR_FORCE_N
from synchro_ros.io.twin_session import MAX_KNOB_FORCE_N
from synchro_ros.model.gearbox_actuator import ActuatorParams
from synchro_ros.model.state import MAX_SPEED_RAD_S
from synchro_ros.ros.twin_params import NodeParam, RESET, START

DEFAULT_RECORDED_TOPICS = ('joint_states', 'gear', 'shift_report', 'gear_request',
                           'lever_force', 'clutch', '/diagnostics')

GEARBOX_PARAMS: Tuple[NodeParam, ...] = (
    NodeParam('gearbox.preset', 'passenger_car_6speed', '-', None, None,
              f'gearbox preset: one of {list(GEARBOX_PRESETS)} or a path to a gearbox YAML',
              applies=START),
    NodeParam('initial.gear', 'N', '-', None, None,
              'gear engaged at start and reset: N or 1 ... the top gear', applies=RESET),
    NodeParam('initial.output_speed_rad_s', math.nan, 'rad/s', None, None,
              "output shaft speed at start and reset; NaN = the preset's", applies=RESET),
    NodeParam('publish_rate_hz', 1000.0, 'Hz', 1.0, 2000.0,
              'joint_states rate and model step (simulation time)', applies=START),
    NodeParam('real_time_factor', 1.0, '-', 0.0, 100.0,
              'simulation seconds per wall second, 0 or at least 0.01; 0 = as fast as '
              'possible', applies=START),
    NodeParam('seed', 0, '-', 0, 2 ** 31 - 1, 'seed of the mesh angles drawn per engagement',
              applies=RESET),
    NodeParam('mesh_angle_rad', math.nan, 'rad', None, None,
              'one mesh angle for every engagement; NaN = drawn', applies=RESET),
    NodeParam('command_timeout_s', 0.5, 's', 0.0, 3600.0,
              'lever_force falls back to zero when none arrived for this long; 0 = never',
              applies=START),
    NodeParam('command.max_lever_force_n', 1000.0, 'N', 1.0, MAX_KNOB_FORCE_N,
              'lever_force components beyond +-this are rejected', applies=START),
    # The actuator's profile: NaN = the preset's shift plan (shift: knob_force_n, ...).
    NodeParam('actuator.shift_force_n', math.nan, 'N', 1.0, MAX_ACTUATOR_FORCE_N,
              'shift actuator: shift-axis force at the knob, pull and push; NaN = the '
              "preset's knob_force_n", applies=START),
    NodeParam('actuator.select_force_n', math.nan, 'N', 1.0, MAX_ACTUATOR_FORCE_N,
              "shift actuator: select-axis force at the knob; NaN = the preset's",
              applies=START),
    NodeParam('actuator.force_rate_n_per_s', math.nan, 'N/s', 1.0, 1e6,
              "shift actuator: rise of the shift force; NaN = the preset's", applies=START),
    NodeParam('actuator.clutch_time_s', math.nan, 's', 0.0, 2.0,
              "shift actuator: clutch opening and closing time; NaN = the preset's",
              applies=START),
    NodeParam('actuator.settle_s', math.nan, 's', 0.0, 10.0,
              'shift actuator: time after engagement before the next request; NaN = the '
              "preset's", applies=START),
    NodeParam('actuator.timeout_s', math.nan, 's', 0.01, 30.0,
              'shift actuator: a shift not done by then is ended and reported; NaN = the '
              "preset's max_shift_s", applies=START),
    NodeParam('actuator.operates_clutch', True, '-', None, None,
              'shift actuator opens the clutch for its shifts (an AMT); false: only the '
              'clutch topic does', applies=START),
    NodeParam('recording.enabled', False, '-', None, None,
              'record the session from start (also ~/start_recording)', applies=START),
    NodeParam('recording.directory', '.', '-', None, None,
              'the directory session files are created in', applies=START),
    NodeParam('recording.topics', list(DEFAULT_RECORDED_TOPICS), '-', None, None,
              'topics recorded (relative names resolve in the namespace)', applies=START),
    NodeParam('recording.compression', 'zstd', '-', None, None,
              'chunk compression of session files', ('zstd', 'lz4', 'none'), START),
    NodeParam('recording.max_loss_s', 1.0, 's', 0.01, 3600.0,
              'most recorded data a crash may lose', applies=START),
)
GEARBOX_PARAM_BY_NAME: Dict[str, NodeParam] = {p.name: p for p in GEARBOX_PARAMS}
# actuator.<key> -> the preset's shift plan key it defaults to
ACTUATOR_PLAN_KEYS = {'shift_force_n': 'knob_force_n', 'select_force_n': 'select_force_n',
                      'force_rate_n_per_s': 'force_rate_n_per_s',
                      'clutch_time_s': 'clutch_time_s', 'settle_s': 'settle_s',
                      'timeout_s': 'max_shift_s'}


def check_value(name: str, value: Any) -> Optional[str]:
    """
    Check one parameter value (already of the declared ROS type).

    :return: None if valid, else a reason naming parameter, range and value.
    """
    p = GEARBOX_PARAM_BY_NAME[name]
    if name.startswith('actuator.') and isinstance(value, float) and math.isnan(value):
        return None   # the preset's
    if p.choices and value not in p.choices:
        return f'{name} = {value!r} is not one of {list(p.choices)}'
    if p.lo is not None and (isinstance(value, bool) or not isinstance(value, (int, float))
                             or not math.isfinite(value) or not p.lo <= value <= p.hi):
        unit = '' if p.unit == '-' else f' {p.unit}'
        return f'{name} = {value!r} is out of range [{p.lo}, {p.hi}]{unit}'
    if name == 'real_time_factor' and 0.0 < value < 0.01:
        return f'{name} = {value!r} is below 0.01 (0 = as fast as possible)'
    if name == 'initial.output_speed_rad_s' and not (
            math.isnan(value) or 0.0 <= value <= MAX_SPEED_RAD_S):
        return f'{name} = {value!r} is out of range [0, {MAX_SPEED_RAD_S}] rad/s (NaN: preset)'
    if name == 'mesh_angle_rad' and math.isinf(value):
        return f'{name} = {value!r} is not an angle (NaN = drawn)'
    if name == 'recording.topics' and not all(isinstance(t, str) and t for t in value):
        return f'{name} = {value!r} must be a list of topic names'
    if name in ('recording.directory', 'gearbox.preset') and (not value or '\0' in value):
        return f'{name} = {value!r} is not a name or path'
    return None


def check_all(values: Mapping[str, Any]) -> None:
    """
    Check every value, then the combinations.

    :raises ConfigError: naming the first bad parameter, its range and value
    """
    for name in GEARBOX_PARAM_BY_NAME:
        reason = check_value(name, values[name])
        if reason:
            raise ConfigError(reason)


def actuator_params(values: Mapping[str, Any], plan: Mapping[str, float]) -> ActuatorParams:
    """
    Return the shift actuator's parameters: the ``actuator.*`` values, NaN ones from ``plan``.

    :param plan: the preset's shift plan (``shift:`` of the preset); a key it lacks
        keeps the built-in default of :class:`ActuatorParams`.
    :raises ConfigError: if a preset value is out of the actuator's range
    """
    chosen: Dict[str, Any] = {'operates_clutch': values['actuator.operates_clutch']}
    for key, plan_key in ACTUATOR_PLAN_KEYS.items():
        value = values[f'actuator.{key}']
        if math.isnan(value):
            if plan_key not in plan:
                continue
            value = plan[plan_key]
        chosen[key] = value
    return ActuatorParams(**chosen)
