"""Batches on several processes: same results for any engine, dead workers, Ctrl-C, errors."""

import csv
import json
import os
import pickle
import pty
import re
import select
import shlex
import signal
import subprocess
import sys
import time

import pytest
from synchro_ros.cli import sim
from synchro_ros.io.config import load_preset
from synchro_ros.studies import batch_runs, parallel

HERE = os.path.dirname(os.path.abspath(__file__))
README = os.path.join(HERE, '..', 'README.md')
BATCH = ['montecarlo', '--runs', '60', '--seed', '4', '--vary', 'force=0.2',
         '--vary', 'model.cone.friction_coefficient=0.1', '--json']
_REFERENCE = {}


def _main(capsys, *args):
    rc = sim.main(list(args))
    out = capsys.readouterr()
    return rc, out.out, out.err


def _reference(capsys, tmp_path):
    if not _REFERENCE:
        path = tmp_path / 'one.csv'
        rc, out, err = _main(capsys, *BATCH, '--csv', str(path))
        assert rc == 0, err
        _REFERENCE.update(json=out, csv=path.read_bytes())
    return _REFERENCE


@pytest.mark.parametrize('engine,kill', [(['--workers', '2'], True), (['--workers', '3'], False),
                                         (['--dask', 'local', '--workers', '2'], True)])
def test_same_runs_and_summary_on_any_engine_even_when_a_worker_dies(
        engine, kill, capsys, tmp_path, monkeypatch):
    pytest.importorskip('distributed') if '--dask' in engine else None
    ref = _reference(capsys, tmp_path)
    marker = tmp_path / 'killed'
    if kill:
        monkeypatch.setenv(parallel.KILL_HOOK, f'17:{marker}')   # run 17's worker: SIGKILL
    path = tmp_path / 'many.csv'
    rc, out, err = _main(capsys, *BATCH, '--csv', str(path), *engine)
    assert rc == 0, err
    assert out == ref['json']                   # every run and the summary, bit for bit
    assert path.read_bytes() == ref['csv']
    doc = json.loads(out)
    assert len(doc['runs']) == 60 and [r['run'] for r in doc['runs']] == list(range(60))
    lines = err.strip().splitlines()
    assert marker.exists() == kill              # the worker of run 17 did die
    if not kill:
        assert err == ''
        return
    # The dead worker's chunk (local pool: every chunk in flight) was run again, once.
    assert lines and all('a worker died; runs ' in line and 'run again' in line
                         for line in lines), err
    assert any(int(a) <= 17 <= int(b) for a, b in
               (re.search(r'runs (\d+)-(\d+)', line).groups() for line in lines))


def test_chunking_does_not_change_a_run():
    pr = load_preset('passenger_car')
    base = batch_runs.BaseRun(pr.params, pr.initial, pr.knob_force_n)
    draws = batch_runs.MonteCarloDraws(base, 7, 2, {'force': 0.1,
                                                    'model.cone.friction_coefficient': 0.2})
    specs = list(draws)
    whole = batch_runs.run_many(specs)
    for size in (1, 3, 7):
        for runs in (specs, draws):               # given runs, or drawn chunk by chunk
            got = []
            stats = parallel.run_batch(runs, batch_runs.RunOptions(),
                                       lambda chunk: got.extend(chunk.reports), size=size)
            assert got == whole and stats.runs_done == 7
    # A run's draws depend only on the seed and its index, not on the runs before it.
    assert [draws.slice(i, i + 1).draw().specs[0] for i in (6, 2, 0)] == \
        [specs[6], specs[2], specs[0]]


def test_a_worker_is_sent_the_seed_and_a_run_range_not_the_runs():
    pr = load_preset('passenger_car')
    base = batch_runs.BaseRun(pr.params, pr.initial, pr.knob_force_n)
    draws = batch_runs.MonteCarloDraws(base, 10 ** 5, 5, {'model.cone.friction_coefficient': 0.1})
    small, large = (len(pickle.dumps(draws.slice(0, n))) for n in (1, 1000))
    assert large - small < 8 and large < 4000   # a few kB, whatever the run count


def _default_sigint():
    signal.signal(signal.SIGINT, signal.SIG_DFL)   # even if this process ignores it


def _wait_for_progress(fd, proc, deadline_s):
    """Read the child's progress bar (a pty) until some runs are done; return the text."""
    text = ''
    end = time.monotonic() + deadline_s
    while time.monotonic() < end and proc.poll() is None:
        ready, _, _ = select.select([fd], [], [], 0.2)
        if ready:
            text += os.read(fd, 65536).decode(errors='replace')
            if re.search(r'\] [1-9]\d*/100000 runs', text):
                return text
    raise AssertionError(f'no run finished in {deadline_s} s: {text!r}')


@pytest.mark.parametrize('engine', [['--workers', '2'], ['--dask', 'local', '--workers', '2']])
def test_ctrl_c_during_a_distributed_batch_keeps_finished_runs(engine, tmp_path):
    pytest.importorskip('distributed') if '--dask' in engine else None
    path = tmp_path / 'sig.csv'
    master, slave = pty.openpty()               # stderr a terminal: the progress bar
    proc = subprocess.Popen([sys.executable, '-m', 'synchro_ros.cli.sim', 'montecarlo',
                             '--runs', '100000', '--csv', str(path), *engine],
                            stdout=subprocess.PIPE, stderr=slave, text=True,
                            start_new_session=True, preexec_fn=_default_sigint)
    os.close(slave)
    try:
        _wait_for_progress(master, proc, 90.0)
        os.killpg(proc.pid, signal.SIGINT)      # as Ctrl-C on a terminal: to every process
        out, _ = proc.communicate(timeout=60)
        err = ''
        while select.select([master], [], [], 0.5)[0]:
            try:
                err += os.read(master, 65536).decode(errors='replace')
            except OSError:
                break
    finally:
        os.close(master)
        proc.kill() if proc.poll() is None else None
    assert proc.returncode == 130, err
    assert 'Traceback' not in err and 'ERROR' not in err, err
    lines = [line for line in err.replace('\r', '\n').splitlines()
             if line.strip() and not line.startswith('[')]
    assert len(lines) == 1 and 'interrupted after' in lines[0], err
    rows = list(csv.DictReader(path.open()))
    assert 0 < len(rows) < 100000
    assert f'interrupted after {len(rows)} of 100000 runs' in lines[0]
    runs = [int(r['run']) for r in rows]
    assert runs == sorted(set(runs))            # whole chunks, in run order
    assert out.startswith(f'runs {len(rows)}:')  # the summary of what finished


@pytest.mark.parametrize('address,needle', [
    ('tcp://127.0.0.1:1', 'cannot reach the dask scheduler tcp://127.0.0.1:1'),
    ('127.0.0.1', "--dask '127.0.0.1' is neither local nor a scheduler address"),
    ('tcp://', "--dask 'tcp://' is neither local"),
])
def test_bad_dask_address_is_one_line_and_exit_2(address, needle, capsys):
    pytest.importorskip('distributed')
    start = time.monotonic()
    rc, out, err = _main(capsys, 'montecarlo', '--runs', '4', '--dask', address)
    assert rc == 2 and out == ''
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], err
    assert time.monotonic() - start < 15.0      # a bounded connect timeout (3 s)


@pytest.mark.parametrize('workers,needle', [('0', '--workers 0 is out of range'),
                                            ('two', "--workers 'two' is neither")])
def test_bad_worker_count_is_one_line_and_exit_2(workers, needle, capsys):
    rc, out, err = _main(capsys, 'montecarlo', '--runs', '4', '--workers', workers)
    assert rc == 2 and out == '' and len(err.strip().splitlines()) == 1 and needle in err


def test_without_dask_the_option_says_how_to_install_and_workers_still_work(
        capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, 'distributed', None)   # import fails as if absent
    rc, out, err = _main(capsys, 'montecarlo', '--runs', '4', '--dask', 'local')
    assert rc == 2 and out == ''
    assert err.strip() == ('synchro_sim montecarlo: error: --dask needs dask and '
                           "distributed: pip install 'synchro_ros[cluster]'")
    rc, out, err = _main(capsys, 'montecarlo', '--runs', '4', '--workers', '2', '--json')
    assert rc == 0 and len(json.loads(out)['runs']) == 4, err


def test_study_on_workers_gives_the_same_csv(tmp_path):
    from synchro_ros.cli import study
    pytest.importorskip('matplotlib')
    one = study.run_study('second_bump', str(tmp_path / 'one'), quick=True)
    two = study.run_study('second_bump', str(tmp_path / 'two'), quick=True, workers='2')
    assert open(one[1], 'rb').read() == open(two[1], 'rb').read()


# -- Monte Carlo draws the model refuses --------------------------------------------------
def _readme_command(prefix, needle=''):
    with open(README, encoding='utf-8') as text:
        lines = [line.strip()[2:] for line in text
                 if line.strip().startswith('$ ' + prefix) and needle in line]
    assert len(lines) == 1, lines
    return shlex.split(lines[0])[1:]            # without 'synchro_sim'


def test_readme_montecarlo_example_redraws_instead_of_aborting(capsys, tmp_path,
                                                               monkeypatch):
    args = _readme_command('synchro_sim montecarlo', '--vary')
    assert args[:3] == ['montecarlo', '--runs', '500'] and '--csv' in args
    args[2] = '60'                              # the README's command with fewer runs
    monkeypatch.chdir(tmp_path)                 # its --csv mc.csv lands here
    rc, out, err = _main(capsys, *args)
    assert rc == 0, err
    rows = list(csv.DictReader((tmp_path / 'mc.csv').open()))
    assert len(rows) == 60
    match = re.search(r'redrawn draws \(refused by the model\): '
                      r'model\.cone\.friction_coefficient (\d+)', out)
    assert match and int(match.group(1)) >= 1, out   # run 17 drew mu above static mu
    static = load_preset('passenger_car').params.cone.static_friction_coefficient
    assert all(float(r['model.cone.friction_coefficient']) <= static for r in rows)


def test_readme_sweep_example_runs(capsys):
    args = _readme_command('synchro_sim sweep', 'model.input.inertia_kgm2')
    rc, out, err = _main(capsys, *args)
    assert rc == 0, err
    assert len(json.loads(out)['runs']) == 4


def test_redraw_and_clip_counts(monkeypatch):
    pr = load_preset('passenger_car')
    base = batch_runs.BaseRun(pr.params, pr.initial, pr.knob_force_n)
    key = 'model.cone.friction_coefficient'
    static = pr.params.cone.static_friction_coefficient
    draws = batch_runs.MonteCarloDraws(base, 200, 3, {key: 0.3})
    specs = list(draws)
    assert len(specs) == 200 and sum(n[key] for n in draws.redrawn.values()) > 10
    assert all(s.params.cone.friction_coefficient <= static for s in specs)
    assert not draws.clipped
    assert [s.inputs for s in specs] == [s.inputs for s in draws]   # drawn again: same
    monkeypatch.setattr(batch_runs, 'MAX_REDRAWS', 1)
    specs = list(draws)
    clipped = sorted(draws.clipped)
    assert clipped and clipped == sorted(draws.redrawn)
    nominal = pr.params.cone.friction_coefficient
    assert all(specs[i].params.cone.friction_coefficient == nominal for i in clipped)


@pytest.mark.parametrize('engine', [[], ['--workers', '2']])
def test_redraw_counts_in_the_json_summary(engine, capsys):
    rc, out, err = _main(capsys, 'montecarlo', '--runs', '30', '--seed', '0', '--vary',
                         'model.cone.friction_coefficient=0.1', '--json', *engine)
    assert rc == 0, err
    summary = json.loads(out)['summary']
    assert summary['redrawn'] == {'model.cone.friction_coefficient': 1}   # run 17's draw
    assert summary['clipped'] == {}
