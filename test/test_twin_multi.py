"""
Several namespaced twins in one process: ``synchro_twin --namespaces /a,/b,/c``.

One subprocess runs three twins on one executor; the test node, in its own context,
checks that each publishes ``joint_states`` and completes a shift commanded in its own
namespace while the others stay in neutral.
"""

import os
import signal
import subprocess
import sys
import time
from typing import Callable, Dict, List

from diagnostic_msgs.msg import DiagnosticStatus
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from test_twin_graph import spin_until, stop_twin

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
NAMESPACES = ('/tm1', '/tm2', '/tm3')
DISCOVERY_S = 20.0


class MultiProbe:
    """One test node watching every namespace."""

    def __init__(self, namespaces: tuple) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('multi_probe', namespace='/probe', context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.joints: Dict[str, List[JointState]] = {ns: [] for ns in namespaces}
        self.phases: Dict[str, List[str]] = {ns: [] for ns in namespaces}
        self.reports: Dict[str, List[DiagnosticStatus]] = {ns: [] for ns in namespaces}
        self.force = {}
        for ns in namespaces:
            self.node.create_subscription(JointState, f'{ns}/joint_states',
                                          self.joints[ns].append, 50)
            self.node.create_subscription(String, f'{ns}/phase',
                                          lambda m, ns=ns: self.phases[ns].append(m.data),
                                          LATCHED)
            self.node.create_subscription(DiagnosticStatus, f'{ns}/shift_report',
                                          self.reports[ns].append, LATCHED)
            self.force[ns] = self.node.create_publisher(Float64, f'{ns}/shift_force', 10)

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        return spin_until(self.executor, predicate, timeout)

    def ready(self, ns: str) -> bool:
        return bool(len(self.joints[ns]) >= 3 and self.phases[ns] and
                    self.node.count_subscribers(f'{ns}/shift_force') > 0)

    def push(self, ns: str, force: float, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end and not self.reports[ns]:
            self.force[ns].publish(Float64(data=force))
            self.spin_until(lambda: False, 0.01)
        self.force[ns].publish(Float64(data=0.0))

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture(scope='module')
def twins():
    cmd = [sys.executable, '-m', 'synchro_ros.ros.twin_main', '--namespaces',
           ','.join(NAMESPACES), '--ros-args', '-p', 'publish_rate_hz:=100',
           '-p', 'real_time_factor:=2.0']
    proc = subprocess.Popen(cmd, env=dict(os.environ, PYTHONUNBUFFERED='1'),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    probe = MultiProbe(NAMESPACES)
    try:
        yield proc, probe
    finally:
        probe.close()
        print(stop_twin(proc))


def test_each_twin_publishes_and_shifts_in_its_own_namespace(twins) -> None:
    proc, probe = twins
    assert probe.spin_until(lambda: all(probe.ready(ns) for ns in NAMESPACES),
                            DISCOVERY_S), {ns: probe.ready(ns) for ns in NAMESPACES}
    for ns in NAMESPACES:
        stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in probe.joints[ns]]
        assert list(probe.joints[ns][-1].name)[2] == 'sleeve'
        assert stamps[-1] > stamps[0]
    for k, ns in enumerate(NAMESPACES):
        probe.push(ns, 70.0, 15.0)
        assert probe.reports[ns], f'no shift report in {ns}; phases {probe.phases[ns]}'
        report = probe.reports[ns][-1]
        values = {kv.key: kv.value for kv in report.values}
        assert report.name == f'{ns}/synchro_twin/shift'
        assert values['completed'] == 'true'
        # phase and shift_report are separate topics: either may arrive first
        assert probe.spin_until(lambda: probe.phases[ns][-1] == 'engaged', 5.0), \
            probe.phases[ns][-3:]
        for other in NAMESPACES[k + 1:]:   # not commanded yet: still in neutral
            assert not probe.reports[other] and probe.phases[other] == ['neutral']
    assert proc.poll() is None
    os.killpg(proc.pid, signal.SIGINT)
    assert proc.wait(timeout=10) == 0


@pytest.mark.parametrize('value', ['', '/a,/a', 'x,,/'])
def test_bad_namespaces_exit_2(value: str) -> None:
    proc = subprocess.run([sys.executable, '-m', 'synchro_ros.ros.twin_main', '--namespaces',
                           value], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert '--namespaces' in proc.stderr and 'Traceback' not in proc.stderr
