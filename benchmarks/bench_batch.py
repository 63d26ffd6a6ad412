"""
Batch engine against the single-run model, side by side in one run, on one core.

Prints shifts per second of ``simulate_batch`` for batches of default passenger-car
shifts with random mesh angles, of ``simulate`` one shift at a time, their ratio, and
the worst relative disagreement of any numeric report figure over the checked runs.

Run: ``.venv/bin/python benchmarks/bench_batch.py [--sizes 1000 4000] [--single 100]``
"""

import argparse
import math
import os
import pathlib
import sys
import time

# One core: no BLAS/OpenMP threads (set before numpy loads), the process pinned in main().
for _name in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[_name] = '1'

import numpy as np  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from synchro_ros.io.config import load_preset  # noqa: E402
from synchro_ros.model import simulate, StepProfile  # noqa: E402
from synchro_ros.model.batch import simulate_batch  # noqa: E402


def disagreement(batch: dict, single: dict) -> float:
    """Return the worst relative difference of the numeric figures (inf if others differ)."""
    if batch is None or single is None:
        return 0.0 if batch is None and single is None else math.inf
    if set(batch) != set(single):
        return math.inf
    worst = 0.0
    for key, ref in single.items():
        got = batch[key]
        if ref is None or isinstance(ref, (bool, str)):
            if got != ref:
                return math.inf
            continue
        if abs(got - ref) > 1e-9:
            worst = max(worst, abs(got - ref) / abs(ref))
    return worst


def main() -> None:
    """Time the batch and the single-run model; print rates, ratio and agreement."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--sizes', type=int, nargs='+', default=[1000, 4000])
    parser.add_argument('--single', type=int, default=100,
                        help='shifts run one by one (timed and compared)')
    args = parser.parse_args()
    if hasattr(os, 'sched_setaffinity'):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    pr = load_preset('passenger_car')
    pitch = 2.0 * math.pi / pr.params.gear.dog_teeth
    rng = np.random.default_rng(2024)
    angles = rng.uniform(0.0, pitch, max(args.sizes)).tolist()
    print(f'passenger_car step {pr.knob_force_n} N, random mesh angles, one core')
    batch_rate, reports = 0.0, None
    for n in args.sizes:
        t0 = time.perf_counter()
        out = simulate_batch(pr.params, pr.knob_force_n, pr.initial, angles[:n])
        wall = time.perf_counter() - t0
        done = sum(r is not None for r in out)
        print(f'  batch  {n:6d} shifts: {wall:7.3f} s  {n / wall:8.1f} shifts/s  '
              f'({done} reports)')
        batch_rate = max(batch_rate, n / wall)
        if reports is None or len(out) > len(reports):
            reports = out
    m = min(args.single, len(reports))
    t0 = time.perf_counter()
    singles = [simulate(pr.params, StepProfile(pr.knob_force_n), pr.initial, a).report
               for a in angles[:m]]
    wall = time.perf_counter() - t0
    single_rate = m / wall
    print(f'  single {m:6d} shifts: {wall:7.3f} s  {single_rate:8.1f} shifts/s')
    print(f'  ratio batch/single: {batch_rate / single_rate:.1f}x')
    worst = max(disagreement(b, s) for b, s in zip(reports, singles))
    print(f'  worst relative disagreement over {m} checked runs: {worst:.2e}')


if __name__ == '__main__':
    main()
