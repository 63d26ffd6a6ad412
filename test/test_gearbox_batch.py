"""synchro_sim sweep and montecarlo --gearbox: one gearbox shift sequence per run."""

import json
import os
import shlex

import pytest
from synchro_ros.cli import sim
from synchro_ros.io.gearbox_config import load_gearbox_preset
from synchro_ros.model.gearbox_runner import run_shifts, ShiftPlan
from synchro_ros.studies import gearbox_batch

README = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'README.md')
DOWNSHIFT = ['--gearbox', '--shifts', '3-2', '--output-speed', '60']
MC = ['montecarlo', '--gearbox', '--shifts', '1-2,2-3', '--runs', '12', '--seed', '7',
      '--vary', 'model.clutch.drag_torque_nm=0.3', '--vary', 'force=0.1', '--json']


def _main(capsys, *args):
    rc = sim.main(list(args))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_clutch_drag_lengthens_a_downshift_until_it_cannot_synchronize(capsys):
    rc, out, err = _main(capsys, 'sweep', *DOWNSHIFT, '--param', 'model.clutch.drag_torque_nm',
                         '--values', '0,1,2,3,4', '--json')
    assert rc == 0, err
    runs = json.loads(out)['runs']
    assert [r['model.clutch.drag_torque_nm'] for r in runs] == [0, 1, 2, 3, 4]
    engaged, last = runs[:4], runs[4]
    assert all(r['status'] == 'engaged' for r in engaged), runs
    sync = [r['sync_time_s'] for r in engaged]
    assert all(b > a for a, b in zip(sync, sync[1:])), sync
    assert sync[-1] > 1.25 * sync[0], sync
    # Delta omega at the idler of 2nd: w_out (i_3 / i_2 - 1), before the drag acts.
    p = load_gearbox_preset('passenger_car_6speed').params
    expected = 60.0 * (p.ratio(3) / p.ratio(2) - 1.0)
    for r in engaged:
        assert r['delta_omega_at_sync_start_rad_s'] == pytest.approx(expected, rel=0.05)
    # Drag at the idler above the index torque: the ring stays blocked, the lever out.
    assert last['status'] == 'sync_timeout' and last['sync_time_s'] is None
    assert all(r['seed'] == 0 and r['from_gear'] == 3 and r['to_gear'] == 2 for r in runs)


def _readme_example():
    """Return the README's gearbox sweep command and the table printed under it."""
    with open(README, encoding='utf-8') as text:
        lines = [line.strip() for line in text]
    start = [i for i, line in enumerate(lines) if line.startswith('$ synchro_sim sweep --gearbox')]
    assert len(start) == 1
    table = []
    for line in lines[start[0] + 1:]:
        if not line:
            break
        table.append(line.split())
    return shlex.split(lines[start[0]][2:])[1:], table


def _cell(text, approx=False):
    try:
        number = float(text)
    except ValueError:
        return text
    return pytest.approx(number, rel=1e-3, abs=1e-9) if approx else number


def test_the_readme_gearbox_sweep_prints_its_table(capsys):
    args, table = _readme_example()
    rc, out, err = _main(capsys, *args)
    assert rc == 0, err
    printed = [line.split() for line in out.splitlines()]
    assert printed[0] == table[0] and len(printed) == len(table) == 10
    for row, expected in zip(printed[1:], table[1:]):
        assert [_cell(c) for c in row] == [_cell(c, approx=True) for c in expected]


def test_a_sequence_has_its_report_keys_per_shift(capsys, tmp_path):
    path = tmp_path / 'seq.csv'
    rc, out, err = _main(capsys, 'sweep', '--gearbox', '--shifts', '1-2,2-1,1-2',
                         '--param', 'force', '--values', '60,90', '--csv', str(path))
    assert rc == 0, err
    head = out.splitlines()[0].split()
    assert head[:3] == ['run', 'force', 'status'] and '1-2#2.sync_time_s' in head
    columns = path.read_text().splitlines()[0].split(',')
    for prefix in ('1-2', '2-1', '1-2#2'):
        for key in ('sync_time_s', 'pull_out_force_n', 'total_shift_time_s', 'from_gear'):
            assert f'{prefix}.{key}' in columns
    assert gearbox_batch.prefixes([(1, 2), (2, 1), (1, 2)]) == ['1-2', '2-1', '1-2#2']


def test_montecarlo_is_the_same_on_one_and_two_workers(capsys):
    rc, one, err = _main(capsys, *MC)
    assert rc == 0, err
    rc, two, err = _main(capsys, *MC, '--workers', '2')
    assert rc == 0, err
    assert one == two
    doc = json.loads(one)
    runs, stats = doc['runs'], doc['summary']['statistics']
    assert len(runs) == 12 and doc['summary']['status'] == {'engaged': 12}
    assert len({r['seed'] for r in runs}) == 12
    assert len({r['model.clutch.drag_torque_nm'] for r in runs}) == 12
    assert stats['2-3.sync_time_s']['n'] == 12 and stats['1-2.sync_time_s']['std'] > 0
    # A run is reproduced by a single sequence with its drawn values and seed.
    r = runs[5]
    pr = load_gearbox_preset('passenger_car_6speed',
                             {'model.clutch.drag_torque_nm': r['model.clutch.drag_torque_nm']})
    plan = ShiftPlan(**{**pr.plan, 'knob_force_n': r['force']})
    again = run_shifts(pr.params, [(1, 2), (2, 3)], pr.output_speed_rad_s, plan, r['seed'])
    assert again.reports[1]['sync_time_s'] == r['2-3.sync_time_s']
    assert again.reports[0]['mesh_angle_rad'] == r['1-2.mesh_angle_rad']


@pytest.mark.parametrize('argv,text', [
    (['sweep', *DOWNSHIFT, '--param', 'model.clutch.bogus', '--values', '1'],
     'not a model parameter of the gearbox'),
    (['sweep', *DOWNSHIFT, '--param', 'model.clutch.drag_torque_nm', '--values', '1,abc'],
     'not a valid value'),
    (['sweep', *DOWNSHIFT, '--param', 'model.clutch.drag_torque_nm', '--values', '500'],
     'out of range'),
    (['sweep', *DOWNSHIFT, '--param', 'model.input.inertia_kgm2', '--values', '1'],
     'derived'),
    (['sweep', *DOWNSHIFT, '--param', 'mesh_angle', '--values', '0.5'], 'one dog pitch'),
    (['sweep', *DOWNSHIFT, '--param', 'delta_omega', '--values', '1'], 'neither one of'),
    (['sweep', *DOWNSHIFT, '--param', 'shift.knob_force_n', '--values', 'nan'], 'not finite'),
    (['sweep', '--gearbox', '--param', 'force', '--values', '1'], 'needs --shifts'),
    (['sweep', '--shifts', '3-2', '--param', 'force', '--values', '1'], 'needs --gearbox'),
    (['sweep', *DOWNSHIFT, '--input-speed', '9', '--param', 'force', '--values', '1'],
     'does not apply to gearbox runs'),
    (['sweep', '--gearbox', '--shifts', '3-7', '--param', 'force', '--values', '1'],
     'is not one of 1..6'),
    (['montecarlo', *DOWNSHIFT, '--runs', '3', '--vary', 'model.cone.count=0.1'],
     'only real-valued'),
    (['montecarlo', *DOWNSHIFT, '--runs', '3', '--vary', 'model.clutch.drag_torque_nm=2'],
     'sigma'),
    (['montecarlo', *DOWNSHIFT, '--runs', '0'], 'at least 1'),
    (['montecarlo', *DOWNSHIFT, '--runs', '3', '--throttle', '1e4'], 'out of range'),
])
def test_bad_input_is_one_line_and_exit_2(argv, text, capsys):
    rc, out, err = _main(capsys, *argv)
    assert rc == 2 and out == ''
    assert len(err.strip().splitlines()) == 1 and text in err, err
    assert 'Traceback' not in err
