"""
Fingerprint of the model's results, for checking that a refactor is bit-identical.

Simulates the reference grid (both presets; step, ramp and driver force profiles and
velocity actuation; four mesh angles and the seeded draw; an up- and a downshift;
a few model options), steps one shift sample by sample through ``Synchronizer.step``
(the energy of every sample included), and runs ``synchro_sim`` in-process (text,
``--json``, ``--csv``, ``sweep`` and ``montecarlo``).  Prints one JSON object: per
run the report (floats as ``repr``) and a SHA-256 of the sampled time series.

Run: ``.venv/bin/python benchmarks/fingerprint_model.py > before.json``, change the
code, run again and compare the two files (they must be equal byte for byte).  It
runs the source tree with numba's cache in a directory named by a hash of the model's
sources: numba's own cache does not notice a change in another module of the kernel
(a cached ``stepper`` keeps the ``rhs`` it was compiled with).
"""

import contextlib
import hashlib
import io
import itertools
import json
import math
import os
import pathlib
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
_SOURCES = hashlib.sha256(b''.join(
    f.read_bytes() for f in sorted((ROOT / 'synchro_ros' / 'model').glob('*.py'))))
os.environ['NUMBA_CACHE_DIR'] = os.path.join(tempfile.gettempdir(),
                                             'numba-' + _SOURCES.hexdigest()[:16])

from synchro_ros.cli import sim as sim_cli  # noqa: E402
from synchro_ros.io.config import load_preset  # noqa: E402
from synchro_ros.model import (Command, DriverProfile, InitialState, RampProfile,  # noqa: E402
                               simulate, StepProfile, Synchronizer, VelocityProfile)

FRACTIONS = (0.0, 0.2, 0.45, 0.8)
OPTIONS = ({}, {'cone.count': 2, 'detent.kind': 'ball'},
           {'cone.count': 3, 'linkage.stiffness_n_per_m': 0.0,
            'ring.axial_stiffness_n_per_m': 2e7},
           {'cone.friction_slope_s_per_rad': 0.0004, 'ring.boost_angle_deg': 20.0})


def _exact(value):
    """Return ``value`` with every float as its repr (JSON keeps them exactly)."""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, dict):
        return {str(k): _exact(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_exact(v) for v in value]
    return value


def _series_hash(res) -> str:
    h = hashlib.sha256()
    for arr in [res.time_s, res.phase] + list(res.states.values()) + list(res.forces.values()):
        h.update(arr.tobytes())
    h.update(repr([(e.time_s, int(e.from_phase), int(e.to_phase), e.reason)
                   for e in res.events]).encode())
    h.update(repr(res.commands).encode())
    return h.hexdigest()


def _entry(res) -> dict:
    return {'report': _exact(res.report), 'status': res.status, 'message': res.message,
            'samples': len(res.time_s), 'series': _series_hash(res)}


def model_runs(out: dict) -> None:
    """Simulate the reference grid."""
    for preset, direction in itertools.product(('passenger_car', 'heavy_truck'),
                                               ('up', 'down')):
        pr = load_preset(preset)
        ini = pr.initial
        if direction == 'down':
            ini = InitialState(0.7 * ini.output_speed_rad_s, ini.output_speed_rad_s)
        pitch = 2 * math.pi / pr.params.gear.dog_teeth
        f = pr.knob_force_n
        profiles = (('step', StepProfile(f), 'force'), ('ramp', RampProfile(f, 2000.0), 'force'),
                    ('driver', DriverProfile(f), 'force'),
                    ('velocity', VelocityProfile(0.1), 'velocity'))
        for (name, prof, mode), frac in itertools.product(profiles, FRACTIONS + (None,)):
            angle = None if frac is None else frac * pitch
            res = simulate(pr.params, prof, ini, angle, seed=3, actuation_mode=mode)
            out[f'{preset}/{direction}/{name}/{frac}'] = _entry(res)
    for preset, over, frac in itertools.product(('passenger_car', 'heavy_truck'),
                                                OPTIONS[1:], (0.0, 0.5)):
        pr = load_preset(preset, over)
        angle = frac * 2 * math.pi / pr.params.gear.dog_teeth
        res = simulate(pr.params, StepProfile(pr.knob_force_n), pr.initial, angle)
        out[f'{preset}/options/{sorted(over)}/{frac}'] = _entry(res)


def stepped_run(out: dict) -> None:
    """Step a shift and its return to neutral sample by sample, energies included."""
    for preset in ('passenger_car', 'heavy_truck'):
        pr = load_preset(preset)
        sync = Synchronizer(pr.params, pr.initial, 0.01)
        h = hashlib.sha256()
        reports = []
        for k in range(900):
            force = pr.knob_force_n if k < 600 else -pr.knob_force_n
            r = sync.step(1e-3, Command(knob_force_n=force))
            h.update(repr((r.time_s, int(r.phase), r.state, r.forces, r.substeps,
                           sync.energy_j(sync.y))).encode())
            if r.report is not None:
                reports.append(_exact(r.report))
        out[f'{preset}/stepped'] = {'series': h.hexdigest(), 'reports': reports,
                                    'status': sync.status}


def _cli(argv) -> dict:
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        try:
            code = sim_cli.main(argv)
        except SystemExit as err:
            code = err.code
    return {'code': code, 'stdout': hashlib.sha256(stdout.getvalue().encode()).hexdigest(),
            'stderr': stderr.getvalue()}


def cli_runs(out: dict) -> None:
    """Run ``synchro_sim`` in-process; hash what it prints and writes."""
    cases = (['--json'], ['--preset', 'heavy_truck'], ['--profile', 'ramp', '--json'],
             ['--actuation', 'velocity', '--mesh-angle', '0.05', '--json'],
             ['--profile', 'driver', '--seed', '7'], ['--input-speed', '9000'],
             ['sweep', '--param', 'force', '--values', '200,400', '--json'],
             ['sweep', '--param', 'mesh_angle', '--values', '0:0.18:3', '--json'],
             ['montecarlo', '--runs', '6', '--seed', '2', '--json'],
             ['montecarlo', '--runs', '4', '--vary', 'model.cone.friction_coefficient=0.1',
              '--json'])
    for argv in cases:
        out['cli ' + ' '.join(argv)] = _cli(argv)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, 'run.csv')
        entry = _cli(['--csv', path, '--mesh-angle', '0.02'])
        with open(path, 'rb') as f:
            entry['csv'] = hashlib.sha256(f.read()).hexdigest()
        out['cli --csv'] = entry


def main() -> None:
    """Print the fingerprint as JSON."""
    out: dict = {}
    model_runs(out)
    stepped_run(out)
    cli_runs(out)
    print(json.dumps(out, indent=1, sort_keys=True))
    print(f'{len(out)} runs fingerprinted', file=sys.stderr)


if __name__ == '__main__':
    main()
