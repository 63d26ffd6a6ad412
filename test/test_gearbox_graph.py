"""
synchro_gearbox across a real process boundary: the gearbox in a subprocess, the test a node.

Five upshifts commanded through ``gear_request``, bad requests refused and counted, and
a recorded session replayed and re-simulated exactly.
"""

import os
import signal
import subprocess
import sys
import time
from typing import Callable, Dict, List

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger
from synchro_ros.io import session_reader
from synchro_ros.io.gearbox_resimulate import resimulate_gearbox
from synchro_ros.model.gearbox_report import GEARBOX_REPORT_KEYS

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
DISCOVERY_S = 15.0
SHIFT_S = 10.0   # wall time allowed per shift (a shift takes 0.3-0.4 s; the machine is shared)


def start_gearbox(namespace: str, *params: str) -> subprocess.Popen:
    """Start synchro_gearbox in its own process group with ``-p`` parameters."""
    cmd = [sys.executable, '-m', 'synchro_ros.ros.gearbox_main', '--ros-args',
           '-r', f'__ns:={namespace}']
    for p in params:
        cmd += ['-p', p]
    return subprocess.Popen(cmd, env=dict(os.environ, PYTHONUNBUFFERED='1'),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)


def stop(proc: subprocess.Popen) -> str:
    """Stop the process (SIGINT, then SIGKILL); return its output."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.stdout.read() if proc.stdout else ''


class Driver:
    """A test node in a private context: requests gears, records what the gearbox says."""

    def __init__(self, namespace: str) -> None:
        self.ns = namespace
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('driver', namespace='/driver', context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.gears: List[str] = []
        self.reports: List[DiagnosticStatus] = []
        self.joints: List[JointState] = []
        self.diagnostics: List[DiagnosticStatus] = []
        n = self.node
        n.create_subscription(String, f'{namespace}/gear', lambda m: self.gears.append(m.data),
                              LATCHED)
        n.create_subscription(DiagnosticStatus, f'{namespace}/shift_report', self.reports.append,
                              LATCHED)
        n.create_subscription(JointState, f'{namespace}/joint_states', self.joints.append, 10)
        n.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)
        self.request = n.create_publisher(String, f'{namespace}/gear_request', 10)
        self.lever = n.create_publisher(Vector3, f'{namespace}/lever_force', 10)
        self.clutch = n.create_publisher(Float64, f'{namespace}/clutch', 10)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        self.diagnostics += [s for s in msg.status if s.hardware_id ==
                             f'{self.ns}/synchro_gearbox' and s.name.endswith(': model')]

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return predicate()

    def wait_ready(self) -> None:
        assert self.spin_until(lambda: self.gears and self.joints and
                               self.node.count_subscribers(f'{self.ns}/gear_request') > 0,
                               DISCOVERY_S), f'gearbox at {self.ns} not found'

    def shift(self, gear: str) -> DiagnosticStatus:
        """Request ``gear``; return the shift report once the gear is engaged."""
        count = len(self.reports)
        self.request.publish(String(data=gear))
        assert self.spin_until(lambda: len(self.reports) > count and
                               self.gears[-1] == gear, SHIFT_S), \
            f'no shift to {gear}: gears {self.gears[-5:]}'
        return self.reports[count]

    def diag(self, fresh_after: float = 0.0) -> Dict[str, str]:
        count = len(self.diagnostics)
        assert self.spin_until(lambda: len(self.diagnostics) > count, 5.0)
        return {kv.key: kv.value for kv in self.diagnostics[-1].values}

    def call(self, name: str) -> Trigger.Response:
        client = self.node.create_client(Trigger, f'{self.ns}/synchro_gearbox/{name}')
        assert client.wait_for_service(timeout_sec=DISCOVERY_S)
        future = client.call_async(Trigger.Request())
        self.executor.spin_until_future_complete(future, timeout_sec=DISCOVERY_S)
        assert future.done()
        return future.result()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture(scope='module')
def live(tmp_path_factory):
    """One gearbox process in gear 1, recording, and a driver node beside it."""
    directory = tmp_path_factory.mktemp('gearbox_sessions')
    proc = start_gearbox('/gbx', 'initial.gear:=1', 'recording.enabled:=true',
                         f'recording.directory:={directory}')
    driver = Driver('/gbx')
    try:
        driver.wait_ready()
        yield proc, driver, directory
    finally:
        driver.close()
        stop(proc)


def _values(report: DiagnosticStatus) -> Dict[str, str]:
    return {kv.key: kv.value for kv in report.values}


def test_five_upshifts_through_gear_request(live):
    """1 -> 2 -> ... -> 6 from another process: each engaged, reported with every key."""
    _, driver, _ = live
    assert driver.gears[-1] == '1'
    for gear in range(2, 7):
        report = _values(driver.shift(str(gear)))
        assert set(GEARBOX_REPORT_KEYS) <= set(report), set(GEARBOX_REPORT_KEYS) - set(report)
        assert (report['from_gear'], report['to_gear']) == (str(gear - 1), str(gear))
        assert report['outcome'] == 'engaged' and report['completed'] == 'true'
        assert report['synchronizer'] == f'{2 * ((gear - 1) // 2) + 1}/' \
                                         f'{2 * ((gear - 1) // 2) + 2}'
        assert 0.0 < float(report['total_shift_time_s']) < 1.0
        assert float(report['sync_time_s']) >= 0.0, report
    assert 'shifting' in driver.gears
    names = list(driver.joints[-1].name)
    for joint in ('engine', 'input_shaft', 'idler_1', 'idler_6', 'ring_1', 'ring_6',
                  'sleeve_1_2', 'sleeve_5_6', 'selector', 'output_shaft', 'driveline'):
        assert joint in names
    # In gear, once the clutch has closed, the idler turns with the output shaft.
    driver.spin_until(lambda: False, 1.0)
    velocity = dict(zip(names, driver.joints[-1].velocity))
    assert velocity['idler_6'] == pytest.approx(velocity['output_shaft'], rel=1e-2)


def test_bad_requests_refused_and_counted(live):
    """Unknown gear, NaN, out-of-range forces, a request while shifting: refused, counted."""
    _, driver, _ = live
    before = driver.diag()
    driver.request.publish(String(data='7'))
    driver.request.publish(String(data='R'))
    driver.lever.publish(Vector3(x=float('nan'), y=0.0, z=0.0))
    driver.lever.publish(Vector3(x=5000.0, y=0.0, z=0.0))
    driver.clutch.publish(Float64(data=1.5))
    driver.request.publish(String(data='N'))
    driver.request.publish(String(data='3'))     # while the shift to N is under way
    assert driver.spin_until(lambda: driver.gears[-1] == 'N', SHIFT_S), driver.gears[-5:]
    driver.request.publish(String(data='N'))     # already there
    end = time.monotonic() + 10.0
    while time.monotonic() < end:
        after = driver.diag()
        if int(after['requests_rejected']) - int(before['requests_rejected']) >= 7:
            break
    delta = {k: int(after[k]) - int(before[k]) for k in after if k.startswith('rejected.')}
    assert delta == {'rejected.unknown_gear': 2, 'rejected.while_shifting': 1,
                     'rejected.already_in_gear': 1, 'rejected.model_failed': 0,
                     'rejected.non_finite': 1, 'rejected.out_of_range': 2}, delta
    assert after['last_rejection'].startswith('gear_request N refused: already in N')
    assert after['gear'] == 'N'
    report = _values(driver.reports[-1])
    assert report['outcome'] == 'neutral' and report['from_gear'] == '6'


def test_driver_hand_and_clutch_pedal_shift_without_a_request(live):
    """From N: pedal down, knob pushed forward on lever_force: 3rd engages (neutral plane)."""
    _, driver, _ = live
    assert driver.gears[-1] == 'N'
    count = len(driver.reports)
    driver.clutch.publish(Float64(data=0.0))
    end = time.monotonic() + SHIFT_S
    while time.monotonic() < end and driver.gears[-1] != '3':
        driver.lever.publish(Vector3(x=80.0, y=0.0, z=0.0))
        driver.spin_until(lambda: False, 0.01)
    driver.lever.publish(Vector3(x=0.0, y=0.0, z=0.0))
    driver.clutch.publish(Float64(data=1.0))
    assert driver.spin_until(lambda: len(driver.reports) > count, SHIFT_S), driver.gears[-4:]
    report = _values(driver.reports[count])
    assert (report['from_gear'], report['to_gear'], report['outcome']) == ('', '3', 'engaged')
    assert driver.gears[-1] == '3'


def test_bad_parameters_end_the_start_with_one_line():
    """A parameter out of range or an unknown preset: exit 2, one line, no traceback."""
    for param, needle in (('publish_rate_hz:=5000', 'publish_rate_hz = 5000.0 is out of range'),
                          ('gearbox.preset:=nope', "gearbox preset 'nope'"),
                          ('initial.gear:=9', 'initial.gear')):
        proc = start_gearbox('/gbx_bad', param)
        out = proc.communicate(timeout=60)[0]
        assert proc.returncode == 2 and needle in out and 'Traceback' not in out, out
        assert len(out.strip().splitlines()) == 1, out


def test_recorded_session_replays_and_resimulates_exactly(live):
    """The session of the tests above: every joint state and report re-simulated exactly."""
    proc, driver, directory = live
    driver.shift('1')
    reply = driver.call('reset')                 # a second segment: back in gear 1
    assert reply.success and 'in 1' in reply.message, reply.message
    driver.spin_until(lambda: False, 0.3)
    driver.shift('2')
    reply = driver.call('stop_recording')
    assert reply.success, reply.message
    path = next(directory.glob('*.mcap'))
    meta = session_reader.read_summary(path).metadata['synchro_ros']
    assert meta['mode'] == 'gearbox' and meta['node'] == '/gbx/synchro_gearbox'
    result = resimulate_gearbox(path)
    assert result.reports_compared == 9 and not result.report_mismatches
    assert result.steps > 1000 and result.segments == 2
    worst = max(s.max_abs for s in result.signals.values())
    assert worst == 0.0, [(s.name, s.max_abs) for s in result.signals.values() if s.max_abs]
    out = subprocess.run([sys.executable, '-m', 'synchro_ros.ros.replay_node', str(path),
                          '--resimulate', '--rtol', '0', '--atol', '0'],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    assert 'PASS' in out.stdout and 'ring_3.velocity' in out.stdout
    info = subprocess.run([sys.executable, '-m', 'synchro_ros.cli.info', str(path)],
                          capture_output=True, text=True, timeout=60)
    assert info.returncode == 0 and '/gbx/gear' in info.stdout, info.stdout + info.stderr
    assert info.stdout.count('outcome') == 9
    png = directory / 'sequence.png'
    plot = subprocess.run([sys.executable, '-m', 'synchro_ros.cli.plot', str(path), '--out',
                           str(png)], capture_output=True, text=True, timeout=120)
    assert plot.returncode == 0 and png.stat().st_size > 10_000, plot.stderr
    # Replayed onto the graph (the live gearbox stopped): the shifts and gears come again.
    stop(proc)
    recorded = list(session_reader.iter_messages(path, topics=['/gbx/shift_report']))
    driver.reports.clear()
    driver.gears.clear()
    play = subprocess.Popen([sys.executable, '-m', 'synchro_ros.ros.replay_node', str(path),
                             '--rate', '4', '--topics', '/gbx/gear', '/gbx/shift_report',
                             '--wait-for-subscribers', '10'],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    try:
        assert driver.spin_until(lambda: len(driver.reports) >= len(recorded), 60.0), \
            f'{len(driver.reports)} of {len(recorded)} reports replayed'
    finally:
        output = stop(play)
    assert [_values(r)['to_gear'] for r in driver.reports] == \
        ['2', '3', '4', '5', '6', '', '3', '1', '2'], output
    assert driver.gears[0] == '1' and '6' in driver.gears
