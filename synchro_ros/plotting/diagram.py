"""
The classic shift diagram: sleeve position, forces, speeds, cone torque, ring temperature.

:class:`DiagramData` holds exactly the series the figure draws (built from a
:class:`~synchro_ros.model.SimulationResult`, a ``synchro_sim --csv`` file or, through
:mod:`synchro_ros.plotting.session_series`, an MCAP session); :func:`draw` turns it
into a matplotlib figure with the phases shaded and numbered.
"""

import csv
from dataclasses import dataclass, field
import math
import textwrap
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from synchro_ros.errors import ConfigError
from synchro_ros.model import Phase, PHASE_NAMES, SimulationResult
from synchro_ros.plotting import pyplot, save_figure

# (y label, [(series key, legend label)]) per panel, top to bottom.
PANELS: Tuple[Tuple[str, Tuple[Tuple[str, str], ...]], ...] = (
    ('sleeve position [mm]', (('sleeve_position_mm', 'sleeve'),)),
    ('force [N]', (('sleeve_force_n', 'sleeve force'), ('knob_force_n', 'knob force'))),
    ('speed [rad/s]', (('clutch_gear_speed_rad_s', 'clutch gear'),
                       ('output_speed_rad_s', 'output'),
                       ('delta_omega_rad_s', 'Δω'))),
    ('cone torque [N·m]', (('cone_torque_nm', 'cone torque'),)),
    ('ring temperature [K]', (('ring_temperature_k', 'ring'),)),
)
SERIES_KEYS = tuple(key for _, lines in PANELS for key, _ in lines)
TIME_LABEL = 'time [s]'
_SHADES = ('#f2f2f2', '#dde8f3')


@dataclass
class DiagramData:
    """
    The series of a shift diagram, on one time base [s].

    ``series`` maps every :data:`SERIES_KEYS` entry to an array of ``time_s``'s length
    (all NaN when the source lacks it); ``phases`` are (name, start, end) spans.
    """

    time_s: np.ndarray
    series: Dict[str, np.ndarray]
    phases: List[Tuple[str, float, float]]
    title: str
    report: Optional[Dict[str, Any]] = None
    notes: List[str] = field(default_factory=list)


def phase_spans(time_s: Sequence[float], names: Sequence[str]) -> List[Tuple[str, float, float]]:
    """Return (name, start, end) for each run of equal phase names in the samples."""
    spans: List[Tuple[str, float, float]] = []
    for t, name in zip(time_s, names):
        if spans and spans[-1][0] == name:
            spans[-1] = (name, spans[-1][1], float(t))
        else:
            if spans:
                spans[-1] = (spans[-1][0], spans[-1][1], float(t))
            spans.append((name, float(t), float(t)))
    return spans


def build(time_s: Sequence[float], columns: Mapping[str, Sequence[float]],
          phases: List[Tuple[str, float, float]], title: str,
          report: Optional[Dict[str, Any]] = None) -> DiagramData:
    """
    Assemble diagram data from model-named columns (SI units, STATE/FORCE names).

    :param columns: ``sleeve_position_m``, ``sleeve_force_n``, ``knob_force_n``,
        ``clutch_gear_speed_rad_s``, ``output_speed_rad_s``, ``cone_torque_nm``,
        ``ring_temperature_k``; missing ones become NaN
    """
    t = np.asarray(time_s, dtype=float)

    def col(name: str) -> np.ndarray:
        values = columns.get(name)
        return np.full(t.shape, np.nan) if values is None else np.asarray(values, dtype=float)

    series = {
        'sleeve_position_mm': col('sleeve_position_m') * 1e3,
        'sleeve_force_n': col('sleeve_force_n'),
        'knob_force_n': col('knob_force_n'),
        'clutch_gear_speed_rad_s': col('clutch_gear_speed_rad_s'),
        'output_speed_rad_s': col('output_speed_rad_s'),
        'cone_torque_nm': col('cone_torque_nm'),
        'ring_temperature_k': col('ring_temperature_k'),
    }
    series['delta_omega_rad_s'] = series['clutch_gear_speed_rad_s'] - \
        series['output_speed_rad_s']
    return DiagramData(t, series, phases, headline(title, report, phases), report)


def _span_length(phases: List[Tuple[str, float, float]], first: str, last: str
                 ) -> Optional[float]:
    starts = {}
    for name, t0, _ in phases:
        starts.setdefault(name, t0)
    if first in starts and last in starts:
        return starts[last] - starts[first]
    return None


def headline(prefix: str, report: Optional[Mapping[str, Any]],
             phases: List[Tuple[str, float, float]]) -> str:
    """Return the title: source, outcome and the main report figures."""
    rep = dict(report or {})
    if 'sync_time_s' not in rep:
        rep['sync_time_s'] = _span_length(phases, 'synchronization', 'ring_unblocking')
        rep['shift_time_s'] = _span_length(phases, 'first_free_fly', 'engaged')
        rep.setdefault('outcome', phases[-1][0] if phases else 'no samples')
    parts = [f'{prefix}: {rep.get("outcome", "?")}']
    for key, label, scale, unit in (
            ('sync_time_s', 'sync', 1e3, 'ms'), ('shift_time_s', 'shift', 1e3, 'ms'),
            ('delta_omega_at_sync_start_rad_s', 'Δω0', 1.0, 'rad/s'),
            ('second_bump_peak_n', '2nd bump', 1.0, 'N'),
            ('cone_friction_work_j', 'W', 1.0, 'J')):
        value = rep.get(key)
        if isinstance(value, (int, float)) and not isinstance(value, bool) \
                and math.isfinite(value):
            parts.append(f'{label} {value * scale:.3g} {unit}')
    ratio = rep.get('second_bump_ratio')
    if isinstance(ratio, (int, float)) and not isinstance(ratio, bool):
        parts.append(f'bump ratio {ratio:.2f}')
    if rep.get('mesh_situation'):
        parts.append(str(rep['mesh_situation']))
    return ', '.join(parts)


def from_result(result: SimulationResult, title_prefix: str = 'synchro_sim') -> DiagramData:
    """Return the diagram data of a simulated shift."""
    names = [PHASE_NAMES[int(p)] for p in result.phase]
    columns = dict(result.states)
    columns.update(result.forces)
    return build(result.time_s, columns, phase_spans(result.time_s, names), title_prefix,
                 result.report)


def from_csv(path: str) -> DiagramData:
    """
    Return the diagram data of a ``synchro_sim --csv`` file.

    :raises ConfigError: if the file cannot be read or lacks the time/phase columns
    """
    try:
        with open(path, newline='') as stream:
            rows = list(csv.DictReader(stream))
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise ConfigError(f'cannot read {path!r}: {getattr(err, "strerror", None) or err}'
                          ) from None
    if not rows or 'time_s' not in rows[0] or 'phase' not in rows[0]:
        raise ConfigError(f'{path!r} is not a synchro_sim --csv file (no time_s/phase '
                          'columns or no rows)')
    try:
        columns = {k: [float(r[k]) for r in rows] for k in rows[0] if k != 'phase'}
    except (TypeError, ValueError) as err:
        raise ConfigError(f'{path!r}: bad number ({err})') from None
    time_s = columns.pop('time_s')
    return build(time_s, columns, phase_spans(time_s, [r['phase'] for r in rows]),
                 path.rsplit('/', 1)[-1])


def _phase_number(name: str) -> str:
    try:
        return 'C' if name == 'clash' else str(int(Phase.from_name(name)))
    except KeyError:
        return '?'


def draw(data: DiagramData) -> Any:
    """
    Return a matplotlib figure of the diagram (panels in :data:`PANELS` order).

    :raises ConfigError: if matplotlib is not installed
    """
    plt = pyplot()
    fig, axes = plt.subplots(len(PANELS), 1, sharex=True, figsize=(8.5, 9.5))
    for ax, (ylabel, lines) in zip(axes, PANELS):
        for i, (name, t0, t1) in enumerate(data.phases):
            ax.axvspan(t0, t1, color=_SHADES[i % 2], lw=0, zorder=0)
        drawn = 0
        for key, label in lines:
            values = data.series[key]
            ax.plot(data.time_s, values, label=label, lw=1.2)
            drawn += int(np.isfinite(values).any())
        if not drawn:
            ax.text(0.5, 0.5, 'not in this source', transform=ax.transAxes, ha='center',
                    va='center', color='0.4')
        ax.set_ylabel(ylabel)
        ax.grid(True, lw=0.3)
        if len(lines) > 1:
            ax.legend(loc='upper right', fontsize=7, ncol=len(lines))
    axes[-1].set_xlabel(TIME_LABEL)
    top = axes[0]
    for name, t0, t1 in data.phases:
        top.text((t0 + t1) / 2, 1.02, _phase_number(name), transform=top.get_xaxis_transform(),
                 ha='center', va='bottom', fontsize=7)
    present = []
    for name, _, _ in data.phases:
        label = f'{_phase_number(name)} {name.replace("_", " ")}'
        if label not in present:
            present.append(label)
    fig.suptitle(data.title, fontsize=9)
    footer = textwrap.fill('phases: ' + ' · '.join(present), 150)
    if data.notes:
        footer += '\n' + '; '.join(data.notes)
    fig.text(0.5, 0.005, footer, ha='center', va='bottom', fontsize=7)
    fig.tight_layout(rect=(0, 0.015 * (footer.count('\n') + 2), 1, 0.97))
    return fig


def save(data: DiagramData, path: str) -> None:
    """
    Draw the diagram and write it to ``path`` (PNG).

    :raises ConfigError: if matplotlib is missing or the file cannot be written
    """
    save_figure(draw(data), path)
