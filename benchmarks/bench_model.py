"""
Model figures, side by side in one run: accuracy against the closed forms and speed.

Prints, for both presets, the sync-time and friction-work errors against
physics.md s5 (ideal assumptions), the worst energy-balance error over a grid of
parameter sets, and the wall time of one default shift against its simulated time.

Run: ``.venv/bin/python benchmarks/bench_model.py``
"""

import itertools
import math
import pathlib
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / 'test'))

from model_helpers import closed_form_sync_time, ideal_params, run  # noqa: E402
from synchro_ros.io.config import load_preset  # noqa: E402
from synchro_ros.model import closed_forms, InitialState, simulate, StepProfile  # noqa: E402


def closed_form_errors() -> None:
    """Print sync-time and friction-work errors against the closed forms."""
    print('closed forms (constant force, no drag, rigid output):')
    for preset, force, speeds in (('passenger_car', 400.0, (300.0, 210.0)),
                                  ('heavy_truck', 2500.0, (200.0, 140.0))):
        p = ideal_params(preset)
        rep = run(p, force, *speeds).report
        dw0 = rep['delta_omega_at_sync_start_rad_s']
        t_ref = closed_form_sync_time(p, force, dw0)
        w_ref = closed_forms.friction_work_j(p.input.inertia_kgm2, dw0)
        print(f'  {preset:14s} t_s {rep["sync_time_s"]:.6f} s vs {t_ref:.6f} s '
              f'({rep["sync_time_s"] / t_ref - 1:+.2e}), '
              f'W {rep["sync_friction_work_j"]:.4f} J vs {w_ref:.4f} J '
              f'({rep["sync_friction_work_j"] / w_ref - 1:+.2e})')


def energy_grid() -> None:
    """Print the worst energy-balance error over presets, directions, mesh angles, options."""
    worst, count = (0.0, None), 0
    options = ({}, {'cone.count': 2, 'detent.kind': 'ball'},
               {'cone.count': 3, 'linkage.stiffness_n_per_m': 0.0,
                'ring.axial_stiffness_n_per_m': 2e7},
               {'cone.friction_slope_s_per_rad': 0.0004, 'ring.boost_angle_deg': 20.0})
    for preset, direction, frac, over in itertools.product(
            ('passenger_car', 'heavy_truck'), ('up', 'down'),
            (0.0, 0.2, 0.45, 0.5, 0.8), options):
        pr = load_preset(preset, over)
        ini = pr.initial
        if direction == 'down':
            ini = InitialState(0.7 * ini.output_speed_rad_s, ini.output_speed_rad_s)
        angle = frac * 2 * math.pi / pr.params.gear.dog_teeth
        rep = simulate(pr.params, StepProfile(pr.knob_force_n), ini, angle).report
        count += 1
        if rep['energy_balance_error'] > worst[0]:
            worst = (rep['energy_balance_error'], (preset, direction, frac, over))
    print(f'energy balance: worst {worst[0]:.2e} over {count} shifts ({worst[1]})')


def speed() -> None:
    """Print wall time against simulated time for one default shift of each preset."""
    for preset in ('passenger_car', 'heavy_truck'):
        pr = load_preset(preset)
        args = (pr.params, StepProfile(pr.knob_force_n), pr.initial, 0.05)
        simulate(*args)
        walls = []
        for _ in range(20):
            t0 = time.perf_counter()
            res = simulate(*args, settle_s=0.0)
            walls.append(time.perf_counter() - t0)
        best, median = min(walls), sorted(walls)[len(walls) // 2]
        sim = res.report['shift_time_s'] + res.report['phase_start_s.first_free_fly']
        print(f'{preset:14s} one shift (1 ms samples): wall best {1e3 * best:.2f} ms, median '
              f'{1e3 * median:.2f} ms, simulated {1e3 * sim:.1f} ms: {sim / best:.0f}x '
              f'(median {sim / median:.0f}x) faster than real time')


if __name__ == '__main__':
    closed_form_errors()
    energy_grid()
    speed()
