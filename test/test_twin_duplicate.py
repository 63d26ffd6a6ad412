"""Two synchro_twin processes with one fully qualified node name: the second refuses."""

import os
import subprocess
import sys
import time

from synchro_ros.ros import twin_core as core
from synchro_ros.ros import twin_guard
from test_twin_graph import Probe, start_twin, stop_twin


def test_duplicate_check_matches_fully_qualified_names() -> None:
    check = twin_guard.DuplicateCheck(['/synchro_twin', '/a/synchro_twin'], window_s=0.0)
    assert check.expired
    assert check.found([('synchro_twin', '/'), ('synchro_twin', '/b'),
                        ('synchro_twin', '/a'), ('probe', '/')]) == ''
    refusal = check.found([('synchro_twin', '/a'), ('synchro_twin', '/a')])
    assert '/a/synchro_twin is already on the graph' in refusal and '\n' not in refusal
    assert core.parse_args(['--allow-duplicate', '--namespaces', '/x']) == (['/x'], True, False)
    assert core.parse_args(['--lifecycle']) == (None, False, True)
    assert core.parse_args([]) == (None, False, False)


def test_a_second_twin_of_the_same_name_exits_2_unless_allowed() -> None:
    first = start_twin('/trt4')
    probe = Probe('/trt4')
    second = None
    try:
        probe.wait_ready()
        probe.spin_for(4.5)     # past the first one's own window (else it is the one to go)
        cmd = [sys.executable, '-m', 'synchro_ros.ros.twin_main', '--ros-args',
               '-r', '__ns:=/trt4']
        t0 = time.monotonic()
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=30)
        took = time.monotonic() - t0
        assert proc.returncode == 2, proc.stderr
        lines = [ln for ln in proc.stderr.splitlines() if ln.startswith('synchro_twin:')]
        assert len(lines) == 1 and 'Traceback' not in proc.stderr, proc.stderr
        assert '/trt4/synchro_twin is already on the graph' in lines[0], lines
        print(f'second twin refused in {took:.2f} s (start-up included)')
        # The first twin never noticed: it still steps and answers.
        n = len(probe.joints)
        assert probe.spin_until(lambda: len(probe.joints) > n + 50, 5.0)
        assert first.poll() is None
        # With --allow-duplicate the second one runs.
        second = subprocess.Popen(cmd[:3] + ['--allow-duplicate'] + cmd[3:],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                  text=True, start_new_session=True,
                                  env=dict(os.environ, PYTHONUNBUFFERED='1'))
        assert probe.spin_until(lambda: probe.node.count_publishers('/trt4/joint_states') >= 2,
                                30.0)
        probe.spin_for(2.0)
        assert second.poll() is None, second.stderr.read()
    finally:
        probe.close()
        if second is not None:
            stop_twin(second)
        print(stop_twin(first))
