"""
Benchmark synchro_fit against a plant twin with hidden parameters (figures, not assertions).

Records a session off a real ``synchro_twin`` process whose friction coefficient, input
inertia and Coulomb drag differ from the passenger_car preset (the "hidden" values of
the tests' ``plant_helpers``), with sensors on (speed noise, 4096-count encoders, sleeve
position and force noise, 4 ms latency), commanded by a test publisher as a rig would be:
reset, 0.35 s of free spinning (the drag shows), a knob force step (varied shift by
shift) until the shift report. Then fits the three keys from the preset with
``synchro_ros.studies.calibration.fit`` in this process, on one core, and prints per key
the estimate, its error against the hidden value and its 95 % interval, the residual
RMS before and after, and the CPU time of reading plus fitting (targets of issue 14:
friction 2 %, inertia 3 %, Coulomb drag 10 %, 10 shifts in under 60 s). The machine
load is printed with the figures.

Run: ``AMENT_PREFIX_PATH=.venv ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=86
.venv/bin/python benchmarks/bench_fit.py [--shifts 10] [--session FILE.mcap | --rig]``
(``--session`` fits an earlier recording instead of recording one; ``--rig`` fits the
tests' foreign rosbags bag, whose cone torque and knob force are noisy, instead).
"""

import argparse
import os
import pathlib
import sys
import tempfile
import time

os.environ.setdefault('OMP_NUM_THREADS', '1')        # one core: no BLAS threads
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(REPO_ROOT, 'test'))
TARGETS = {'model.cone.friction_coefficient': 0.02, 'model.input.inertia_kgm2': 0.03,
           'model.input.drag_coulomb_nm': 0.10}
FORCES = (60.0, 90.0, 70.0, 80.0, 65.0, 85.0, 75.0, 95.0, 62.0, 88.0)


def rig_session(directory: str, shifts: int, hidden: dict) -> tuple:
    """Write the tests' foreign rig bag (rosbags; noisy torque and force); return it, map."""
    from plant_helpers import write_rig_bag
    bag = write_rig_bag(pathlib.Path(directory), FORCES[:shifts], hidden)
    return str(bag), os.path.join(directory, 'rig_map.yaml')


def main() -> None:
    """Record (or take) a session, fit it, print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--shifts', type=int, default=10)
    ap.add_argument('--session', help='fit this session instead of recording one')
    ap.add_argument('--rig', action='store_true',
                    help="fit the tests' foreign rosbags rig bag instead (0.2 N m torque "
                    'noise, 1 N knob-force noise, other names and a map file)')
    args = ap.parse_args()
    from plant_helpers import HIDDEN, record_plant
    from synchro_ros.io import fit_data
    from synchro_ros.io.config import load_preset
    from synchro_ros.model.simulate import warm_up
    from synchro_ros.studies import calibration
    warm_up()
    with tempfile.TemporaryDirectory() as tmp:
        fit_map = fit_data.FitMap()
        if args.rig:
            path, map_file = rig_session(tmp, args.shifts, HIDDEN)
            fit_map = fit_data.load_map(map_file)
        else:
            path = args.session or str(record_plant(pathlib.Path(tmp), '/bench_fit',
                                                    FORCES[:args.shifts]))
        cpu0, wall0 = time.process_time(), time.monotonic()
        shifts = fit_data.read_shifts(path, fit_map)
        result = calibration.fit(shifts, load_preset('passenger_car').params, list(HIDDEN))
        cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0
    print(f'load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; '
          + ('foreign rig bag' if args.rig else 'plant twin session'))
    print(f'{result.shifts} shifts, {result.samples} residuals: read + fit {cpu:.2f} s CPU '
          f'({wall:.2f} s wall; target < 60 s for 10 shifts)')
    for e in result.estimates:
        err = e.value / HIDDEN[e.key] - 1.0
        print(f'{e.key:34} hidden {HIDDEN[e.key]:.5g}  estimate {e.value:.5g}  error '
              f'{100 * err:+.3f} % (target {100 * TARGETS[e.key]:.0f} %)  95 % CI '
              f'+-{100 * e.relative_half_width:.3f} %  truth in CI: '
              f'{e.ci95[0] <= HIDDEN[e.key] <= e.ci95[1]}')
    for name, before in result.rms_before.items():
        print(f'rms {name:16} before {before:.4g}  after {result.rms_after[name]:.4g} '
              f'{calibration.UNITS[name]}')


if __name__ == '__main__':
    main()
