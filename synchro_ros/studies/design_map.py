"""
Blocking margin and clash against cone friction and ring chamfer angle: the design map.

Background: the blocking margin T_c/T_i of the design, μ_c·R_c/(R_i·sin α·cot(δ+φ_i)),
over a fine grid of cone friction μ_c and ring pointing angle 2δ; the line margin = 1
bounds the clash zone. Points: simulated shifts on a coarser grid, engaged or clash,
so the map shows that the model's outcome follows the blocking condition.
"""

from typing import Any, Dict, List

import numpy as np

from synchro_ros.model import SynchroParams
from synchro_ros.model.derived import Derived
from synchro_ros.studies import common
from synchro_ros.studies.batch_runs import RunSpec
from synchro_ros.studies.parallel import run_reports

NAME = 'design_map'
MU_RANGE = (0.04, 0.16)
ANGLE_RANGE_DEG = (90.0, 140.0)
SIM_GRID, QUICK_SIM_GRID = 9, 4
MAP_GRID = 61
MESH_FRACTION = 0.25
COLUMNS = ['source', 'cone_friction_coefficient', 'ring_pointing_angle_deg',
           'blocking_margin', 'status', 'clash', 'sync_time_s']


def _overrides(mu: float, angle_deg: float, static_mu: float) -> Dict[str, Any]:
    # Lock-up needs the static coefficient at or above the sliding one.
    return {'cone.friction_coefficient': mu, 'cone.static_friction_coefficient':
            max(static_mu, 1.2 * mu), 'chamfer.ring_pointing_angle_deg': angle_deg}


def margin_grid(preset: str, n: int = MAP_GRID) -> Dict[str, np.ndarray]:
    """Return the design's blocking margin over an n x n grid of (μ_c, 2δ)."""
    pr = common.load(preset)
    static = pr.params.cone.static_friction_coefficient
    mus = np.linspace(*MU_RANGE, n)
    angles = np.linspace(*ANGLE_RANGE_DEG, n)
    margin = np.empty((n, n))
    for i, angle in enumerate(angles):
        for j, mu in enumerate(mus):
            params = SynchroParams.from_mapping(_overrides(mu, angle, static), base=pr.params)
            margin[i, j] = Derived(params).blocking_margin
    return {'mu': mus, 'angle_deg': angles, 'margin': margin}


def run(preset: str = 'passenger_car', quick: bool = False) -> common.StudyResult:
    """
    Compute the margin map and simulate the coarse grid.

    :raises ConfigError: for an unknown preset
    """
    pr = common.load(preset)
    static = pr.params.cone.static_friction_coefficient
    n = QUICK_SIM_GRID if quick else SIM_GRID
    grid = margin_grid(preset, 21 if quick else MAP_GRID)
    specs: List[RunSpec] = []
    points = []
    for angle in np.linspace(*ANGLE_RANGE_DEG, n):
        for mu in np.linspace(*MU_RANGE, n):
            params = SynchroParams.from_mapping(_overrides(mu, angle, static), base=pr.params)
            pitch = 2 * np.pi / params.gear.dog_teeth
            specs.append(RunSpec(params, pr.initial, pr.knob_force_n, MESH_FRACTION * pitch))
            points.append((float(mu), float(angle), Derived(params).blocking_margin))
    reports = run_reports(specs)
    rows = []
    for (mu, angle, margin), rep in zip(points, reports):
        rows.append({'source': 'simulation', 'cone_friction_coefficient': mu,
                     'ring_pointing_angle_deg': angle, 'blocking_margin': margin,
                     'status': rep['outcome'] if rep else 'no_report',
                     'clash': bool(rep and rep['clash']),
                     'sync_time_s': common.report_value(rep, 'sync_time_s')})
    for i, angle in enumerate(grid['angle_deg']):
        for j, mu in enumerate(grid['mu']):
            rows.append({'source': 'map', 'cone_friction_coefficient': float(mu),
                         'ring_pointing_angle_deg': float(angle),
                         'blocking_margin': float(grid['margin'][i, j])})
    return common.StudyResult(NAME, f'Blocking design map ({preset})', rows, COLUMNS,
                              {'grid': grid, 'preset_point': (
                                  pr.params.cone.friction_coefficient,
                                  pr.params.chamfer.ring_pointing_angle_deg)})


def draw(result: common.StudyResult) -> Any:
    """Return the figure: margin contours, clash zone, simulated outcomes, the preset."""
    from synchro_ros.plotting import pyplot
    plt = pyplot()
    grid = result.meta['grid']
    fig, ax = plt.subplots(figsize=(7, 5.6))
    mu, angle, margin = grid['mu'], grid['angle_deg'], grid['margin']
    filled = ax.contourf(mu, angle, margin, levels=np.linspace(0.2, 3.6, 18), cmap='viridis',
                         extend='both', alpha=0.85)
    fig.colorbar(filled, ax=ax, label='blocking margin T_c / T_i')
    ax.contourf(mu, angle, margin, levels=[0.0, 1.0], colors='none', hatches=['///'])
    ax.contour(mu, angle, margin, levels=[1.0], colors='red', linewidths=2)
    sims = result.select(source='simulation')
    for clash, marker, color, label in ((False, 'o', 'white', 'simulated: engaged'),
                                        (True, 'X', 'red', 'simulated: clash')):
        rows = [r for r in sims if r['clash'] == clash]
        ax.plot([r['cone_friction_coefficient'] for r in rows],
                [r['ring_pointing_angle_deg'] for r in rows], marker, color=color, mec='k',
                ms=7, ls='none', label=label)
    ax.plot(*result.meta['preset_point'], '*', color='gold', mec='k', ms=14, ls='none',
            label='preset')
    ax.plot([], [], color='red', lw=2, label='margin = 1 (clash zone hatched)')
    ax.set_xlabel('cone friction coefficient μ_c')
    ax.set_ylabel('ring pointing angle 2δ [deg]')
    ax.legend(fontsize=7, loc='upper center', bbox_to_anchor=(0.5, -0.13), ncol=3)
    ax.set_title(result.title, fontsize=10)
    fig.tight_layout()
    return fig
