"""
Shadow mode across processes: a plant twin with hidden parameters, a shadow twin beside it.

The plant (``/tsh_plant``, 1 kHz, sensors on: noise, encoders, latency; its cone friction,
input inertia and drag unknown to the shadow)
is commanded by this test; the shadow (``/tsh_shadow``) only listens to the plant's
``joint_states``. After 5 shifts the shadow's friction estimate must be within 5 % of
the plant's; a 20 % friction drop in the plant (set at a reset) must raise the WARN
within 2 shifts. The shadow keeps its health ledger in a state file.
"""

import json
import math
import pathlib
import subprocess
import sys
import time
from typing import Callable, Dict, List

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from plant_helpers import HIDDEN, SENSORS
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger
from test_twin_graph import spin_until, start_twin, stop_twin

PLANT, SHADOW = '/tsh_plant', '/tsh_shadow'
PLANT_MU = HIDDEN['model.cone.friction_coefficient']   # the shadow's preset has 0.10
DROPPED_MU = PLANT_MU * 0.8
MIN_MU = 0.095
DISCOVERY_S = 20.0
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
PLANT_PARAMS = ('publish_rate_hz:=1000.0', 'mesh_angle_rad:=0.05', 'command_timeout_s:=0.0',
                *(f'{k}:={v}' for k, v in {**HIDDEN, **SENSORS}.items()))


def shadow_params(state_file: pathlib.Path) -> tuple:
    """Return the shadow twin's parameters (measurement of the plant, ledger file)."""
    return ('shadow.enabled:=true', f'shadow.joint_states_topic:={PLANT}/joint_states',
            f'shadow.min_friction_coefficient:={MIN_MU}', 'mesh_angle_rad:=0.05',
            f'health.state_file:={state_file}')


def values(status: DiagnosticStatus) -> Dict[str, str]:
    """Return a status's KeyValues as a dict."""
    return {kv.key: kv.value for kv in status.values}


class Bench:
    """The test's node: commands the plant, records the shadow's reports and statuses."""

    def __init__(self) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('shadow_bench', namespace='/probe', context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.plant_reports: List[DiagnosticStatus] = []
        self.shadow_reports: List[DiagnosticStatus] = []
        self.predicted = 0
        self.statuses: Dict[str, DiagnosticStatus] = {}
        self.force = self.node.create_publisher(Float64, f'{PLANT}/shift_force', 10)
        self.node.create_subscription(DiagnosticStatus, f'{PLANT}/shift_report',
                                      self.plant_reports.append, LATCHED)
        self.node.create_subscription(DiagnosticStatus, f'{SHADOW}/shadow/report',
                                      self.shadow_reports.append, LATCHED)
        self.node.create_subscription(JointState, f'{SHADOW}/shadow/joint_states',
                                      self._count, 100)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._diag, 50)

    def _count(self, msg: JointState) -> None:
        self.predicted += 1

    def _diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.hardware_id == f'{SHADOW}/synchro_twin':
                self.statuses[status.name] = status

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        return spin_until(self.executor, predicate, timeout)

    def call(self, srv_type, name: str, request):
        client = self.node.create_client(srv_type, f'{PLANT}/synchro_twin/{name}')
        assert client.wait_for_service(timeout_sec=DISCOVERY_S)
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=DISCOVERY_S)
        assert future.done()
        return future.result()

    def set_plant_mu(self, mu: float) -> None:
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=mu)
        result = self.call(SetParameters, 'set_parameters', SetParameters.Request(
            parameters=[ParameterMsg(name='model.cone.friction_coefficient', value=value)]))
        assert result.results[0].successful, result.results[0].reason

    def shift(self) -> DiagnosticStatus:
        """Command one shift of the plant, wait for the shadow's report, reset the plant."""
        plant, shadow = len(self.plant_reports), len(self.shadow_reports)
        end = time.monotonic() + 10.0
        while len(self.plant_reports) == plant and time.monotonic() < end:
            self.force.publish(Float64(data=70.0))
            self.spin_until(lambda: False, 0.01)
        assert len(self.plant_reports) > plant, 'the plant did not shift'
        assert self.spin_until(lambda: len(self.shadow_reports) > shadow, 10.0), \
            'no shadow report'
        self.force.publish(Float64(data=0.0))
        assert self.call(Trigger, 'reset', Trigger.Request()).success
        self.spin_until(lambda: False, 0.3)     # neutral again before the next shift
        return self.shadow_reports[-1]

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture(scope='module')
def rig(tmp_path_factory):
    state_file = tmp_path_factory.mktemp('shadow') / 'ring.json'
    plant = start_twin(PLANT, *PLANT_PARAMS)
    shadow = start_twin(SHADOW, *shadow_params(state_file))
    bench = Bench()
    try:
        assert bench.spin_until(
            lambda: bench.node.count_subscribers(f'{PLANT}/shift_force') > 0
            and bench.node.count_subscribers(f'{PLANT}/joint_states') > 0
            and 'synchro_twin: shadow' in bench.statuses, DISCOVERY_S), 'twins not found'
        assert bench.call(Trigger, 'reset', Trigger.Request()).success   # configured speeds
        bench.spin_until(lambda: False, 0.3)
        yield bench, state_file, shadow
    finally:
        bench.close()
        print(stop_twin(plant)[-3000:])
        print(stop_twin(shadow)[-6000:])


def test_friction_estimate_within_5_percent_after_5_shifts(rig) -> None:
    bench, state_file, shadow = rig
    reports = [values(bench.shift()) for _ in range(5)]
    estimates = [float(r['cone_friction_coefficient_estimate']) for r in reports]
    print('estimates', estimates, 'sync residuals',
          [r['sync_time_residual_rel'] for r in reports])
    assert abs(estimates[-1] / PLANT_MU - 1.0) < 0.05, estimates
    assert abs(float(reports[-1]['friction_estimate_mean']) / PLANT_MU - 1.0) < 0.05
    assert all(r['in_band'] == 'true' for r in reports), [r['problems'] for r in reports]
    assert bench.shadow_reports[-1].level == DiagnosticStatus.OK
    assert bench.predicted > 100          # predictions published beside the measurement
    assert bench.spin_until(lambda: values(bench.statuses['synchro_twin: shadow'])
                            ['shifts_followed'] == '5', 3.0)
    ledger = json.loads(state_file.read_text())
    assert ledger['shifts'] == 5 and ledger['engaged'] == 5
    assert ledger['cumulative_friction_work_j'] > 0.0


def test_friction_drop_warns_within_2_shifts(rig) -> None:
    bench, _, shadow = rig
    bench.set_plant_mu(DROPPED_MU)
    assert bench.call(Trigger, 'reset', Trigger.Request()).success   # applies now
    levels = []
    for _ in range(2):
        levels.append(bench.shift().level)
        if levels[-1] == DiagnosticStatus.WARN:
            break
    print([values(r) for r in bench.shadow_reports[-2:]])
    assert levels[-1] == DiagnosticStatus.WARN, levels
    report = values(bench.shadow_reports[-1])
    assert 'below' in report['problems'] or 'sync time' in report['problems']
    assert abs(float(report['cone_friction_coefficient_estimate']) / DROPPED_MU - 1) < 0.05
    assert bench.spin_until(lambda: bench.statuses['synchro_twin: shadow'].level ==
                            DiagnosticStatus.WARN, 3.0)
    assert shadow.poll() is None


def test_bad_measurements_are_counted_and_refused(rig) -> None:
    bench, _, shadow = rig
    pub = bench.node.create_publisher(JointState, f'{PLANT}/joint_states', 10)
    assert bench.spin_until(lambda: pub.get_subscription_count() > 0, DISCOVERY_S)
    names = ['clutch_gear', 'synchro_ring', 'sleeve', 'output_shaft', 'driveline']
    bad = [JointState(name=names, position=[0.0] * 5, velocity=[math.nan] * 5,
                      effort=[0.0] * 5),                                   # non-finite
           JointState(name=names, position=[0.0] * 3, velocity=[0.0] * 5),  # wrong count
           JointState(name=['a', 'b'], position=[0.0] * 2, velocity=[0.0] * 2,
                      effort=[0.0] * 2),                                   # joints missing
           JointState(name=names, position=[0.0] * 5, velocity=[0.0] * 5,
                      effort=[0.0] * 5)]                                   # stamp 0: backwards
    for _ in range(3):
        for msg in bad:
            pub.publish(msg)
        bench.spin_until(lambda: False, 0.05)

    def counts() -> Dict[str, int]:
        status = values(bench.statuses['synchro_twin: shadow'])
        return {k: int(v) for k, v in status.items() if k.startswith('refused_')}
    assert bench.spin_until(lambda: counts()['refused_non_finite'] >= 1
                            and counts()['refused_joints'] >= 2
                            and counts()['refused_time_backwards'] >= 1, 5.0), counts()
    followed = len(bench.shadow_reports)
    bench.shift()                       # still following
    assert len(bench.shadow_reports) == followed + 1 and shadow.poll() is None


@pytest.mark.parametrize('param', ['shadow.joint_states_topic:=bad name!',
                                   "shadow.joint_map:=['ring=y']",
                                   'shadow.force_topic:=a b'])
def test_bad_shadow_parameters_exit_2_with_one_line(param: str) -> None:
    run = subprocess.run([sys.executable, '-m', 'synchro_ros.ros.twin_main', '--ros-args',
                          '-r', '__ns:=/tsh_bad', '-p', 'shadow.enabled:=true', '-p', param],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2, run.stderr
    assert len(run.stderr.strip().splitlines()) == 1 and 'Traceback' not in run.stderr
    assert 'shadow' in run.stderr
