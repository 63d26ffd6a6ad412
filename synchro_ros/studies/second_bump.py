"""
Second-bump peak force and its ratio to the synchronization force over the mesh angle.

Liu & Tseng (2007): the relative angle of sleeve and clutch-gear teeth when the second
bump starts decides one of four mesh situations (straight into the gaps, flank hit
turning the gear forward or backward, tip to tip). The study sweeps that angle over one
dog pitch, marks the situations, and draws the ratio's distribution from a Monte Carlo
run (uniform mesh angle, the seed fixed) against the target ratio 1/3.
"""

from typing import Any, Dict

import numpy as np

from synchro_ros.model import MESH_SITUATIONS
from synchro_ros.model.derived import Derived
from synchro_ros.studies import common
from synchro_ros.studies.batch_runs import BaseRun, montecarlo_specs, sweep_specs
from synchro_ros.studies.parallel import run_reports

NAME = 'second_bump'
TARGET_RATIO = 1.0 / 3.0
SWEEP_POINTS, QUICK_SWEEP_POINTS = 64, 12
MC_RUNS, QUICK_MC_RUNS = 300, 24
SEED = 1
COLUMNS = ['source', 'run', 'mesh_angle_rad', 'mesh_fraction', 'mesh_situation', 'status',
           'second_bump_peak_n', 'sync_force_n', 'second_bump_ratio']
COLORS = dict(zip(MESH_SITUATIONS, ('C2', 'C0', 'C1', 'C3')))


def situation_angles(params: Any) -> Dict[str, float]:
    """Return a representative mesh angle of each situation [rad] (as the tests choose)."""
    d = Derived(params)
    pitch = d.dog_pitch_rad
    return {'straight': 0.0, 'flank_forward': 0.25 * pitch, 'flank_backward': 0.75 * pitch,
            'tip_to_tip': 0.5 * pitch + 0.5 * d.land_half_width_m / params.chamfer.gear_radius_m}


def run(preset: str = 'passenger_car', quick: bool = False) -> common.StudyResult:
    """
    Sweep the mesh angle over one pitch and run a Monte Carlo batch.

    :raises ConfigError: for an unknown preset
    """
    pr = common.load(preset)
    base = BaseRun(pr.params, pr.initial, pr.knob_force_n)
    pitch = 2 * np.pi / pr.params.gear.dog_teeth
    n = QUICK_SWEEP_POINTS if quick else SWEEP_POINTS
    angles = [pitch * i / n for i in range(n)]
    sweep = sweep_specs(base, 'mesh_angle', angles)
    mc = montecarlo_specs(base, QUICK_MC_RUNS if quick else MC_RUNS, SEED)
    reports = run_reports(sweep + mc)
    rows = []
    for i, (spec, rep) in enumerate(zip(sweep + mc, reports)):
        source = 'sweep' if i < len(sweep) else 'montecarlo'
        rows.append({
            'source': source, 'run': i if source == 'sweep' else i - len(sweep),
            'mesh_angle_rad': spec.mesh_angle_rad, 'mesh_fraction': spec.mesh_angle_rad / pitch,
            'mesh_situation': (rep or {}).get('mesh_situation', 'none'),
            'status': rep['outcome'] if rep else 'no_report',
            'second_bump_peak_n': common.report_value(rep, 'second_bump_peak_n'),
            'sync_force_n': common.report_value(rep, 'sync_force_n'),
            'second_bump_ratio': common.report_value(rep, 'second_bump_ratio')})
    return common.StudyResult(NAME, f'Second bump over the mesh angle ({preset})', rows,
                              COLUMNS, {'pitch_rad': pitch, 'seed': SEED,
                                        'situation_angles': situation_angles(pr.params)})


def draw(result: common.StudyResult) -> Any:
    """Return the figure: peak and ratio over the mesh angle, ratio histogram."""
    from synchro_ros.plotting import pyplot
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.9))
    sweep = result.select(source='sweep')
    pitch = result.meta['pitch_rad']
    for ax, key, label in ((axes[0], 'second_bump_peak_n', 'second-bump peak [N]'),
                           (axes[1], 'second_bump_ratio', 'peak / synchronization force')):
        frac = [r['mesh_fraction'] for r in sweep]
        ax.plot(frac, [np.nan if r[key] is None else r[key] for r in sweep], '-', color='0.6',
                lw=0.8, zorder=1)
        for situation in MESH_SITUATIONS:
            rows = [r for r in sweep if r['mesh_situation'] == situation and r[key] is not None]
            ax.plot([r['mesh_fraction'] for r in rows], [r[key] for r in rows], 'o', ms=4,
                    color=COLORS[situation], label=situation.replace('_', ' '), zorder=2)
        for situation, angle in result.meta['situation_angles'].items():
            ax.axvline(angle / pitch, color=COLORS[situation], ls=':', lw=1)
        ax.set_xlabel('mesh angle / dog pitch')
        ax.set_ylabel(label)
        ax.set_xlim(0, 1)
        ax.grid(True, lw=0.3)
    axes[1].axhline(TARGET_RATIO, color='k', ls='--', lw=1, label='target 1/3')
    axes[0].legend(fontsize=7)
    axes[1].legend(fontsize=7)
    mc = [r for r in result.select(source='montecarlo') if r['second_bump_ratio'] is not None]
    stacks = [[r['second_bump_ratio'] for r in mc if r['mesh_situation'] == s]
              for s in MESH_SITUATIONS]
    ax = axes[2]
    ax.hist(stacks, bins=20, stacked=True, color=[COLORS[s] for s in MESH_SITUATIONS],
            label=[s.replace('_', ' ') for s in MESH_SITUATIONS])
    ax.axvline(TARGET_RATIO, color='k', ls='--', lw=1)
    ax.set_xlabel('peak / synchronization force')
    ax.set_ylabel('runs')
    ax.set_title(f'Monte Carlo, {len(mc)} runs, seed {result.meta["seed"]}', fontsize=9)
    ax.grid(True, lw=0.3)
    fig.suptitle(result.title + ' (Liu & Tseng mesh situations)', fontsize=10)
    fig.tight_layout()
    return fig
