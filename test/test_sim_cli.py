"""synchro_sim: one shift from the command line."""

import csv
import json
import subprocess
import sys

import pytest

from synchro_ros.model import REPORT_KEYS


def _sim(*args, timeout=120):
    return subprocess.run([sys.executable, '-m', 'synchro_ros.cli.sim', *args],
                          capture_output=True, text=True, timeout=timeout)


def test_json_prints_only_the_report():
    out = _sim('--json', '--mesh-angle', '0.05')
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)               # nothing else on stdout
    assert set(REPORT_KEYS) <= set(report)
    assert report['completed'] and report['mesh_angle_rad'] == 0.05
    assert 'phase_start_s.synchronization' in report


def test_truck_preset_set_override_and_csv(tmp_path):
    path = tmp_path / 'shift.csv'
    out = _sim('--preset', 'heavy_truck', '--set', 'model.cone.count=3', '--profile', 'ramp',
               '--ramp-rate', '3000', '--csv', str(path), '--json')
    assert out.returncode == 0, out.stderr
    rows = list(csv.DictReader(path.open()))
    assert rows[0]['phase'] == 'neutral' and rows[-1]['phase'] == 'engaged'
    assert float(rows[-1]['sleeve_position_m']) == pytest.approx(0.013)
    double = json.loads(_sim('--preset', 'heavy_truck', '--json', '--profile', 'ramp',
                             '--ramp-rate', '3000').stdout)
    assert json.loads(out.stdout)['sync_time_s'] < double['sync_time_s']   # 3 cones: faster


@pytest.mark.parametrize('args,needle', [
    (['--set', 'model.cone.count=7'], 'model.cone.count = 7 is out of range [1, 3]'),
    (['--set', 'model.cone.nope=1'], 'unknown model parameter(s): model.cone.nope'),
    (['--set', 'novalue'], "--set 'novalue' is not KEY=VALUE"),
    (['--preset', 'tractor'], "preset 'tractor'"),
    (['--force', 'x'], 'invalid float value'),
    (['--mesh-angle', '5'], 'mesh_angle_rad = 5.0 is out of range'),
])
def test_bad_input_is_one_line_and_exit_2(args, needle):
    out = _sim(*args)
    assert out.returncode == 2
    assert out.stdout == ''
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], out.stderr
    assert 'Traceback' not in out.stderr


def test_human_report_and_help():
    out = _sim('--mesh-angle', '0.0')
    assert out.returncode == 0
    assert 'mesh_situation' in out.stdout and 'straight' in out.stdout
    assert 'phase timeline:' in out.stdout
    # One boolean spelling everywhere: as the twin's shift_report and the CSV files.
    values = dict(line.split(None, 1) for line in out.stdout.splitlines()
                  if line and not line.startswith(' ') and len(line.split(None, 1)) == 2)
    assert values['completed'] == 'true' and values['clash'] == 'false'
    assert 'True' not in out.stdout and 'False' not in out.stdout
    assert _sim('--help').returncode == 0


def test_mcap_session_reads_in_rosbags_and_resimulates(tmp_path):
    from rosbags.highlevel import AnyReader
    path = tmp_path / 'run.mcap'
    out = _sim('--mesh-angle', '0.05', '--mcap', str(path), '--json')
    assert out.returncode == 0, out.stderr
    with AnyReader([path]) as reader:
        topics = {c.topic for c in reader.connections}
        n = sum(1 for conn, _, raw in reader.messages()
                if reader.deserialize(raw, conn.msgtype) is not None)
    assert {'/joint_states', '/phase', '/shift_report'} <= topics and n > 100
    resim = subprocess.run([sys.executable, '-m', 'synchro_ros.ros.replay_node',
                            '--resimulate', str(path)], capture_output=True, text=True,
                           timeout=120)
    assert resim.returncode == 0 and 'PASS' in resim.stdout
    again = _sim('--mcap', str(path))
    assert again.returncode == 2 and 'never overwritten' in again.stderr


def test_output_into_a_closed_pipe_is_not_a_traceback():
    proc = subprocess.run(f'{sys.executable} -m synchro_ros.cli.sim | head -1', shell=True,
                          capture_output=True, text=True, timeout=120)
    assert proc.stdout.startswith('completed') and 'Traceback' not in proc.stderr
