"""
Shift and synchronization time against speed difference, input inertia and shift force.

The study Lovas et al. (2006) published: each of Δω0, J1 and the sleeve force F_a is
varied around the preset, the others held. Points: the model with the preset as it is
(drag, elastic linkage and driveline) and with the closed-form assumptions (no drag,
rigid output, unit linkage); line: t_s = J1·Δω0·sin α/(μ_c·F_a·R_c).
"""

from typing import Any, Dict, List, Tuple

import numpy as np

from synchro_ros.model import closed_forms, InitialState
from synchro_ros.studies import common
from synchro_ros.studies.batch_runs import RunSpec
from synchro_ros.studies.parallel import run_reports

NAME = 'timing'
FACTORS = {'delta_omega': (0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75),
           'inertia': (0.3, 0.5, 0.7, 1.0, 1.2, 1.5),
           'force': (0.5, 0.75, 1.0, 1.5, 2.0)}
QUICK = {'delta_omega': (0.5, 1.0, 1.5), 'inertia': (0.5, 1.0, 1.5),
         'force': (0.5, 1.0, 2.0)}
PANELS = (('delta_omega', 'initial speed difference Δω0 [rad/s]'),
          ('inertia', 'reflected input inertia J1 [kg·m²]'),
          ('force', 'sleeve force F_a [N]'))
COLUMNS = ['panel', 'variant', 'x', 'delta_omega0_rad_s', 'inertia_kgm2', 'sleeve_force_n',
           'knob_force_n', 'status', 'sync_time_s', 'shift_time_s',
           'delta_omega_at_sync_start_rad_s', 'closed_form_sync_time_s']
MESH_FRACTION = 0.25   # a flank hit: every run takes the same path through phase 6-8


def _points(preset: str, quick: bool) -> List[Tuple[str, str, Dict[str, float]]]:
    base = common.load(preset)
    dw0 = base.initial.input_speed_rad_s - base.initial.output_speed_rad_s
    j1 = base.params.input.inertia_kgm2
    fa = base.knob_force_n * common.sleeve_force_gain(base.params)
    factors = QUICK if quick else FACTORS
    points = []
    for panel, _ in PANELS:
        for f in factors[panel]:
            point = {'delta_omega0_rad_s': dw0, 'inertia_kgm2': j1, 'sleeve_force_n': fa}
            key = {'delta_omega': 'delta_omega0_rad_s', 'inertia': 'inertia_kgm2',
                   'force': 'sleeve_force_n'}[panel]
            point[key] *= f
            for variant in ('model', 'ideal'):
                points.append((panel, variant, dict(point, x=point[key])))
    return points


def run(preset: str = 'passenger_car', quick: bool = False) -> common.StudyResult:
    """
    Simulate the three one-at-a-time variations; return rows with the closed form.

    :raises ConfigError: for an unknown preset
    """
    presets = {'model': common.load(preset), 'ideal': common.ideal(preset)}
    w_out = presets['model'].initial.output_speed_rad_s
    specs, points = [], _points(preset, quick)
    for panel, variant, pt in points:
        base = presets[variant]
        params = common.load(preset, dict(
            common.IDEAL_OVERRIDES if variant == 'ideal' else {},
            **{'input.inertia_kgm2': pt['inertia_kgm2']})).params
        knob = pt['sleeve_force_n'] / common.sleeve_force_gain(base.params)
        pitch = 2 * np.pi / params.gear.dog_teeth
        specs.append(RunSpec(params, InitialState(w_out + pt['delta_omega0_rad_s'], w_out),
                             knob, MESH_FRACTION * pitch))
    reports = run_reports(specs)
    rows = []
    for (panel, variant, pt), spec, rep in zip(points, specs, reports):
        dws = common.report_value(rep, 'delta_omega_at_sync_start_rad_s')
        closed = None
        if dws is not None:
            closed = closed_forms.sync_time_s(spec.params, pt['sleeve_force_n'], dws)
        rows.append(dict(pt, panel=panel, variant=variant, knob_force_n=spec.knob_force_n,
                         status=rep['outcome'] if rep else 'no_report',
                         sync_time_s=common.report_value(rep, 'sync_time_s'),
                         shift_time_s=common.report_value(rep, 'shift_time_s'),
                         delta_omega_at_sync_start_rad_s=dws,
                         closed_form_sync_time_s=closed))
    return common.StudyResult(NAME, f'Shift and synchronization time ({preset})', rows,
                              COLUMNS, {'params': presets['ideal'].params})


def closed_form_line(result: common.StudyResult, panel: str) -> Tuple[np.ndarray, np.ndarray]:
    """Return a dense (x, t_s) closed-form line over the panel's range (initial Δω0)."""
    rows = result.select(panel=panel, variant='ideal')
    base = rows[0]
    lo = 0.8 * min(r['x'] for r in rows) if panel == 'force' else 0.0
    xs = np.linspace(lo, max(r['x'] for r in rows) * 1.05, 60)[1 if lo == 0.0 else 0:]
    params = result.meta['params']
    point = dict(base)
    ts = []
    key = {'delta_omega': 'delta_omega0_rad_s', 'inertia': 'inertia_kgm2',
           'force': 'sleeve_force_n'}[panel]
    for x in xs:
        point[key] = x
        ts.append(closed_forms.sync_time_s(params, point['sleeve_force_n'],
                                           point['delta_omega0_rad_s'],
                                           point['inertia_kgm2']))
    return xs, np.array(ts)


def draw(result: common.StudyResult) -> Any:
    """Return the figure: one panel per varied quantity, times in ms."""
    from synchro_ros.plotting import pyplot
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.8))
    for ax, (panel, xlabel) in zip(axes, PANELS):
        xs, ts = closed_form_line(result, panel)
        ax.plot(xs, ts * 1e3, 'k-', lw=1, label='closed form t_s')
        for variant, marker, name in (('ideal', 'o', 'no drag'), ('model', 's', 'preset')):
            rows = [r for r in result.select(panel=panel, variant=variant)
                    if r['sync_time_s'] is not None]
            x = [r['x'] for r in rows]
            ax.plot(x, [r['sync_time_s'] * 1e3 for r in rows], marker, color='C0' if
                    variant == 'ideal' else 'C1', ls='none', label=f'sync time, {name}')
            ax.plot(x, [(r['shift_time_s'] or np.nan) * 1e3 for r in rows], marker,
                    mfc='none', color='C0' if variant == 'ideal' else 'C1', ls='none',
                    label=f'shift time, {name}')
        ax.set_xlabel(xlabel)
        ax.set_ylabel('time [ms]')
        ax.set_xlim(left=0 if panel != 'force' else None)
        ax.set_ylim(bottom=0)
        ax.grid(True, lw=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(result.title + ': model points, closed-form line', fontsize=10)
    fig.tight_layout()
    return fig
