"""
The health ledger across twin processes.

A restart continues the count, a corrupt state file is reported in one line and starts
afresh, the session and ``synchro_info`` hold the ledger.
"""

import json
import pathlib
import subprocess
import sys

from std_srvs.srv import Trigger
from test_twin_graph import Probe, start_twin, stop_twin

NS = '/thl'


def one_shift(state_file: pathlib.Path, directory: pathlib.Path) -> str:
    """Run a twin with ``state_file`` for one recorded shift; return its output."""
    proc = start_twin(NS, f'health.state_file:={state_file}', 'recording.enabled:=true',
                      f'recording.directory:={directory}', 'publish_rate_hz:=200.0',
                      'real_time_factor:=2.0', 'command_timeout_s:=0.2')
    probe = Probe(NS)
    try:
        probe.wait_ready()
        assert probe.call(Trigger, 'reset', Trigger.Request()).success
        probe.push(70.0, 10.0, until=lambda: probe.reports)
        assert probe.reports, 'no shift report'
        probe.push(0.0, 0.2)
    finally:
        probe.close()
        out = stop_twin(proc)
    return out


def info(path: pathlib.Path) -> dict:
    """Return ``synchro_info --json`` of a session."""
    run = subprocess.run([sys.executable, '-m', 'synchro_ros.cli.info', '--json', str(path)],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


def test_ledger_survives_restart_and_corrupt_file_starts_afresh(tmp_path) -> None:
    state = tmp_path / 'ring.json'
    out = one_shift(state, tmp_path / 'a')
    assert 'does not exist: a fresh ledger' in out
    first = json.loads(state.read_text())
    assert first['format'] == 'synchro_ros/health' and first['ring'] == f'{NS}/synchro_twin'
    assert first['shifts'] == 1 and first['engaged'] == 1
    assert first['peak_ring_temperature_k'] > 353.15      # above the oil's
    out = one_shift(state, tmp_path / 'b')                 # a restarted twin counts on
    assert 'health ledger of 1 shift(s) read from' in out
    second = json.loads(state.read_text())
    assert second['shifts'] == 2
    assert second['cumulative_friction_work_j'] > first['cumulative_friction_work_j']
    assert not [p for p in tmp_path.iterdir() if p.name.endswith('.tmp')]
    session = info(next((tmp_path / 'b').glob('*.mcap')))
    ledger = session['health'][f'{NS}/synchro_twin/health']
    assert ledger['shifts'] == 2 and ledger['ring'] == f'{NS}/synchro_twin'
    state.write_text('{"format": "synchro_ros/health", "version": 1, "shifts": -3')
    out = one_shift(state, tmp_path / 'c')
    lines = [line for line in out.splitlines() if 'is corrupt' in line]
    assert len(lines) == 1 and 'Traceback' not in out, out
    assert json.loads(state.read_text())['shifts'] == 1
