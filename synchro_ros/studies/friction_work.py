"""
Cone friction work, specific work and ring temperature rise against force and speed.

Each knob-force level is swept over the initial speed difference Δω0. Without drag the
friction work is J1·Δω0²/2 whatever the force (the dashed line); drag changes it a
little. The ring heats more at higher force: the same work in a shorter time leaves
less time to cool.
"""

from typing import Any, List

import numpy as np

from synchro_ros.model import closed_forms, InitialState
from synchro_ros.studies import common
from synchro_ros.studies.batch_runs import RunSpec
from synchro_ros.studies.parallel import run_reports

NAME = 'friction_work'
FORCE_FACTORS, QUICK_FORCE_FACTORS = (0.6, 1.0, 1.4), (0.6, 1.4)
DW_FACTORS = (0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75)
QUICK_DW_FACTORS = (0.5, 1.0, 1.5)
MESH_FRACTION = 0.25
COLUMNS = ['knob_force_n', 'sleeve_force_n', 'delta_omega0_rad_s', 'status', 'sync_time_s',
           'cone_friction_work_j', 'closed_form_work_j', 'specific_friction_work_j_mm2',
           'ring_temperature_rise_k', 'mean_friction_power_w']
PANELS = (('cone_friction_work_j', 'cone friction work [J]'),
          ('specific_friction_work_j_mm2', 'specific friction work [J/mm²]'),
          ('ring_temperature_rise_k', 'ring temperature rise [K]'))


def run(preset: str = 'passenger_car', quick: bool = False) -> common.StudyResult:
    """
    Simulate the force x speed-difference grid.

    :raises ConfigError: for an unknown preset
    """
    pr = common.load(preset)
    ini = pr.initial
    dw0 = ini.input_speed_rad_s - ini.output_speed_rad_s
    forces = common.spread(pr.knob_force_n, QUICK_FORCE_FACTORS if quick else FORCE_FACTORS)
    dws = common.spread(dw0, QUICK_DW_FACTORS if quick else DW_FACTORS)
    pitch = 2 * np.pi / pr.params.gear.dog_teeth
    specs: List[RunSpec] = [
        RunSpec(pr.params, InitialState(ini.output_speed_rad_s + dw, ini.output_speed_rad_s),
                f, MESH_FRACTION * pitch, {'delta_omega0_rad_s': dw})
        for f in forces for dw in dws]
    reports = run_reports(specs)
    gain = common.sleeve_force_gain(pr.params)
    j1 = pr.params.input.inertia_kgm2
    rows = []
    for spec, rep in zip(specs, reports):
        dw = spec.inputs['delta_omega0_rad_s']
        row = {'knob_force_n': spec.knob_force_n, 'sleeve_force_n': spec.knob_force_n * gain,
               'delta_omega0_rad_s': dw, 'status': rep['outcome'] if rep else 'no_report',
               'closed_form_work_j': closed_forms.friction_work_j(j1, dw)}
        for key in ('sync_time_s', 'cone_friction_work_j', 'specific_friction_work_j_mm2',
                    'ring_temperature_rise_k', 'mean_friction_power_w'):
            row[key] = common.report_value(rep, key)
        rows.append(row)
    return common.StudyResult(NAME, f'Cone friction work and ring heating ({preset})', rows,
                              COLUMNS, {'forces': forces, 'inertia_kgm2': j1})


def draw(result: common.StudyResult) -> Any:
    """Return the figure: work, specific work and temperature rise against Δω0."""
    from synchro_ros.plotting import pyplot
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.8))
    for ax, (key, label) in zip(axes, PANELS):
        for i, force in enumerate(result.meta['forces']):
            rows = [r for r in result.select(knob_force_n=force) if r[key] is not None]
            ax.plot([r['delta_omega0_rad_s'] for r in rows], [r[key] for r in rows], 'o-',
                    ms=4, lw=1, color=f'C{i}',
                    label=f'knob {force:.0f} N (sleeve {rows[0]["sleeve_force_n"]:.0f} N)'
                    if rows else None)
        ax.set_xlabel('initial speed difference Δω0 [rad/s]')
        ax.set_ylabel(label)
        ax.set_xlim(left=0)
        ax.set_ylim(bottom=0)
        ax.grid(True, lw=0.3)
    x = np.linspace(0, max(r['delta_omega0_rad_s'] for r in result.rows) * 1.05, 50)
    axes[0].plot(x, 0.5 * result.meta['inertia_kgm2'] * x ** 2, 'k--', lw=1,
                 label='J1·Δω0²/2 (no drag)')
    axes[0].legend(fontsize=7)
    fig.suptitle(result.title, fontsize=10)
    fig.tight_layout()
    return fig
