"""
Declare the ``synchro_twin`` parameters on a node, with descriptors and ranges.

The layering (built-in or preset, then params file, then ``--ros-args``) is done by
declaring the params-file values as defaults: rclpy applies command-line overrides
over declared defaults. A value rclpy refuses at declaration becomes one
:class:`~synchro_ros.errors.ConfigError` naming the parameter, its range and value.
"""

import math
from typing import Any, Collection, Dict, List, Optional, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              InvalidTopicNameException, ParameterException)
from rclpy.expand_topic_name import expand_topic_name
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.validate_full_topic_name import validate_full_topic_name
from synchro_ros import paths
from synchro_ros.errors import ConfigError
from synchro_ros.io.config import load_preset, Preset
from synchro_ros.ros import twin_params as tp

_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING,
          list: ParameterType.PARAMETER_STRING_ARRAY,
          tuple: ParameterType.PARAMETER_DOUBLE_ARRAY}


def _descriptor(name: str, default: Any, lo: Any, hi: Any, read_only: bool) -> ParameterDescriptor:
    kind = _TYPES[type(default)]
    desc = ParameterDescriptor(name=name, type=kind, description=tp.describe(name),
                               read_only=read_only)
    if lo is not None and kind == ParameterType.PARAMETER_DOUBLE and \
            math.isfinite(lo) and math.isfinite(hi):
        desc.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                        to_value=float(hi), step=0.0)]
    elif lo is not None and kind == ParameterType.PARAMETER_INTEGER:
        desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    return desc


def expand_topics(node: Node, topics: Sequence[str]) -> List[str]:
    """
    Return the absolute names of ``topics`` in the node's namespace, checked by rcl.

    :param node: the node whose name and namespace expand relative and private names.
    :param topics: topic names as given.
    :return: the expanded names, in order.
    :raises ConfigError: naming the first invalid name and what is wrong with it.
    """
    out = []
    for topic in topics:
        try:
            full = expand_topic_name(topic, node.get_name(), node.get_namespace())
            validate_full_topic_name(full)
        except (ValueError, InvalidTopicNameException) as err:
            why = str(err).splitlines()[0].split(' is invalid: ')[-1].split(', at /')[0]
            raise ConfigError(f'recording.topics: {topic!r} is not a valid topic name '
                              f'({why.removeprefix("Invalid topic name: ").rstrip(":")})'
                              ) from None
        out.append(full)
    return out


def topics_reason(node: Node, topics: Sequence[str],
                  allowed: Optional[Collection[str]] = None) -> Optional[str]:
    """
    Check ``recording.topics``: valid names and, at run time, only ``allowed`` ones.

    :param node: the twin node.
    :param topics: the proposed topic names.
    :param allowed: absolute names a run-time change may record; None for any.
    :return: None if acceptable, else the reason.
    """
    try:
        names = expand_topics(node, topics)
    except ConfigError as err:
        return str(err)
    outside = [t for t, n in zip(topics, names) if allowed is not None and n not in allowed]
    if outside:
        return (f'recording.topics: {", ".join(outside)} not allowed at run time (only '
                f"the twin's own topics, /diagnostics and those given at start)")
    return None


def _coerce_overrides(node: Node) -> None:
    """Turn integer command-line values of float parameters into floats."""
    # rclpy keeps the overrides (command line, constructor) in this private dict and
    # refuses `publish_rate_hz:=1000` for a double parameter; converting them here
    # is friendlier than a type error for a number everybody writes without a dot.
    overrides = getattr(node, '_parameter_overrides', None)
    if not isinstance(overrides, dict):
        return
    for name, param in list(overrides.items()):
        value = tp.coerce(name, param.value)
        if value is not param.value:
            overrides[name] = Parameter(name, value=value)


def _override(node: Node, name: str, default: Any) -> Any:
    param = getattr(node, '_parameter_overrides', {}).get(name)
    return default if param is None else param.value


def _declare(node: Node, name: str, default: Any, lo: Any, hi: Any,
             read_only: bool = False) -> Any:
    """Declare one parameter; return its value; ConfigError if rclpy refuses it."""
    desc = _descriptor(name, default, lo, hi, read_only)
    try:
        if isinstance(default, tuple) and not default:
            param = node.declare_parameter(name, Parameter.Type.DOUBLE_ARRAY, desc)
        else:
            value = list(default) if isinstance(default, tuple) else default
            param = node.declare_parameter(name, value, desc)
    except InvalidParameterTypeException:
        value = _override(node, name, default)
        raise ConfigError(f'parameter {name} = {value!r} has the wrong type: expected '
                          f'{type(default).__name__}, range {tp.range_text(name)}') from None
    except (InvalidParameterValueException, ParameterException):
        value = _override(node, name, default)
        raise ConfigError(f'parameter {name} = {value!r} is out of range '
                          f'{tp.range_text(name)}') from None
    return param.value


def declare_all(node: Node) -> Dict[str, Any]:
    """
    Declare every node and model parameter of the twin.

    :param node: the twin node.
    :return: the preset name and source under ``'_preset'`` plus name -> value.
    :raises ConfigError: for a bad params file, preset or value (naming it).
    """
    _coerce_overrides(node)
    values: Dict[str, Any] = {}
    values['params_file'] = _declare(node, 'params_file', '', None, None, True)
    path = values['params_file'] or str(paths.config_file('synchro_twin.yaml'))
    file_values = {}
    if values['params_file'] or paths.config_file('synchro_twin.yaml').is_file():
        names = (node.get_name(), node.get_fully_qualified_name())
        file_values = {k: tp.coerce(k, v) for k, v in tp.load_params_file(path, names).items()}
    preset_name = _declare(node, 'preset', file_values.get('preset', 'passenger_car'),
                           None, None, True)
    preset: Preset = load_preset(preset_name)
    values['preset'] = preset_name
    model_defaults = preset.params.to_mapping()
    for key, spec in tp.MODEL_SPECS.items():
        default = file_values.get(key, model_defaults[key])
        if isinstance(spec.default, tuple):
            default = tuple(default)
        elif isinstance(spec.default, float):
            default = float(default)
        values[key] = _declare(node, key, default, spec.min, spec.max)
    preset_initial = {'initial.input_speed_rad_s': preset.initial.input_speed_rad_s,
                      'initial.output_speed_rad_s': preset.initial.output_speed_rad_s}
    for p in tp.NODE_PARAMS:
        if p.name in values:
            continue
        default = file_values.get(p.name, preset_initial.get(p.name, p.default))
        values[p.name] = _declare(node, p.name, default, p.lo, p.hi, p.applies == tp.START)
        reason = tp.check_node_value(p.name, values[p.name])
        if reason:
            raise ConfigError(f'parameter {reason}')
    _check_start(node, values)
    values['_preset'] = preset
    values['_params_file'] = path if file_values else ''
    return values


def _check_start(node: Node, values: Dict[str, Any]) -> None:
    """Refuse start values that no run-time change could fix (topics, directory)."""
    reason = topics_reason(node, values['recording.topics'])
    reason = reason or tp.directory_reason(values['recording.directory'],
                                           tp.recording_root(values))
    if reason:
        raise ConfigError(f'parameter {reason}')
