"""
The shift map: sync and total shift time of every shift against vehicle speed.

Every up- and downshift of the box (the shift scenarios of Häggström & Nordlander).

Each point is one shift of the gearbox preset with its scripted driver (clutch open)
at a vehicle speed where the engine stays between 1.2 x idle and 6000 rpm (car) or
2300 rpm (truck) before and after the shift.  Upshifts synchronize the input side
down, downshifts up: both grow with the speed and the ratio step.
"""

from typing import Any

import numpy as np

from synchro_ros.model.gearbox_runner import run_shifts, ShiftPlan
from synchro_ros.studies import common, gearbox_common

NAME = 'shift_map'
COLUMNS = ['shift', 'direction', 'vehicle_speed_km_h', 'output_speed_rad_s', 'outcome',
           'delta_omega_at_engage_start_rad_s', 'sync_time_s', 'shift_time_s',
           'total_shift_time_s', 'cone_friction_work_j']
MAX_ENGINE_RAD_S = {'heavy_truck_gearbox': 240.0}   # else 630 rad/s (6000 rpm)


def _shifts(n: int) -> list:
    up = [(g, g + 1) for g in range(1, n)]
    return up + [(b, a) for a, b in reversed(up)]


def run(preset: str = 'passenger_car', quick: bool = False) -> common.StudyResult:
    """
    Simulate every shift over the vehicle speeds where it can be made.

    :raises ConfigError: for an unknown preset
    """
    pr = gearbox_common.load(preset)
    p, plan = pr.params, ShiftPlan(**pr.plan)
    top = MAX_ENGINE_RAD_S.get(pr.name, 630.0)
    low = 1.2 * p.engine.idle_speed_rad_s
    rows = []
    for a, b in _shifts(p.n_gears):
        i_hi, i_lo = max(p.ratio(a), p.ratio(b)), min(p.ratio(a), p.ratio(b))
        w_min, w_max = low / i_lo, top / i_hi
        if w_max <= w_min:
            continue
        for w_out in np.linspace(w_min, w_max, 3 if quick else 7):
            rep = run_shifts(p, [(a, b)], float(w_out), plan, mesh_angle_rad=0.0).reports[0]
            rows.append({'shift': f'{a}-{b}', 'direction': 'up' if b > a else 'down',
                         'vehicle_speed_km_h': gearbox_common.km_h(pr, float(w_out)),
                         'output_speed_rad_s': float(w_out), 'outcome': rep['outcome'],
                         **{k: rep.get(k) for k in COLUMNS[5:]}})
    return common.StudyResult(NAME, f'shift map: {pr.name}', rows, COLUMNS,
                              {'preset': pr.name})


def draw(result: common.StudyResult) -> Any:
    """Return the figure: sync time and total shift time against vehicle speed."""
    from synchro_ros.plotting.gearbox_plot import draw_shift_map
    return draw_shift_map(result.rows, result.title)
