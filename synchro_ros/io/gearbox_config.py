"""
Gearbox presets from YAML: ``config/<name>.yaml`` or a path, plus overrides.

A gearbox preset has ``model:`` (the groups of ``GearboxParams``: gearbox, clutch,
engine, selector, the shared synchronizer groups and ``gear_<m>`` side overrides),
``initial:`` (``output_speed_rad_s``) and ``shift:`` (the fields of ``ShiftPlan``).
"""

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping, Optional

from synchro_ros import paths
from synchro_ros.errors import ConfigError, one_line, short_repr
from synchro_ros.io.config import _section, preset_document
from synchro_ros.model.gearbox_params import GearboxParams
from synchro_ros.model.gearbox_runner import ShiftPlan

GEARBOX_PRESETS = ('passenger_car_6speed', 'heavy_truck_gearbox')
PLAN_KEYS = tuple(f.name for f in fields(ShiftPlan))


@dataclass(frozen=True)
class GearboxPreset:
    """A loaded gearbox preset: parameters, shift plan values, start speed, source."""

    name: str
    params: GearboxParams
    plan: Mapping[str, float]
    output_speed_rad_s: float
    source: str


def gearbox_preset_path(name_or_path: str) -> Path:
    """
    Return the YAML file of a gearbox preset name or an explicit path.

    :raises ConfigError: for an unknown preset or a missing file
    """
    if name_or_path in GEARBOX_PRESETS:
        return paths.config_file(name_or_path)
    path = Path(name_or_path)
    if path.suffix in ('.yaml', '.yml') and path.is_file():
        return path
    raise ConfigError(f'gearbox preset {short_repr(name_or_path, 120)} is neither one of '
                      f'{list(GEARBOX_PRESETS)} nor a readable .yaml file')


def _params(mapping: Mapping[str, Any], base: Optional[GearboxParams] = None) -> GearboxParams:
    try:
        return GearboxParams.from_mapping(mapping, base=base)
    except ConfigError as err:
        raise ConfigError(one_line(err, 300)) from None
    except (TypeError, AttributeError) as err:
        raise ConfigError(f'malformed gearbox parameters: {one_line(err)}') from None


def override_params(params: GearboxParams, mapping: Mapping[str, Any]) -> GearboxParams:
    """
    Return ``params`` with the ``model.<group>.<name>`` values of ``mapping`` applied.

    :raises ConfigError: for unknown or derived keys and invalid values (one line)
    """
    return _params(mapping, base=params)


def load_gearbox_preset(name_or_path: str = 'passenger_car_6speed',
                        overrides: Optional[Mapping[str, Any]] = None) -> GearboxPreset:
    """
    Load a gearbox preset and apply ``model.<group>.<name>`` overrides.

    :raises ConfigError: for unreadable YAML, unknown keys or invalid values
    """
    path = gearbox_preset_path(name_or_path)
    doc, where = preset_document(path, 'gearbox preset')
    params = _params(_section(doc, 'model', where))
    if overrides:
        params = override_params(params, overrides)
    shift = _section(doc, 'shift', where)
    bad = sorted(set(map(str, shift)) - set(PLAN_KEYS))
    if bad:
        raise ConfigError(f'unknown shift key(s) in {where}: {short_repr(bad, 200)}')
    try:
        plan = {k: float(v) for k, v in shift.items()}
        speed = float(_section(doc, 'initial', where).get('output_speed_rad_s', 40.0))
    except (TypeError, ValueError) as err:
        raise ConfigError(f'bad initial/shift value in {where}: {one_line(err)}') from None
    return GearboxPreset(one_line(doc.get('preset', path.stem), 100), params, plan, speed,
                         str(path))
