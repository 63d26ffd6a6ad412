"""synchro_sim sweep and montecarlo: physics of sweeps, reproducibility, outputs, Ctrl-C."""

import csv
import io
import json
import math
import signal
import subprocess
import sys
import time

from model_helpers import IDEAL
import numpy as np
import pytest
from synchro_ros.cli import sim
from synchro_ros.io.config import load_preset
from synchro_ros.studies import batch_runs

IDEAL_SET = [a for key, value in IDEAL.items() for a in ('--set', f'model.{key}={value}')]
# The closed forms also need constant friction: the presets have it (slope 0, no table).
STEP = ['--mesh-angle', '0.05', '--force', '400']


def _main(capsys, *args):
    rc = sim.main(list(args))
    out = capsys.readouterr()
    return rc, out.out, out.err


def _sweep_json(capsys, *args):
    rc, out, err = _main(capsys, 'sweep', *args, '--json')
    assert rc == 0, err
    doc = json.loads(out)                       # only the JSON object on stdout
    assert all(r['status'] == 'engaged' for r in doc['runs']), doc['runs']
    return doc


def _ratios(values):
    values = np.asarray(values, dtype=float)
    return values / values[0]


def test_sync_time_proportional_to_input_inertia(capsys):
    doc = _sweep_json(capsys, '--param', 'model.input.inertia_kgm2',
                      '--values', '0.006,0.012,0.024', *IDEAL_SET, *STEP)
    runs = doc['runs']
    norm = [r['sync_time_s'] / (r['model.input.inertia_kgm2']
                                * r['delta_omega_at_sync_start_rad_s']) for r in runs]
    assert np.allclose(_ratios(norm), 1.0, rtol=0.01), norm
    assert runs[2]['sync_time_s'] > 3.5 * runs[0]['sync_time_s']


def test_sync_time_proportional_to_speed_difference(capsys):
    doc = _sweep_json(capsys, '--param', 'delta_omega', '--values', '30:120:4',
                      *IDEAL_SET, *STEP)
    runs = doc['runs']
    assert [r['input_speed_rad_s'] - r['output_speed_rad_s'] for r in runs] == \
        pytest.approx([30, 60, 90, 120])
    norm = [r['sync_time_s'] / r['delta_omega_at_sync_start_rad_s'] for r in runs]
    assert np.allclose(_ratios(norm), 1.0, rtol=0.01), norm


def test_sync_time_inversely_proportional_to_force(capsys):
    doc = _sweep_json(capsys, '--param', 'force', '--values', '200,400,800',
                      *IDEAL_SET, '--mesh-angle', '0.05')
    runs = doc['runs']
    norm = [r['sync_time_s'] * r['force'] / r['delta_omega_at_sync_start_rad_s']
            for r in runs]
    assert np.allclose(_ratios(norm), 1.0, rtol=0.01), norm
    # Zero drag: the friction work J1*dw^2/2 does not depend on the force.
    work = [r['sync_friction_work_j'] / r['delta_omega_at_sync_start_rad_s'] ** 2
            for r in runs]
    assert np.allclose(_ratios(work), 1.0, rtol=0.01), work


def test_sweep_csv_plot_and_table(tmp_path, capsys):
    path, png = tmp_path / 'sweep.csv', tmp_path / 'sweep.png'
    rc, out, err = _main(capsys, 'sweep', '--param', 'model.cone.friction_coefficient',
                         '--values', '0.09,0.1,0.11', '--mesh-angle', '0.05',
                         '--csv', str(path), '--plot', str(png))
    assert rc == 0, err
    assert err == ''                               # stderr is no TTY: no progress bar
    lines = out.strip().splitlines()
    assert len(lines) == 4 and 'model.cone.friction_coefficient' in lines[0]
    rows = list(csv.DictReader(path.open()))
    assert [float(r['model.cone.friction_coefficient']) for r in rows] == [0.09, 0.1, 0.11]
    assert [r['status'] for r in rows] == ['engaged'] * 3
    times = [float(r['sync_time_s']) for r in rows]
    assert times == sorted(times, reverse=True)    # more friction, faster
    assert png.stat().st_size > 10_000


def test_montecarlo_reproducible_with_seed(capsys):
    args = ('montecarlo', '--runs', '6', '--vary', 'model.cone.friction_coefficient=0.05',
            '--vary', 'force=0.1', '--json')
    a = json.loads(_main(capsys, *args, '--seed', '7')[1])
    b = json.loads(_main(capsys, *args, '--seed', '7')[1])
    c = json.loads(_main(capsys, *args, '--seed', '8')[1])
    assert a == b
    assert [r['mesh_angle_rad'] for r in a['runs']] != [r['mesh_angle_rad'] for r in c['runs']]
    angles = [r['mesh_angle_rad'] for r in a['runs']]
    assert len(set(angles)) == 6 and all(0 <= x < 2 * math.pi / 32 for x in angles)
    forces = [r['force'] for r in a['runs']]
    assert len(set(forces)) == 6 and np.std(forces) > 1.0
    stats = a['summary']['statistics']['sync_time_s']
    values = [r['sync_time_s'] for r in a['runs']]
    assert set(stats) == {'n', 'mean', 'std', 'min', 'max', 'p5', 'p95'}
    assert stats['mean'] == pytest.approx(np.mean(values))
    assert stats['min'] == min(values) and stats['max'] == max(values)
    assert stats['p5'] == pytest.approx(np.percentile(values, 5))
    assert a['summary']['runs'] == 6 and sum(a['summary']['status'].values()) == 6


def test_montecarlo_table_and_csv(tmp_path, capsys):
    path = tmp_path / 'mc.csv'
    rc, out, err = _main(capsys, 'montecarlo', '--runs', '4', '--csv', str(path))
    assert rc == 0, err
    assert 'sync_time_s' in out and 'p95' in out and 'mesh situations' in out
    assert len(list(csv.DictReader(path.open()))) == 4


def test_run_many_gives_each_run_its_single_run_report():
    pr = load_preset('passenger_car')
    base = batch_runs.BaseRun(pr.params, pr.initial, pr.knob_force_n)
    specs = batch_runs.montecarlo_specs(base, 3, seed=2)
    loop = [batch_runs.simulate_one(s, batch_runs.RunOptions()) for s in specs]
    assert [r['mesh_angle_rad'] for r in loop] == [s.mesh_angle_rad for s in specs]
    assert batch_runs.run_many(specs) == loop


def test_progress_bar_only_on_a_terminal():
    class Tty(io.StringIO):
        def isatty(self):
            return True
    tty, pipe = Tty(), io.StringIO()
    for stream in (tty, pipe):
        bar = batch_runs.ProgressBar(stream)
        bar(1, 4)
        bar(4, 4)
    assert '\r[' in tty.getvalue() and '4/4 runs' in tty.getvalue()
    assert tty.getvalue().endswith('\n')
    assert pipe.getvalue() == ''


def test_ctrl_c_keeps_finished_runs(tmp_path, capsys, monkeypatch):
    real = batch_runs.simulate_one
    calls = []

    def interrupted_on_the_fourth(spec, options):
        calls.append(1)
        if len(calls) == 4:
            raise KeyboardInterrupt
        return real(spec, options)
    monkeypatch.setattr(batch_runs, 'simulate_one', interrupted_on_the_fourth)
    path = tmp_path / 'part.csv'
    rc, out, err = _main(capsys, 'montecarlo', '--runs', '10', '--csv', str(path), '--json')
    assert rc == 130
    assert err.strip().splitlines() == [
        f'synchro_sim montecarlo: interrupted after 3 of 10 runs; 3 written to {path}']
    assert len(list(csv.DictReader(path.open()))) == 3
    doc = json.loads(out)
    assert len(doc['runs']) == 3 and doc['requested_runs'] == 10


def test_sigint_stops_a_real_run(tmp_path):
    path = tmp_path / 'sig.csv'
    proc = subprocess.Popen([sys.executable, '-m', 'synchro_ros.cli.sim', 'montecarlo',
                             '--runs', '100000', '--csv', str(path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(10.0)   # start-up and 100000 run specs take 1-3 s (6+ s on a loaded machine)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert 'Traceback' not in err
    assert len(err.strip().splitlines()) == 1 and 'interrupted after' in err
    rows = list(csv.DictReader(path.open()))
    assert 0 < len(rows) < 100000
    assert 'runs' in out                    # the summary of what finished


@pytest.mark.parametrize('args,needle', [
    (['sweep', '--param', 'bogus', '--values', '1'], "--param 'bogus' is neither"),
    (['sweep', '--param', 'force', '--values', '1,x'], "force = 'x' is not a number"),
    (['sweep', '--param', 'force'], 'the following arguments are required: --values'),
    (['sweep', '--param', 'model.cone.count', '--values', '7'],
     'model.cone.count = 7 is out of range'),
    (['sweep', '--param', 'mesh_angle', '--values', '0,1'], 'mesh_angle_rad = 1.0'),
    (['montecarlo', '--runs', '0'], '--runs = 0 must be at least 1'),
    (['montecarlo', '--runs', '2', '--vary', 'model.cone.count=0.1'], 'only real-valued'),
    (['montecarlo', '--runs', '2', '--vary', 'force'], "--vary 'force' is not KEY=REL"),
    (['montecarlo', '--runs', '2', '--vary', 'force=0.9'], 'relative sigma must be in'),
    (['montecarlo', '--runs', '2', '--seed', '-1'], '--seed = -1 must not be negative'),
])
def test_bad_batch_input_is_one_line_and_exit_2(args, needle, capsys):
    with pytest.raises(SystemExit) if needle.startswith('the following') else _noop():
        rc, out, err = _main(capsys, *args)
        assert rc == 2 and out == ''
        lines = err.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0], err
    if needle.startswith('the following'):
        err = capsys.readouterr().err
        assert needle in err and len(err.strip().splitlines()) == 1


class _noop:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_help_of_the_subcommands():
    for command in ('sweep', 'montecarlo'):
        out = subprocess.run([sys.executable, '-m', 'synchro_ros.cli.sim', command, '--help'],
                             capture_output=True, text=True, timeout=60)
        assert out.returncode == 0 and f'synchro_sim {command}' in out.stdout
    out = subprocess.run([sys.executable, '-m', 'synchro_ros.cli.sim', '--help'],
                         capture_output=True, text=True, timeout=60)
    assert 'synchro_sim sweep --help' in out.stdout
