"""
Model presets from YAML: ``config/<name>.yaml`` or a path, plus overrides.

A preset file has ``model:`` (the groups of ``SynchroParams``), ``initial:`` (speeds
at reset) and ``shift:`` (the default knob force).
"""

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional

from synchro_ros import paths
from synchro_ros.errors import ConfigError
from synchro_ros.model import InitialState, SynchroParams
import yaml

PRESETS = ('passenger_car', 'heavy_truck')


@dataclass(frozen=True)
class Preset:
    """A loaded preset: parameters, initial speeds, default knob force and its source."""

    name: str
    params: SynchroParams
    initial: InitialState
    knob_force_n: float
    source: str


def preset_path(name_or_path: str) -> Path:
    """
    Return the YAML file of a preset name or an explicit path.

    :raises ConfigError: for an unknown preset or a missing file
    """
    if name_or_path in PRESETS:
        return paths.config_file(name_or_path)
    path = Path(name_or_path)
    if path.suffix in ('.yaml', '.yml') and path.is_file():
        return path
    raise ConfigError(f'preset {name_or_path!r} is neither one of {list(PRESETS)} nor a '
                      'readable .yaml file')


def load_preset(name_or_path: str = 'passenger_car',
                overrides: Optional[Mapping[str, Any]] = None) -> Preset:
    """
    Load a preset and apply ``model.<group>.<name>`` overrides.

    :raises ConfigError: for unreadable YAML, unknown keys or invalid values
    """
    path = preset_path(name_or_path)
    try:
        doc = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as err:
        raise ConfigError(f'cannot read preset {str(path)!r}: {err}') from None
    if not isinstance(doc, dict):
        raise ConfigError(f'preset {str(path)!r} is not a mapping')
    unknown = set(doc) - {'preset', 'model', 'initial', 'shift'}
    if unknown:
        raise ConfigError(f'unknown top-level key(s) in {str(path)!r}: {sorted(unknown)}')
    params = SynchroParams.from_mapping(doc.get('model') or {})
    if overrides:
        params = SynchroParams.from_mapping(overrides, base=params)
    ini = doc.get('initial') or {}
    try:
        initial = InitialState(float(ini.get('input_speed_rad_s', 300.0)),
                               float(ini.get('output_speed_rad_s', 210.0)))
        force = float((doc.get('shift') or {}).get('knob_force_n', 70.0))
    except (TypeError, ValueError) as err:
        raise ConfigError(f'bad initial/shift value in {str(path)!r}: {err}') from None
    return Preset(str(doc.get('preset', path.stem)), params, initial, force, str(path))
