"""
Model presets from YAML: ``config/<name>.yaml`` or a path, plus overrides.

A preset file has ``model:`` (the groups of ``SynchroParams``), ``initial:`` (speeds
at reset) and ``shift:`` (the default knob force).

:func:`load_yaml` is the one way the project reads a YAML file (presets, ``--model``,
the twin's ``params_file``): at most :data:`MAX_YAML_BYTES`, UTF-8, the safe subset,
and no anchors or aliases (a 1 kB alias bomb would otherwise expand to gigabytes).
"""

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional, Tuple

from synchro_ros import paths
from synchro_ros.errors import ConfigError, one_line, short_repr
from synchro_ros.model import InitialState, SynchroParams
import yaml

PRESETS = ('passenger_car', 'heavy_truck')
MAX_YAML_BYTES = 1 << 20


class _NoAliasLoader(yaml.SafeLoader):
    """The safe loader, refusing anchors (``&name``) and aliases (``*name``)."""

    def compose_node(self, parent, index):  # noqa: D102 - PyYAML's Composer hook
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent) or getattr(event, 'anchor', None):
            raise yaml.composer.ComposerError(
                None, None, 'YAML anchors and aliases (&name, *name) are not allowed',
                event.start_mark)
        return super().compose_node(parent, index)


def load_yaml(path: Path, what: str = 'YAML file') -> Any:
    """
    Read one YAML document: bounded size, UTF-8, safe tags, no anchors or aliases.

    :param path: the file.
    :param what: how errors name it, e.g. ``preset`` or ``params file``.
    :return: the document (None for an empty file).
    :raises ConfigError: one line, for an unreadable, oversized or malformed file.
    """
    name = short_repr(str(path), 120)
    try:
        with open(path, 'rb') as stream:
            raw = stream.read(MAX_YAML_BYTES + 1)
    except OSError as err:
        raise ConfigError(f'cannot read {what} {name}: {err.strerror or err}') from None
    if len(raw) > MAX_YAML_BYTES:
        raise ConfigError(f'{what} {name} is larger than {MAX_YAML_BYTES} bytes')
    try:
        text = raw.decode('utf-8')
    except UnicodeDecodeError as err:
        raise ConfigError(f'{what} {name} is not UTF-8 text (byte {err.start})') from None
    try:
        return yaml.load(text, Loader=_NoAliasLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as err:
        raise ConfigError(f'cannot read {what} {name}: {one_line(err)}') from None
    except RecursionError:
        raise ConfigError(f'cannot read {what} {name}: nested too deeply') from None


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
    raise ConfigError(f'preset {short_repr(name_or_path, 120)} is neither one of '
                      f'{list(PRESETS)} nor a readable .yaml file')


def _section(doc: Mapping[str, Any], key: str, where: str) -> Mapping[str, Any]:
    value = doc.get(key)
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(f'{key!r} in {where} must be a mapping, got '
                          f'{type(value).__name__} {short_repr(value)}')
    return value


def _params(mapping: Mapping[str, Any], base: Optional[SynchroParams] = None) -> SynchroParams:
    """Return ``SynchroParams.from_mapping`` with its message kept to one short line."""
    try:
        return SynchroParams.from_mapping(mapping, base=base)
    except ConfigError as err:
        raise ConfigError(one_line(err, 300)) from None
    except (TypeError, AttributeError) as err:
        raise ConfigError(f'malformed model parameters: {one_line(err)}') from None


def preset_document(path: Path, kind: str) -> Tuple[dict, str]:
    """
    Return the top-level mapping of a preset file of ``kind`` and its name for errors.

    :raises ConfigError: for unreadable YAML, a document that is not a mapping or
        top-level keys other than preset, model, initial and shift
    """
    where = short_repr(str(path), 120)
    doc = load_yaml(path, kind) or {}
    if not isinstance(doc, dict):
        raise ConfigError(f'{kind} {where} is not a mapping')
    unknown = set(map(str, doc)) - {'preset', 'model', 'initial', 'shift'}
    if unknown:
        raise ConfigError(f'unknown top-level key(s) in {where}: '
                          f'{short_repr(sorted(unknown), 200)}')
    return doc, where


def load_preset(name_or_path: str = 'passenger_car',
                overrides: Optional[Mapping[str, Any]] = None) -> Preset:
    """
    Load a preset and apply ``model.<group>.<name>`` overrides.

    :raises ConfigError: for unreadable YAML, unknown keys or invalid values
    """
    path = preset_path(name_or_path)
    doc, where = preset_document(path, 'preset')
    params = _params(_section(doc, 'model', where))
    if overrides:
        params = _params(overrides, base=params)
    ini = _section(doc, 'initial', where)
    try:
        initial = InitialState(float(ini.get('input_speed_rad_s', 300.0)),
                               float(ini.get('output_speed_rad_s', 210.0)))
        force = float(_section(doc, 'shift', where).get('knob_force_n', 70.0))
    except (TypeError, ValueError) as err:
        raise ConfigError(f'bad initial/shift value in {where}: {one_line(err)}') from None
    return Preset(one_line(doc.get('preset', path.stem), 100), params, initial, force,
                  str(path))
