"""synchro_sim gearbox: shift sequences from the command line."""

import csv
import json
import subprocess
import sys

import pytest

from synchro_ros.cli import sim
from synchro_ros.model.gearbox_report import GEARBOX_REPORT_KEYS
from synchro_ros.model.gearbox_runner import SERIES


def test_json_csv_and_mcap_of_an_upshift_chain(tmp_path):
    csv_path, mcap = tmp_path / 'seq.csv', tmp_path / 'seq.mcap'
    out = subprocess.run([sys.executable, '-m', 'synchro_ros.cli.sim', 'gearbox', '--shifts',
                          '1-2,2-3,3-4', '--output-speed', '40', '--json', '--csv',
                          str(csv_path), '--mcap', str(mcap)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)                      # nothing else on stdout
    assert list(doc) == ['shifts'] and len(doc['shifts']) == 3
    for report, (a, b) in zip(doc['shifts'], ((1, 2), (2, 3), (3, 4))):
        assert set(GEARBOX_REPORT_KEYS) <= set(report)
        assert (report['from_gear'], report['to_gear'], report['outcome']) == (a, b, 'engaged')
    assert doc['shifts'][1]['select_time_s'] > doc['shifts'][0]['select_time_s']  # the gate
    with open(csv_path) as stream:
        rows = list(csv.reader(stream))
    assert rows[0] == list(SERIES) and len(rows) > 300
    info = subprocess.run([sys.executable, '-m', 'synchro_ros.cli.info', '--json', str(mcap)],
                          capture_output=True, text=True, timeout=120)
    assert info.returncode == 0, info.stderr
    summary = json.loads(info.stdout)
    assert len(summary['shifts']) == 3
    assert summary['shifts'][2]['values']['to_gear'] == '4'
    assert json.loads(summary['metadata']['synchro_ros']['shifts']) == [[1, 2], [2, 3], [3, 4]]


def test_clutch_drag_and_closed_clutch_options(capsys):
    assert sim.main(['gearbox', '--shifts', '2-3', '--output-speed', '60', '--clutch-closed',
                     '--throttle', '150', '--json']) == 0
    report = json.loads(capsys.readouterr().out)['shifts'][0]
    assert report['outcome'] == 'pull_out_blocked'
    assert sim.main(['gearbox', '--shifts', '3-2', '--output-speed', '60',
                     '--clutch-drag', '0.8', '--json', '--mesh-angle', '0']) == 0
    dragged = json.loads(capsys.readouterr().out)['shifts'][0]
    assert sim.main(['gearbox', '--shifts', '3-2', '--output-speed', '60', '--json',
                     '--mesh-angle', '0']) == 0
    plain = json.loads(capsys.readouterr().out)['shifts'][0]
    assert dragged['sync_time_s'] > plain['sync_time_s']


@pytest.mark.parametrize('argv, text', [
    (['--shifts', '1-2,3-4'], 'does not start in gear 2'),
    (['--shifts', '1-7'], 'gear 7 is not one of 1..6'),
    (['--shifts', '1+2'], 'is not FROM-TO'),
    (['--shifts', '2-2'], 'same gear'),
    (['--shifts', '1-2', '--output-speed', 'nan'], 'not finite'),
    (['--shifts', '1-2', '--output-speed', '-5'], 'out of range'),
    (['--shifts', '1-2', '--clutch-drag', '-1'], 'out of range'),
    (['--shifts', '1-2', '--throttle', '1e6'], 'out of range'),
    (['--shifts', '1-2', '--force', '0'], 'must be > 0'),
    (['--shifts', '1-2', '--preset', 'tractor'], 'neither one of'),
    (['--shifts', '1-2', '--set', 'model.gearbox.ratios=[1,2]'], 'must fall strictly'),
    (['--shifts', '1-2', '--set', 'model.nope.x=1'], 'unknown model parameter'),
    (['--shifts', '1-2', '--set', 'novalue'], 'is not KEY=VALUE'),
    (['--shifts', '1-2', '--mesh-angle', '9'], 'out of range'),
    (['--output-speed', '40'], 'required'),
])
def test_bad_input_is_one_line_and_exit_2(argv, text, capsys):
    with pytest.raises(SystemExit) as done:
        status = sim.main(['gearbox', *argv])
        raise SystemExit(status)
    err = capsys.readouterr().err
    assert done.value.code == 2
    assert text in err and err.count('\n') == 1 and 'Traceback' not in err


def test_a_bad_preset_file_is_one_line(tmp_path, capsys):
    bad = tmp_path / 'box.yaml'
    bad.write_text('model:\n  gearbox:\n    ratios: [3.0, 2.0]\n    idler_inertias_kgm2: [0.1]\n')
    assert sim.main(['gearbox', '--preset', str(bad), '--shifts', '1-2']) == 2
    err = capsys.readouterr().err
    assert 'one per gear' in err and err.count('\n') == 1
