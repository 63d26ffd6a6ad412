"""
The Foxglove layout of the twin's topics, for a twin in any namespace.

:func:`layout` builds the layout (Foxglove's JSON: ``configById``, ``layout``); the
shipped ``foxglove/synchro_twin_layout.json`` is ``layout('/')``, and
``synchro_info --foxglove-layout NS [--out FILE]`` writes one for a twin under ``/NS``.
Panels: plots of the clutch-gear and output-shaft speeds, sleeve position, sleeve force
with the knob-force command and cone torque (``joint_states`` by joint index, in the
order of :data:`~synchro_ros.io.twin_session.JOINT_NAMES`), the phase as state
transitions, ``/diagnostics`` (global: all of it for the root namespace, else filtered
to the twin by its ``hardware_id``, the fully qualified node name) and the last shift
report. Panel titles are Foxglove's
``foxglovePanelTitle`` key.
"""

import json
from pathlib import Path
import re
from typing import Any, Dict, Optional, Tuple

from synchro_ros.errors import ConfigError
from synchro_ros.io.twin_session import JOINT_NAMES

_NAME = r'[A-Za-z_][A-Za-z0-9_]*'
_NAMESPACE_RE = re.compile(rf'^(/{_NAME})*/?$')
_NODE_RE = re.compile(rf'^{_NAME}$')
_COLORS = ('#1f77b4', '#ff7f0e', '#2ca02c', '#d62728', '#9467bd', '#8c564b')
_PLOT_STYLE = {'showXAxisLabels': True, 'showYAxisLabels': True, 'showLegend': True,
               'legendDisplay': 'floating', 'showPlotValuesInLegend': True, 'isSynced': True,
               'xAxisVal': 'timestamp', 'sidebarDimension': 240, 'followingViewWidth': 2}
# Plot panels: id, title, y-axis unit, (series: field path, label).
_PLOTS: Tuple[Tuple[str, str, str, Tuple[Tuple[str, str], ...]], ...] = (
    ('speeds', 'Speeds [rad/s]: clutch gear and output shaft', 'rad/s',
     (('joint_states.velocity[clutch_gear]', 'clutch_gear ω [rad/s]'),
      ('joint_states.velocity[output_shaft]', 'output_shaft ω [rad/s]'))),
    ('sleeve_position', 'Sleeve position [m]', 'm',
     (('joint_states.position[sleeve]', 'sleeve x [m]'),)),
    ('sleeve_force', 'Sleeve force and knob force [N]', 'N',
     (('joint_states.effort[sleeve]', 'sleeve axial force [N]'),
      ('shift_force.data', 'knob force command [N]'))),
    ('cone_torque', 'Cone friction torque on the clutch gear [N·m]', 'N·m',
     (('joint_states.effort[clutch_gear]', 'cone torque [N·m]'),)),
)


def normalize_namespace(namespace: str) -> str:
    """
    Return ``namespace`` as an absolute ROS namespace without a trailing slash.

    :param namespace: ``/``, ``/demo``, ``demo`` or ``/a/b/``.
    :return: ``''`` for the root namespace, else ``/a/b``.
    :raises ConfigError: if it is not a valid ROS namespace.
    """
    absolute = namespace if namespace.startswith('/') else '/' + namespace
    if not _NAMESPACE_RE.match(absolute):
        raise ConfigError(f'namespace {namespace!r} is not a ROS namespace '
                          '(/NAME/NAME..., names of letters, digits and _, not starting '
                          'with a digit)')
    return absolute.rstrip('/')


def _path(prefix: str, field: str) -> str:
    # 'joint_states.velocity[sleeve]' -> '/NS/joint_states.velocity[2]'
    match = re.match(r'^(.*)\[([a-z_]+)\]$', field)
    if match:
        field = f'{match.group(1)}[{JOINT_NAMES.index(match.group(2))}]'
    return f'{prefix}/{field}'


def layout(namespace: str = '/', node_name: str = 'synchro_twin') -> Dict[str, Any]:
    """
    Return the Foxglove layout of a twin's topics.

    :param namespace: the twin's namespace (``/`` for the root namespace).
    :param node_name: the twin's node name (the diagnostics hardware_id filter).
    :return: the layout as a JSON-serialisable dict.
    :raises ConfigError: for an invalid namespace or node name.
    """
    prefix = normalize_namespace(namespace)
    if not _NODE_RE.match(node_name):
        raise ConfigError(f'node name {node_name!r} is not a ROS node name')
    panels: Dict[str, Any] = {}
    color = iter(_COLORS)
    for key, title, unit, series in _PLOTS:
        paths = [{'value': _path(prefix, field), 'enabled': True,
                  'timestampMethod': 'receiveTime', 'label': label, 'color': next(color)}
                 for field, label in series]
        panels[f'Plot!{key}'] = {'foxglovePanelTitle': title, 'paths': paths,
                                 **_PLOT_STYLE, 'yAxisLabel': unit}
    panels['StateTransitions!phase'] = {
        'foxglovePanelTitle': 'Phase', 'isSynced': True, 'showPoints': True,
        'paths': [{'value': _path(prefix, 'phase.data'), 'timestampMethod': 'receiveTime',
                   'label': 'phase'}]}
    panels['DiagnosticSummary!diagnostics'] = {
        'foxglovePanelTitle': 'Diagnostics', 'minLevel': 0, 'pinnedIds': [],
        'hardwareIdFilter': f'{prefix}/{node_name}' if prefix else '',
        'topicToRender': '/diagnostics',
        'sortByLevel': True}
    panels['RawMessages!shift_report'] = {
        'foxglovePanelTitle': 'Shift report', 'topicPath': _path(prefix, 'shift_report'),
        'diffEnabled': False, 'diffMethod': 'custom', 'diffTopicPath': '',
        'showFullMessageForDiff': False, 'expansion': 'all'}
    return {'configById': panels, 'globalVariables': {}, 'userNodes': {},
            'playbackConfig': {'speed': 1.0}, 'layout': _ARRANGEMENT}


def _split(direction: str, percent: int, first: Any, second: Any) -> Dict[str, Any]:
    return {'direction': direction, 'splitPercentage': percent, 'first': first,
            'second': second}


_ARRANGEMENT = _split(
    'row', 55,
    _split('column', 34, 'Plot!speeds',
           _split('column', 50, 'Plot!sleeve_position', 'Plot!sleeve_force')),
    _split('column', 22, 'StateTransitions!phase',
           _split('column', 40, 'Plot!cone_torque',
                  _split('row', 50, 'DiagnosticSummary!diagnostics',
                         'RawMessages!shift_report'))))


def dumps(doc: Dict[str, Any]) -> str:
    """Return the layout as the shipped file spells it (2-space indent, UTF-8, newline)."""
    return json.dumps(doc, indent=2, ensure_ascii=False) + '\n'


def write(namespace: str, out: Optional[str]) -> str:
    """
    Write the layout for ``namespace`` to ``out`` (None: return it only).

    :param namespace: the twin's namespace.
    :param out: the file to write, or None.
    :return: the layout text.
    :raises ConfigError: for an invalid namespace or a file that cannot be written.
    """
    text = dumps(layout(namespace))
    if out is not None:
        try:
            Path(out).write_text(text, encoding='utf-8')
        except OSError as err:
            raise ConfigError(f'cannot write {out!r}: {err.strerror or err}') from None
    return text
