"""
Batch shifts (Monte Carlo, sweeps) on one core, side by side with single shifts.

Prints shifts per second of ``run_many`` (what ``synchro_sim montecarlo`` and
``sweep`` run) for Monte Carlo batches of default passenger-car shifts (random mesh
angles, sampled speeds, force and friction), of ``simulate`` for one default shift
repeated, and their ratio.  The process is pinned to one core.

Run: ``.venv/bin/python benchmarks/bench_batch.py [--sizes 1000 4000]``
"""

import argparse
import os
import pathlib
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from synchro_ros.io.config import load_preset  # noqa: E402
from synchro_ros.model import simulate, StepProfile  # noqa: E402
from synchro_ros.studies import batch_runs  # noqa: E402


def main() -> None:
    """Time Monte Carlo batches and single shifts; print rates and ratio."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--sizes', type=int, nargs='+', default=[1000, 4000])
    args = parser.parse_args()
    if hasattr(os, 'sched_setaffinity'):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    pr = load_preset('passenger_car')
    args_one = (pr.params, StepProfile(pr.knob_force_n), pr.initial, 0.05)
    simulate(*args_one)                      # load the compiled kernel
    n_single, t0 = 200, time.perf_counter()
    for _ in range(n_single):
        simulate(*args_one)
    single_rate = n_single / (time.perf_counter() - t0)
    base = batch_runs.BaseRun(pr.params, pr.initial, pr.knob_force_n)
    vary = {'model.cone.friction_coefficient': 0.05, 'force': 0.1, 'input_speed': 0.02}
    print(f'passenger_car, one core; Monte Carlo varies {vary} (relative sigma) and the '
          'mesh angle')
    print(f'  single   {n_single:6d} x one default shift: {single_rate:8.1f} shifts/s')
    for n in args.sizes:
        specs = batch_runs.montecarlo_specs(base, n, 7, vary)
        t0 = time.perf_counter()
        reports = batch_runs.run_many(specs)
        wall = time.perf_counter() - t0
        done = sum(r is not None for r in reports)
        print(f'  batch    {n:6d} Monte Carlo shifts: {wall:7.3f} s {n / wall:8.1f} shifts/s '
              f'({done} reports), {n / wall / single_rate:.2f}x the single shift')


if __name__ == '__main__':
    main()
