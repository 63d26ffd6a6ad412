"""synchro_shift against a twin in another process: exit codes and report output."""

import json
import os
import subprocess
import sys

import pytest
from test_twin_graph import start_twin, stop_twin


def _env() -> dict:
    return dict(os.environ, PYTHONUNBUFFERED='1')


def shift(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    """Run synchro_shift and return its result."""
    return subprocess.run([sys.executable, '-m', 'synchro_ros.ros.shift_node', *args],
                          env=_env(), capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope='module')
def twins():
    procs = {'engage': start_twin('/ts_ok', 'publish_rate_hz:=200'),
             'clash': start_twin('/ts_clash', 'publish_rate_hz:=200',
                                 'model.cone.friction_coefficient:=0.03')}
    try:
        yield procs
    finally:
        for proc in procs.values():
            stop_twin(proc)


def test_engaged_exits_0_and_prints_the_report(twins) -> None:
    result = shift('--namespace', '/ts_ok', '--reset', '--profile', 'driver', '--force', '70')
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].startswith('engaged in ')
    keys = [line.split()[0] for line in lines[1:]]
    assert 'shift_time_s' in keys and 'phase_start_s.engaged' in keys
    # Aligned: every value starts in the same column.
    columns = set()
    for line in lines[1:]:
        key, value = line.split(maxsplit=1)
        columns.add(line.index(value, line.index(key) + len(key)))
    assert len(columns) == 1


def test_json_report_and_step_profile(twins) -> None:
    result = shift('--namespace', 'ts_ok', '--reset', '--profile', 'step', '--json')
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report['completed'] is True and report['clash'] is False
    assert isinstance(report['shift_time_s'], float) and report['peak_knob_force_n'] == 70.0


def test_clash_exits_1(twins) -> None:
    result = shift('--namespace', '/ts_clash', '--reset', '--profile', 'ramp', '--json')
    assert result.returncode == 1, result.stderr
    report = json.loads(result.stdout)
    assert report['clash'] is True and report['outcome'] == 'clash'


def test_no_twin_exits_2_with_one_line() -> None:
    result = shift('--namespace', '/nobody_here', '--discovery-timeout', '1.5')
    assert result.returncode == 2
    assert result.stderr.strip() == \
        'synchro_shift: no twin found at /nobody_here (no publisher of /nobody_here/phase ' \
        'within 1.5 s)'


def test_bad_option_exits_2() -> None:
    result = shift('--rate-hz', '-5')
    assert result.returncode == 2 and 'rate-hz' in result.stderr
    assert 'Traceback' not in result.stderr
