"""
Gearbox speed: a 1 -> 6 upshift sequence offline against real time (goal >= 50x).

Runs ``run_shifts`` (the scripted driver, 1 ms samples, the gearbox's 1 ms coupling
step) on both gearbox presets, after one warm-up run (numba cache load), and prints
per preset the simulated time (to the engagement of 6th), the best and median wall
time of ``--runs`` runs, the ratio simulated / wall, the same for the process's CPU
time (steadier on a shared machine) and the load.

Run: ``.venv/bin/python benchmarks/bench_gearbox.py [--runs N]``
"""

import argparse
import os
import pathlib
import statistics
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from synchro_ros.io.gearbox_config import GEARBOX_PRESETS, load_gearbox_preset  # noqa: E402
from synchro_ros.model.gearbox_runner import run_shifts, ShiftPlan  # noqa: E402

UPSHIFTS = [(1, 2), (2, 3), (3, 4), (4, 5), (5, 6)]


def main() -> None:
    """Print the real-time ratio of the 1 -> 6 upshift sequence of each preset."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--runs', type=int, default=5)
    args = ap.parse_args()
    print(f'load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; '
          f'{args.runs} runs each, after one warm-up')
    for name in GEARBOX_PRESETS:
        preset = load_gearbox_preset(name)
        plan = ShiftPlan(**preset.plan)
        run_shifts(preset.params, UPSHIFTS, preset.output_speed_rad_s, plan)   # warm-up
        walls, cpus, sim_s = [], [], None
        for _ in range(args.runs):
            t0, c0 = time.perf_counter(), time.process_time()
            run = run_shifts(preset.params, UPSHIFTS, preset.output_speed_rad_s, plan)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
            ends = [r['phase_start_s.shift'] + r['total_shift_time_s'] for r in run.reports]
            sim_s = max(ends)
            assert all(r['outcome'] == 'engaged' for r in run.reports), run.reports
        best, median = min(walls), statistics.median(walls)
        print(f'  {name:22s} 1->6: {sim_s:.3f} s simulated, wall best {best * 1e3:.1f} ms '
              f'median {median * 1e3:.1f} ms: {sim_s / best:.0f}x (median '
              f'{sim_s / median:.0f}x) faster than real time (goal >= 50x); CPU best '
              f'{min(cpus) * 1e3:.1f} ms: {sim_s / min(cpus):.0f}x')
    print(f'load average after: {os.getloadavg()[0]:.2f}')


if __name__ == '__main__':
    main()
