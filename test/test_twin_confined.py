"""
What a peer can change in a running twin, and what it cannot make it do.

The reproducers of issue #11 (topic names, recording faults, use_sim_time, the
recording root, the command limits, infinite mesh angles, tiny real-time factors,
friction tables through plain SetParameters), each in a private rclpy Context; the
cases that must end the process at start (exit 2, one line) run in a subprocess.
"""

import math
import os
import subprocess
import sys
import time

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger
from synchro_ros.errors import ConfigError
from synchro_ros.ros import twin_params as tp


def make_twin(ctx, **overrides):
    """Construct and start a twin in the private context ``ctx``."""
    from synchro_ros.ros.twin_node import TwinNode
    node = TwinNode(context=ctx, parameter_overrides=[Parameter(k, value=v)
                                                      for k, v in overrides.items()])
    node.start()
    return node


def refused(node, name, value) -> str:
    """Set one parameter through plain SetParameters; return the reason it was refused."""
    result = node.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful, f'{name} = {value!r} was accepted'
    assert result.reason
    return result.reason


def accepted(node, name, value) -> None:
    result = node.set_parameters([Parameter(name, value=value)])[0]
    assert result.successful, result.reason


def wait_for(condition, timeout_s=10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.01)
    return condition()


def stepping_on(node) -> bool:
    """Return True if simulated time still advances (the stepping thread is alive)."""
    before = node.state.sim_ns
    return wait_for(lambda: node.state.sim_ns > before, 5.0) and node.failure is None


# ------------------------------------------------------------ topic names (#11.1)
@pytest.mark.parametrize('topics', [['joint_states', 'bad name!'], ['1abc'], ['/a//b'],
                                    ['trailing/'], ['']])
def test_invalid_topic_names_are_refused_when_set(ctx, topics) -> None:
    node = make_twin(ctx)
    try:
        reason = refused(node, 'recording.topics', topics)
        assert 'recording.topics' in reason
        assert node.get_parameter('recording.topics').value == list(tp.DEFAULT_RECORDED_TOPICS)
    finally:
        node.destroy_node()


def test_invalid_topic_name_at_start_is_a_config_error(ctx) -> None:
    with pytest.raises(ConfigError, match=r"'bad name!' is not a valid topic name"):
        make_twin(ctx, **{'recording.topics': ['bad name!'], 'recording.enabled': True})


def _run_twin(*params: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    args = [a for p in params for a in ('-p', p)]
    return subprocess.run([sys.executable, '-m', 'synchro_ros.ros.twin_main', '--ros-args',
                           '-r', '__ns:=/confined', *args], env=env, capture_output=True,
                          text=True, timeout=60)


@pytest.mark.parametrize('params, fragment', [
    (("recording.topics:=['bad name!']", 'recording.enabled:=true'),
     "'bad name!' is not a valid topic name"),
    (('mesh_angle_rad:=inf',), 'mesh_angle_rad = inf'),
    (('real_time_factor:=1e-300',), 'real_time_factor = 1e-300 is below 0.01'),
    (('recording.root:=/tmp/synchro_root_test', 'recording.directory:=/etc'),
     "recording.directory = '/etc' is outside recording.root"),
])
def test_bad_start_values_exit_2_with_one_line(params, fragment) -> None:
    proc = _run_twin(*params)
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert fragment in lines[0] and lines[0].startswith('synchro_twin: ')
    assert 'Traceback' not in proc.stderr


# ------------------------------------------------------ recording faults (#11.1)
def call(ctx, node, service: str) -> Trigger.Response:
    import rclpy
    client_node = rclpy.create_node('confined_client', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    executor.add_node(client_node)
    try:
        client = client_node.create_client(Trigger, f'/synchro_twin/{service}')
        assert client.wait_for_service(timeout_sec=10.0)
        future = client.call_async(Trigger.Request())
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        return future.result()
    finally:
        executor.remove_node(node)
        executor.shutdown()
        client_node.destroy_node()


def test_any_error_starting_a_recording_is_reported_not_raised(ctx, tmp_path,
                                                               monkeypatch) -> None:
    from synchro_ros.ros import record_node

    def broken_start(self):
        raise RuntimeError('failed to resolve name (injected)')

    monkeypatch.setattr(record_node.SessionRecorder, 'start', broken_start)
    node = make_twin(ctx, **{'recording.directory': str(tmp_path)})
    try:
        response = call(ctx, node, 'start_recording')
        assert not response.success
        assert response.message == 'recording failed: failed to resolve name (injected)'
        assert node.recording.state == 'failed'
        status = node.control.diagnostics().status[1]
        assert status.name == 'synchro_twin: recording' and status.hardware_id == '/synchro_twin'
        assert status.level == status.ERROR and 'injected' in status.message
        assert stepping_on(node)
    finally:
        node.close()
        node.destroy_node()


def test_any_error_while_recording_fails_the_recording_not_the_twin(ctx, tmp_path) -> None:
    node = make_twin(ctx, **{'recording.directory': str(tmp_path), 'recording.enabled': True,
                             'publish_rate_hz': 1000.0})
    try:
        assert node.recording.state == 'recording'

        def broken(*args):
            raise KeyError('injected in write_own')

        with node.state.lock:
            node.recording._recorder.write_own = broken
        assert wait_for(lambda: node.recording.state == 'failed')
        assert 'injected in write_own' in node.control.diagnostics().status[1].message
        assert stepping_on(node)
        assert node.recording.stop().startswith('recording failed')
    finally:
        node.close()
        node.destroy_node()


def test_an_error_finishing_the_file_is_reported_and_close_goes_on(ctx, tmp_path) -> None:
    node = make_twin(ctx, **{'recording.directory': str(tmp_path), 'recording.enabled': True})
    try:
        def broken():
            raise ValueError('injected in stop')

        with node.state.lock:
            node.recording._recorder.stop = broken
        response = call(ctx, node, 'stop_recording')
        assert not response.success and 'injected in stop' in response.message
        assert node.recording.state == 'failed' and stepping_on(node)
        node.close()                                 # idempotent, never raises
    finally:
        node.destroy_node()


# ------------------------------------------------ run-time confinement (#11.4)
def test_use_sim_time_is_read_only_after_start(ctx) -> None:
    node = make_twin(ctx)
    try:
        assert 'read-only' in refused(node, 'use_sim_time', True)
        assert node.get_clock().ros_time_is_active is False
        assert node.state.use_sim_time is False
        accepted(node, 'use_sim_time', False)        # unchanged: no-op
    finally:
        node.destroy_node()


def test_recording_directory_is_confined_under_the_root(ctx, tmp_path) -> None:
    root = tmp_path / 'sessions'
    node = make_twin(ctx, **{'recording.directory': str(root)})
    try:
        assert 'read-only' in refused(node, 'recording.root', '/')
        for outside in ('/tmp', str(tmp_path), str(root / '..' / 'elsewhere'), '/'):
            reason = refused(node, 'recording.directory', outside)
            assert 'outside recording.root' in reason
        (tmp_path / 'escape').mkdir()
        (root).mkdir()
        (root / 'link').symlink_to(tmp_path / 'escape')
        assert 'outside' in refused(node, 'recording.directory', str(root / 'link'))
        accepted(node, 'recording.directory', str(root / 'peer' / 'run1'))
        with node.state.lock:                        # as ~/start_recording runs
            path = node.recording.start()
            assert path.startswith(str(root / 'peer' / 'run1')), path
            node.recording.stop()
        assert sorted(p.name for p in tmp_path.iterdir()) == ['escape', 'sessions']
    finally:
        node.close()
        node.destroy_node()


def test_a_directory_that_left_the_root_is_not_recorded_into(ctx, tmp_path) -> None:
    root = tmp_path / 'sessions'
    (root / 'sub').mkdir(parents=True)
    node = make_twin(ctx, **{'recording.directory': str(root / 'sub'),
                             'recording.root': str(root)})
    try:
        (root / 'sub').rmdir()
        (root / 'sub').symlink_to(tmp_path)           # swapped for a link after start
        with node.state.lock:
            message = node.recording.start()
        assert message.startswith('recording failed') and 'outside' in message
        assert not list(tmp_path.glob('*.mcap')) and stepping_on(node)
    finally:
        node.close()
        node.destroy_node()


def test_recording_topics_at_run_time_only_the_twins_own(ctx) -> None:
    node = make_twin(ctx, **{'recording.topics': ['joint_states', '/extra']})
    try:
        for foreign in (['/rosout'], ['joint_states', '/parameter_events'], ['/tf']):
            assert 'not allowed at run time' in refused(node, 'recording.topics', foreign)
        accepted(node, 'recording.topics', ['joint_states', '/diagnostics', 'phase',
                                            '/extra', '/shift_force'])
    finally:
        node.destroy_node()


@pytest.mark.parametrize('name, start, higher, lower', [
    ('command.max_knob_force_n', 1000.0, 1e5, 200.0),
    ('command.max_sleeve_velocity_m_s', 1.0, 2.0, 0.5),
])
def test_command_limits_are_only_lowered_at_run_time(ctx, name, start, higher, lower) -> None:
    node = make_twin(ctx)
    try:
        assert 'can only be lowered' in refused(node, name, higher)
        accepted(node, name, lower)
        assert lower in (node.state.commands.max_knob_force_n,
                         node.state.commands.max_sleeve_velocity_m_s)
        accepted(node, name, start)                  # back up to the start value
        assert 'can only be lowered' in refused(node, name, start * 1.001)
    finally:
        node.destroy_node()


def test_a_raised_force_limit_never_reaches_the_model(ctx) -> None:
    node = make_twin(ctx)
    try:
        refused(node, 'command.max_knob_force_n', 1e5)
        assert not node.state.commands.offer('force', 69_000.0, 0.0)
        assert node.state.commands.knob_force_n == 0.0
    finally:
        node.destroy_node()


# ------------------------------------------------------- validation gaps (#11.7)
@pytest.mark.parametrize('value', [math.inf, -math.inf])
def test_infinite_mesh_angle_is_refused(ctx, value) -> None:
    node = make_twin(ctx)
    try:
        assert 'mesh_angle_rad' in refused(node, 'mesh_angle_rad', value)
        accepted(node, 'mesh_angle_rad', math.nan)   # NaN stays: random
        accepted(node, 'mesh_angle_rad', 0.01)
    finally:
        node.destroy_node()
    with pytest.raises(ConfigError, match='mesh_angle_rad'):
        make_twin(ctx, mesh_angle_rad=value)


def test_tiny_real_time_factor_is_refused_and_the_minimum_steps(ctx) -> None:
    node = make_twin(ctx, publish_rate_hz=1000.0)
    try:
        for tiny in (1e-300, 5e-324, 0.009):
            assert 'below 0.01' in refused(node, 'real_time_factor', tiny)
        assert node.state.scheduler.real_time_factor == 1.0
        accepted(node, 'real_time_factor', 0.0)
        assert node.state.scheduler is None
        accepted(node, 'real_time_factor', tp.MIN_REAL_TIME_FACTOR)
        assert node.state.scheduler.real_time_factor == 0.01
        assert stepping_on(node)                     # 1 ms of simulation in 0.1 s
    finally:
        node.destroy_node()


SLIPS = [0.0, 10.0, 50.0]
MUS = [0.12, 0.1, 0.09]
SLIP_KEY, MU_KEY = tp.FRICTION_TABLE


def test_friction_table_through_plain_set_parameters(ctx) -> None:
    node = make_twin(ctx)
    try:
        # Two SetParameters calls, one list each (what `ros2 param set` does).
        accepted(node, SLIP_KEY, SLIPS)
        assert node.state.pending_reset
        accepted(node, MU_KEY, MUS)
        node.reset()
        assert node.state.sync.p.cone.friction_table_slip_rad_s == tuple(SLIPS)
        assert node.state.sync.p.cone.friction_table_mu == tuple(MUS)
        # Back to no table, the lists cleared one at a time, mu first.
        for key in (MU_KEY, SLIP_KEY):
            empty = Parameter(key, Parameter.Type.DOUBLE_ARRAY, [])
            assert node.set_parameters([empty])[0].successful
        node.reset()
        assert node.state.sync.p.cone.friction_table_mu == ()
        # Both lists in one call are checked together.
        results = node.set_parameters_atomically([Parameter(SLIP_KEY, value=SLIPS),
                                                  Parameter(MU_KEY, value=MUS[:2])])
        assert not results.successful and 'friction_table' in results.reason
    finally:
        node.destroy_node()


def test_friction_table_pair_left_inconsistent_is_refused_at_reset(ctx) -> None:
    node = make_twin(ctx)
    try:
        accepted(node, SLIP_KEY, SLIPS)
        # Other model changes still go through while the table waits for its mu list.
        accepted(node, 'model.cone.friction_coefficient', 0.09)
        with pytest.raises(ConfigError, match='friction_table_slip_rad_s'):
            node.reset()
        assert node.state.sync.p.cone.friction_table_slip_rad_s == ()   # old model runs on
        assert node.state.pending_reset and stepping_on(node)
    finally:
        node.destroy_node()


@pytest.mark.parametrize('name, value', [
    (SLIP_KEY, [0.0, 10.0, 5.0]),       # not rising: no mu list can fix it
    (SLIP_KEY, [3.0]),                  # one entry
    (MU_KEY, [0.1]),
    (MU_KEY, [0.1, 0.9]),               # mu out of range
    (SLIP_KEY, [-1.0, 2.0]),            # slip out of range
])
def test_friction_table_that_can_never_be_consistent_is_refused(ctx, name, value) -> None:
    node = make_twin(ctx)
    try:
        assert 'friction_table' in refused(node, name, value)
    finally:
        node.destroy_node()
