"""
synchro_twin across a real process boundary: the twin in a subprocess, the test a node.

Each test module uses its own namespaces; the domain comes from the environment
(`make test` sets ROS_DOMAIN_ID per run, subprocesses inherit it).
"""

import math
import os
import pathlib
import signal
import subprocess
import sys
import time
from typing import Callable, Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import SetBool, Trigger

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
BEST_EFFORT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
DEFAULT_SHIFT = ['neutral', 'first_free_fly', 'presync', 'synchronization', 'ring_unblocking',
                 'second_free_fly', 'second_bump_start', 'gear_turning', 'last_free_fly',
                 'engaged']
CONTRACT_REPORT_KEYS = (
    'completed', 'clash', 'mesh_situation', 'shift_time_s', 'sync_time_s',
    'delta_omega_at_sync_start_rad_s', 'peak_sleeve_force_n', 'peak_knob_force_n',
    'second_bump_peak_n', 'second_bump_ratio', 'sleeve_impulse_ns', 'cone_friction_work_j',
    'specific_friction_work_j_mm2', 'peak_friction_power_w', 'mean_friction_power_w',
    'ring_temperature_rise_k', 'blocking_margin', 'energy_balance_error')
DISCOVERY_S = 15.0


def start_twin(namespace: str, *params: str) -> subprocess.Popen:
    """Start synchro_twin in its own process group with ``-p`` parameters."""
    cmd = [sys.executable, '-m', 'synchro_ros.ros.twin_main', '--ros-args',
           '-r', f'__ns:={namespace}']
    for p in params:
        cmd += ['-p', p]
    return subprocess.Popen(cmd, env=dict(os.environ, PYTHONUNBUFFERED='1'),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)


def stop_twin(proc: subprocess.Popen) -> str:
    """Stop a twin (SIGINT, then SIGKILL) and return its output."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.stdout.read() if proc.stdout else ''


def spin_until(executor, predicate: Callable[[], bool], timeout: float) -> bool:
    """Spin ``executor`` until ``predicate()`` holds or ``timeout`` seconds pass."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        executor.spin_once(timeout_sec=0.02)
    return predicate()


class Probe:
    """A test node in a private context: records what one twin publishes."""

    def __init__(self, namespace: str, use_sim_time: bool = False) -> None:
        self.ns = namespace
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        overrides = [Parameter('use_sim_time', value=True)] if use_sim_time else []
        self.node = rclpy.create_node('probe', namespace='/probe', context=self.ctx,
                                      parameter_overrides=overrides)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.joints: List[tuple] = []      # (wall s, stamp s, msg)
        self.phases: List[str] = []
        self.reports: List[DiagnosticStatus] = []
        self.diagnostics: List[DiagnosticStatus] = []
        n = self.node
        n.create_subscription(JointState, f'{namespace}/joint_states', self._on_joints, 100)
        n.create_subscription(String, f'{namespace}/phase',
                              lambda m: self.phases.append(m.data), LATCHED)
        n.create_subscription(DiagnosticStatus, f'{namespace}/shift_report',
                              self.reports.append, LATCHED)
        n.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)
        self.force = n.create_publisher(Float64, f'{namespace}/shift_force', 10)
        self.force_be = n.create_publisher(Float64, f'{namespace}/shift_force', BEST_EFFORT)

    def _on_joints(self, msg: JointState) -> None:
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self.joints.append((time.monotonic(), stamp, msg))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if (status.hardware_id, status.name) == (f'{self.ns}/synchro_twin',
                                                     'synchro_twin: model'):
                self.diagnostics.append(status)

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        return spin_until(self.executor, predicate, timeout)

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def wait_ready(self) -> None:
        assert self.spin_until(lambda: self.phases and self.joints and
                               self.node.count_subscribers(f'{self.ns}/shift_force') > 0,
                               DISCOVERY_S), f'twin at {self.ns} not found'

    def diag(self) -> Dict[str, str]:
        return {kv.key: kv.value for kv in self.diagnostics[-1].values}

    def call(self, srv_type, name: str, request):
        client = self.node.create_client(srv_type, f'{self.ns}/synchro_twin/{name}')
        assert client.wait_for_service(timeout_sec=DISCOVERY_S)
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=DISCOVERY_S)
        assert future.done()
        return future.result()

    def push(self, force: float, seconds: float, until: Optional[Callable] = None,
             rate_hz: float = 100.0, best_effort: bool = False) -> None:
        pub = self.force_be if best_effort else self.force
        end = time.monotonic() + seconds
        while time.monotonic() < end and not (until and until()):
            pub.publish(Float64(data=force))
            self.spin_for(1.0 / rate_hz)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture(scope='module')
def sessions(tmp_path_factory):
    return tmp_path_factory.mktemp('sessions')


@pytest.fixture(scope='module')
def twin(sessions):
    proc = start_twin('/tg1', 'publish_rate_hz:=250', 'command_timeout_s:=0.3',
                      f'recording.directory:={sessions}')
    probe = Probe('/tg1')
    try:
        probe.wait_ready()
        yield probe
    finally:
        probe.close()
        out = stop_twin(proc)
        print(out)


def test_publish_rate_follows_publish_rate_hz(twin: Probe) -> None:
    twin.spin_for(0.5)
    start = len(twin.joints)
    twin.spin_for(4.0)
    window = twin.joints[start:]
    wall = window[-1][0] - window[0][0]
    sim = window[-1][1] - window[0][1]
    rate = (len(window) - 1) / wall
    assert rate == pytest.approx(250.0, rel=0.05)
    assert sim / wall == pytest.approx(1.0, rel=0.05)
    msg = window[-1][2]
    assert list(msg.name) == ['clutch_gear', 'synchro_ring', 'sleeve', 'output_shaft',
                              'driveline']
    assert len(msg.position) == len(msg.velocity) == len(msg.effort) == 5
    stamps = [s for _, s, _ in window]
    assert all(b - a == pytest.approx(0.004, abs=1e-6) for a, b in zip(stamps, stamps[1:]))
    # Stamps are ROS time (the wall clock here), not the simulated time from 0: what
    # tf, message_filters and Foxglove compare with now().
    assert abs(stamps[-1] - time.time()) < 2.0


def test_default_shift_phases_and_report(twin: Probe) -> None:
    assert twin.call(Trigger, 'reset', Trigger.Request()).success
    twin.phases.clear()
    twin.reports.clear()
    twin.push(70.0, 10.0, until=lambda: twin.reports, best_effort=True)
    assert twin.reports, f'no shift report; phases {twin.phases}'
    seq = list(twin.phases)
    while seq and seq[0] == 'neutral':   # the latched phase after the reset
        seq.pop(0)
    # The gear meets the dogs slipping: at some mesh angles the gap drifts under the
    # sleeve tooth and it enters without touching a chamfer (no gear_turning).
    no_touch = [p for p in DEFAULT_SHIFT if p != 'gear_turning']
    assert ['neutral'] + seq in (DEFAULT_SHIFT, no_touch), twin.phases
    report = twin.reports[-1]
    values = {kv.key: kv.value for kv in report.values}
    assert report.level == DiagnosticStatus.OK
    assert report.name == '/tg1/synchro_twin/shift'
    assert set(CONTRACT_REPORT_KEYS) <= set(values)
    assert 'phase_start_s.synchronization' in values
    assert values['completed'] == 'true' and values['clash'] == 'false'
    assert 0.0 < float(values['shift_time_s']) < 1.0
    # Report times relative to the shift start; the start placed on the stamps' timeline
    # (ROS time: seconds before the report arrived).
    assert float(values['phase_start_s.first_free_fly']) == 0.0
    assert float(values['shift_start_s']) > 0.0
    assert 0 < time.time_ns() - int(values['shift_start_stamp_ns']) < 15 * 10 ** 9
    twin.push(0.0, 0.1)


def test_bad_commands_are_rejected_counted_and_publishing_goes_on(twin: Probe) -> None:
    assert twin.call(Trigger, 'reset', Trigger.Request()).success
    assert twin.spin_until(lambda: twin.diagnostics, DISCOVERY_S)
    before = int(twin.diag()['commands_rejected'])
    n_joints = len(twin.joints)
    for value in (math.nan, math.inf, -math.inf, 1e12):
        twin.force.publish(Float64(data=value))
        twin.spin_for(0.05)
    twin.spin_for(0.3)
    assert twin.spin_until(lambda: int(twin.diag()['commands_rejected']) >= before + 4, 5.0)
    assert len(twin.joints) > n_joints + 50
    assert twin.phases[-1] == 'neutral'
    assert twin.diag()['knob_force_n'] == '0.0'


def test_command_timeout_drops_the_command_to_zero(twin: Probe) -> None:
    assert twin.call(Trigger, 'reset', Trigger.Request()).success
    # The baseline from a status sent after an earlier test's command timed out (0.5 s).
    twin.spin_for(0.6)
    seen = len(twin.diagnostics)
    assert twin.spin_until(lambda: len(twin.diagnostics) > seen, 5.0)
    timeouts = int(twin.diag()['command_timeouts'])
    # 10 N is below the neutral holding force: held, visible in /diagnostics (1 Hz).
    twin.push(10.0, 5.0, until=lambda: twin.diag()['knob_force_n'] == '10.0')
    assert twin.diag()['knob_force_n'] == '10.0'
    assert twin.spin_until(lambda: twin.diag()['knob_force_n'] == '0.0', 5.0)
    assert int(twin.diag()['command_timeouts']) == timeouts + 1


def test_pause_freezes_and_reset_returns_to_neutral(twin: Probe) -> None:
    assert twin.call(SetBool, 'pause', SetBool.Request(data=True)).success
    twin.spin_for(0.3)
    count = len(twin.joints)
    twin.spin_for(0.6)
    assert len(twin.joints) == count
    assert twin.spin_until(lambda: twin.diag()['paused'] == 'true', 3.0)
    assert twin.call(SetBool, 'pause', SetBool.Request(data=False)).success
    assert twin.spin_until(lambda: len(twin.joints) > count + 20, 5.0)
    twin.push(70.0, 10.0, until=lambda: twin.phases[-1] == 'engaged')
    assert twin.phases[-1] == 'engaged'
    response = twin.call(Trigger, 'reset', Trigger.Request())
    assert response.success and 'neutral' in response.message
    assert twin.spin_until(lambda: twin.phases[-1] == 'neutral', 5.0)
    assert twin.spin_until(lambda: abs(twin.joints[-1][2].position[2]) < 1e-4, 5.0)


def test_recording_services_write_a_session_that_re_simulates(twin: Probe, sessions) -> None:
    from rosbags.highlevel import AnyReader
    from synchro_ros.io.resimulate import resimulate
    start = twin.call(Trigger, 'start_recording', Trigger.Request())
    assert start.success, start.message
    path = start.message
    assert path.startswith(str(sessions)) and path.endswith('.mcap')
    assert twin.call(Trigger, 'reset', Trigger.Request()).success
    twin.reports.clear()
    twin.push(70.0, 10.0, until=lambda: twin.reports)
    assert twin.spin_until(lambda: twin.diagnostics and
                           twin.diag()['recording'] == 'recording', 3.0)
    twin.spin_for(0.5)           # at least 125 more steps at 250 Hz after the shift
    stop = twin.call(Trigger, 'stop_recording', Trigger.Request())
    assert stop.success and stop.message == path
    with AnyReader([pathlib.Path(path)]) as reader:
        topics = {c.topic for c in reader.connections}
        assert {'/tg1/joint_states', '/tg1/phase', '/tg1/shift_report'} <= topics
    result = resimulate(pathlib.Path(path))
    assert result.steps > 100 and result.segments == 1
    # Every recorded joint_states sample is reproduced exactly. (The file also holds the
    # latched report of the earlier shift, received when recording began; resimulate()
    # pairs reports by order, so reports are not compared here.)
    assert len(result.signals) == 15
    assert [f for f in result.failures(rtol=0.0, atol=0.0) if not f.startswith('report')] \
        == []


def test_clock_mode_drives_use_sim_time_clients() -> None:
    proc = start_twin('/tg2', 'clock.publish:=true', 'real_time_factor:=2.0',
                      'publish_rate_hz:=200')
    probe = Probe('/tg2', use_sim_time=True)
    try:
        probe.wait_ready()
        clock = probe.node.get_clock()
        assert probe.spin_until(lambda: clock.now().nanoseconds > 0, DISCOVERY_S)
        probe.spin_for(0.5)
        w0, s0 = time.monotonic(), clock.now().nanoseconds * 1e-9
        probe.spin_for(3.0)
        w1, s1 = time.monotonic(), clock.now().nanoseconds * 1e-9
        # The client's ROS time is the twin's simulated time: the stamp of the latest
        # joint_states, to within a tick (10 ms simulated) and the probe's own lag.
        assert s1 == pytest.approx(probe.joints[-1][1], abs=0.05)
        # ... and it runs at the real-time factor, not at wall speed. (The twin drops
        # steps beyond 0.1 s simulated of catch-up, 50 ms of wall time at factor 2, so
        # a stall of the machine shows here: the precise factor is bench_twin's.)
        assert (s1 - s0) / (w1 - w0) == pytest.approx(2.0, rel=0.15)
        assert probe.node.count_publishers('/clock') >= 1
    finally:
        probe.close()
        stop_twin(proc)


def test_two_namespaced_twins() -> None:
    procs = [start_twin(ns, 'real_time_factor:=1.0', 'publish_rate_hz:=200')
             for ns in ('/tg3a', '/tg3b')]
    probes = [Probe(ns) for ns in ('/tg3a', '/tg3b')]
    try:
        for p in probes:
            p.wait_ready()
        a, b = probes
        a.push(70.0, 10.0, until=lambda: a.reports)
        b.spin_for(0.2)
        assert a.spin_until(lambda: a.phases[-1] == 'engaged', 5.0)   # phase may come later
        assert b.phases == ['neutral'] and not b.reports
        assert b.joints[-1][2].position[2] == pytest.approx(0.0, abs=1e-4)
        a.spin_until(lambda: len(a.diagnostics) and len(b.diagnostics), 5.0)
    finally:
        for p in probes:
            p.close()
        for proc in procs:
            stop_twin(proc)
