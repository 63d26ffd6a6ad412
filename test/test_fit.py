"""synchro_fit: calibration from a plant twin's session and from a foreign rosbag2 MCAP."""

import json
import pathlib
import subprocess
import sys

import pytest
from synchro_ros.cli.fit import main
from synchro_ros.io.config import load_preset

KEYS = 'model.cone.friction_coefficient,model.input.inertia_kgm2,model.input.drag_coulomb_nm'
# Targets of issue 14: relative error of each estimate.
TARGETS = {'model.cone.friction_coefficient': 0.02, 'model.input.inertia_kgm2': 0.03,
           'model.input.drag_coulomb_nm': 0.10}


def _fit(*args, timeout=180):
    return subprocess.run([sys.executable, '-m', 'synchro_ros.cli.fit', *args],
                          capture_output=True, text=True, timeout=timeout)


def _check_recovered(doc: dict, shifts: int) -> None:
    from plant_helpers import HIDDEN
    assert set(doc) == {'estimates', 'rms_before', 'rms_after', 'shifts'}
    assert doc['shifts'] == shifts and doc['rms_after'] < doc['rms_before']
    for key, limit in TARGETS.items():
        est = doc['estimates'][key]
        lo, hi = est['ci95']
        assert lo < est['value'] < hi
        assert abs(est['value'] / HIDDEN[key] - 1.0) < limit, (key, est, HIDDEN[key])


@pytest.fixture(scope='module')
def plant_session(tmp_path_factory) -> pathlib.Path:
    from plant_helpers import record_plant
    return record_plant(tmp_path_factory.mktemp('plant'), '/fitplant',
                        [60.0, 90.0, 70.0, 80.0, 65.0, 85.0])


def test_fit_of_a_plant_twin_session_recovers_its_hidden_parameters(
        plant_session: pathlib.Path, tmp_path: pathlib.Path, ctx) -> None:
    out, png = tmp_path / 'calibrated.yaml', tmp_path / 'fit.png'
    run = _fit(str(plant_session), '--fit', KEYS, '--json', '--out', str(out),
               '--plot', str(png))
    assert run.returncode == 0, run.stderr
    _check_recovered(json.loads(run.stdout), 6)
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    # The calibrated model is a preset: synchro_sim --model and the twin's preset take it.
    fitted = load_preset(str(out)).params.to_mapping()
    estimates = json.loads(run.stdout)['estimates']
    assert all(fitted[k] == estimates[k]['value'] for k in TARGETS)
    sim = subprocess.run([sys.executable, '-m', 'synchro_ros.cli.sim', '--model', str(out),
                          '--json'], capture_output=True, text=True, timeout=120)
    assert sim.returncode == 0 and json.loads(sim.stdout)['outcome'] == 'engaged'
    from test_twin_inprocess import make_twin
    twin = make_twin(ctx, start=False, preset=str(out))
    try:
        assert twin.state.model_params.to_mapping() == fitted
    finally:
        twin.destroy_node()


def test_text_report_prints_intervals_and_rms(plant_session: pathlib.Path, capsys) -> None:
    assert main([str(plant_session), '--fit', 'model.cone.friction_coefficient']) == 0
    text = capsys.readouterr().out
    assert '95 % interval' in text and 'gear_speed [rad/s]' in text and '6 shifts' in text


def test_without_the_torque_trace_friction_and_inertia_are_told_so(
        plant_session: pathlib.Path, tmp_path: pathlib.Path, capsys) -> None:
    # From speeds alone friction, inertia and drag nearly trade off (only their ratios
    # show): the fit refuses rather than return noise.
    no_torque = tmp_path / 'map.yaml'
    no_torque.write_text('torque_measured: false\n')
    assert main([str(plant_session), '--fit', KEYS, '--map', str(no_torque)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count('\n') == 0 and 'cannot be identified' in err


def test_a_foreign_rosbag2_mcap_with_a_map_file_fits(tmp_path: pathlib.Path, capsys) -> None:
    from plant_helpers import write_rig_bag
    bag = write_rig_bag(tmp_path, [60.0, 90.0, 75.0, 85.0])
    assert main([str(bag), '--map', str(tmp_path / 'rig_map.yaml'), '--fit', KEYS,
                 '--json']) == 0
    _check_recovered(json.loads(capsys.readouterr().out), 4)
    # Without the map its names are not ours: refused in one line.
    assert main([str(bag), '--fit', KEYS]) == 2
    assert 'map file' in capsys.readouterr().err


@pytest.mark.parametrize('args, fragment', [
    (['--fit', 'model.cone.no_such_key'], 'unknown key'),
    (['--fit', 'model.cone.count'], 'cannot be fitted'),
    (['--fit', 'model.thermal.specific_heat_j_per_kgk'], 'cannot be identified'),
    (['--fit', 'model.cone.friction_coefficient', '--map', 'MISSING.yaml'], 'map file'),
    (['--fit', 'model.cone.friction_coefficient', '--map', 'BAD'], 'unknown key'),
    (['--fit', 'model.cone.friction_coefficient', '--map', 'JOINT'], 'not in the JointState'),
])
def test_bad_inputs_exit_2_with_one_line(plant_session: pathlib.Path, tmp_path, args,
                                         fragment) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('force_topics: /x\n')
    joint = tmp_path / 'joint.yaml'
    joint.write_text('joints: {clutch_gear: nope}\n')
    args = [{'BAD': str(bad), 'JOINT': str(joint),
             'MISSING.yaml': str(tmp_path / 'missing.yaml')}.get(a, a) for a in args]
    run = _fit(str(plant_session), *args)
    assert run.returncode == 2, run.stdout
    assert run.stderr.count('\n') == 1 and fragment in run.stderr, run.stderr
    assert 'Traceback' not in run.stderr and run.stdout == ''


def test_sessions_without_shifts_or_not_mcap_exit_2(tmp_path: pathlib.Path) -> None:
    from plant_helpers import write_rig_bag
    bag = write_rig_bag(tmp_path, [3.0])        # below the 5 N threshold: no shift
    run = _fit(str(bag), '--map', str(tmp_path / 'rig_map.yaml'), '--fit',
               'model.cone.friction_coefficient')
    assert run.returncode == 2 and 'no shifts found' in run.stderr, run.stderr
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'not an mcap file at all')
    run = _fit(str(junk), '--fit', 'model.cone.friction_coefficient')
    assert run.returncode == 2 and run.stderr.count('\n') == 1, run.stderr


def test_a_synchro_sim_session_whose_force_starts_at_the_reset_fits_exactly(
        tmp_path: pathlib.Path, capsys) -> None:
    # The force acts from the reset on (no sample before it): the model starts at the
    # reset, and noise-free data give the value back to rounding.
    path = tmp_path / 'sim.mcap'
    sim = subprocess.run([sys.executable, '-m', 'synchro_ros.cli.sim', '--set',
                          'model.cone.friction_coefficient=0.11', '--mcap', str(path)],
                         capture_output=True, text=True, timeout=120)
    assert sim.returncode == 0, sim.stderr
    assert main([str(path), '--fit', 'model.cone.friction_coefficient', '--json']) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['shifts'] == 1 and doc['rms_after'] < 1e-9 < doc['rms_before']
    assert doc['estimates']['model.cone.friction_coefficient']['value'] == \
        pytest.approx(0.11, rel=1e-9)
