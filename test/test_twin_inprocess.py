"""
synchro_twin without a process boundary: pure helpers, parameters, services.

The pure helpers (scheduler, command filter, report formatting, parameter tables) are
tested without ROS; the node runs in a private rclpy Context with its own executor.
"""

import math
import os
import subprocess
import sys
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_srvs.srv import SetBool, Trigger
from synchro_ros.errors import ConfigError
from synchro_ros.io import twin_session
from synchro_ros.model import param_specs, REPORT_KEYS
from synchro_ros.ros import twin_core as core
from synchro_ros.ros import twin_params as tp


# ------------------------------------------------------------------ pure helpers
def test_scheduler_steps_whole_periods_and_never_the_wall_interval() -> None:
    s = core.RealTimeScheduler(0.002, 1.0)
    s.start(10.0)
    assert s.due(10.0005) == 0
    assert s.due(10.0021) == 1
    assert s.due(10.0030) == 0          # 1.5 periods since anchor: one already taken
    assert s.due(10.0081) == 3          # late tick: catch up 3 whole steps, one overrun
    assert s.overruns == 1
    assert s.due(10.0100) == 1
    assert s.overruns == 1


def test_scheduler_caps_catch_up_and_counts_dropped_steps() -> None:
    s = core.RealTimeScheduler(0.001, 1.0, max_catchup_s=0.01)
    s.start(0.0)
    assert s.due(1.0) == 10             # a 1 s stall: only 10 ms are made up
    assert s.dropped_steps == 990
    assert s.due(1.0005) == 0           # re-anchored at the stall: no spiral
    assert s.due(1.0011) == 1


@pytest.mark.parametrize('factor', [0.5, 1.0, 4.0])
def test_scheduler_follows_the_real_time_factor(factor: float) -> None:
    s = core.RealTimeScheduler(0.002, factor)
    s.start(0.0)
    steps = sum(s.due(k * 0.001) for k in range(1, 2001))   # a 1 kHz tick for 2 s
    assert steps * 0.002 == pytest.approx(2.0 * factor, abs=0.002)


def test_step_loop_ticks_on_its_period_changes_it_and_stops() -> None:
    ticks, errors = [], []
    loop = core.StepLoop(lambda: ticks.append(time.monotonic()), 0.01, errors.append)
    loop.start()
    time.sleep(0.5)
    fast = len(ticks)
    loop.period_s = 0.05                    # a new grid from the next deadline
    time.sleep(0.5)
    loop.stop()
    assert not loop.running and not errors
    n = len(ticks)
    time.sleep(0.1)
    assert len(ticks) == n                  # nothing ticks after stop()
    # 50 deadlines in the first 0.5 s, 10 in the second (the loop never bursts to make
    # up a late tick: loose bounds for a loaded machine).
    assert 25 <= fast <= 55, fast
    slow = sum(1 for t in ticks if t > ticks[fast - 1] + 0.06)
    assert 4 <= slow <= 11, slow


def test_step_loop_hands_a_failing_tick_to_its_owner_and_ends() -> None:
    errors = []

    def tick() -> None:
        raise RuntimeError('model exploded')

    loop = core.StepLoop(tick, 0.001, errors.append)
    loop.start()
    deadline = time.monotonic() + 5.0
    while loop.running and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not loop.running
    assert len(errors) == 1 and 'model exploded' in str(errors[0])
    loop.stop()                             # idempotent after the end


def test_rate_meter() -> None:
    m = core.RateMeter(1.0)
    assert math.isnan(m.factor())
    for k in range(30):
        m.add(k * 0.1, k * 0.2)
    assert m.factor() == pytest.approx(2.0)


@pytest.mark.parametrize('value', [math.nan, math.inf, -math.inf, 1e12, -1000.5])
def test_command_filter_rejects_and_keeps_the_last_valid(value: float) -> None:
    f = core.CommandFilter(max_knob_force_n=1000.0, timeout_s=0.5)
    assert f.offer('force', 70.0, 0.0)
    assert not f.offer('force', value, 0.1)
    assert (f.received, f.rejected) == (2, 1)
    assert f.current(0.2) == (70.0, 0.0)
    assert 'shift_force' in f.last_rejection


def test_command_filter_timeout_drops_to_zero() -> None:
    f = core.CommandFilter(timeout_s=0.5)
    f.offer('force', 70.0, 1.0)
    f.offer('velocity', 0.1, 1.0)
    assert f.current(1.4) == (70.0, 0.1)
    assert f.current(1.6) == (0.0, 0.0)
    assert f.timeouts == 2
    f.timeout_s = 0.0
    f.offer('force', 5.0, 2.0)
    assert f.current(1e6) == (5.0, 0.0)


def test_report_values_round_trip() -> None:
    report = {'completed': True, 'clash': False, 'outcome': 'engaged', 'count': 3,
              'shift_time_s': 0.1318772958374023, 'sync_time_s': None, 'x': 1e-17}
    items = twin_session.report_items(report)
    assert dict(items)['shift_time_s'] == '0.1318772958374023'
    assert dict(items)['sync_time_s'] == ''
    assert twin_session.parse_report(items) == report
    assert twin_session.report_summary(report).startswith('engaged in 0.132 s')


def test_joint_arrays_follow_the_contract() -> None:
    state = list(range(25))
    forces = {'cone_torque_nm': 5.0, 'driveline_torque_nm': 7.0, 'sleeve_force_n': 9.0}
    pos, vel, eff = twin_session.joint_arrays(state, forces)
    assert pos == [0, 3, 5, 9, 11] and vel == [1, 4, 6, 10, 12]
    assert eff == [5.0, -5.0, 9.0, 7.0, 7.0]


def test_params_file_layout_and_unknown_keys(tmp_path) -> None:
    from synchro_ros import paths
    values = tp.load_params_file(paths.config_file('synchro_twin.yaml'))
    assert values['publish_rate_hz'] == 500.0 and values['clock.publish'] is False
    assert set(values) <= set(tp.NODE_PARAM_BY_NAME)
    bad = tmp_path / 'bad.yaml'
    bad.write_text('synchro_twin:\n  ros__parameters:\n    publish_rate: 3\n')
    with pytest.raises(ConfigError, match='publish_rate'):
        tp.load_params_file(bad)


def test_node_value_checks_name_range_and_value() -> None:
    assert tp.check_node_value('publish_rate_hz', 500.0) is None
    reason = tp.check_node_value('publish_rate_hz', 5000.0)
    assert 'publish_rate_hz' in reason and '2000' in reason and '5000' in reason
    assert 'velocity' in tp.check_node_value('actuation.mode', 'servo')


# ------------------------------------------------------------------ the node
def make_twin(ctx, start=True, **overrides):
    """Construct a twin in the private context ``ctx`` and start it (unless ``start``)."""
    from synchro_ros.ros.twin_node import TwinNode
    params = [Parameter(k, value=v) for k, v in overrides.items()]
    node = TwinNode(context=ctx, parameter_overrides=params)
    if start:
        node.start()
    return node


def test_construction_neither_compiles_nor_steps_until_start(ctx, monkeypatch) -> None:
    from synchro_ros.ros import twin_node
    warmed = []
    monkeypatch.setattr(twin_node, 'warm_up', lambda: warmed.append(1))
    node = make_twin(ctx, start=False, publish_rate_hz=1000.0)
    try:
        time.sleep(0.2)
        assert not warmed and not node._loop.running and node.state.sim_ns == 0
        node.start()
        node.start()                        # idempotent
        assert warmed == [1] and node._loop.running
        deadline = time.monotonic() + 10.0
        while node.state.sim_ns == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert node.state.sim_ns > 0
    finally:
        node.destroy_node()


def test_every_parameter_is_declared_with_a_description(ctx) -> None:
    node = make_twin(ctx, real_time_factor=0.0)
    try:
        names = [s.key for s in param_specs()] + [p.name for p in tp.NODE_PARAMS]
        for name in names:
            assert node.has_parameter(name), name
        desc = node.describe_parameter('model.cone.mean_radius_m')
        assert 'm' in desc.description and desc.floating_point_range[0].to_value == 0.2
        assert node.describe_parameter('model.cone.count').integer_range[0].to_value == 3
        assert node.describe_parameter('preset').read_only
        # An empty table is declared as an unset DOUBLE_ARRAY (rclpy types [] as bytes).
        table = node.describe_parameter('model.cone.friction_table_mu')
        assert table.type == Parameter.Type.DOUBLE_ARRAY.value
    finally:
        node.destroy_node()


def test_preset_and_overrides_layering(ctx) -> None:
    node = make_twin(ctx, preset='heavy_truck', publish_rate_hz=250)
    try:
        from synchro_ros.io.config import load_preset
        truck = load_preset('heavy_truck')
        assert node.get_parameter('publish_rate_hz').value == 250.0
        assert node.get_parameter('model.cone.count').value == truck.params.cone.count
        assert node.state.model_params == truck.params
        assert node.get_parameter('initial.input_speed_rad_s').value == \
            truck.initial.input_speed_rad_s
    finally:
        node.destroy_node()


@pytest.mark.parametrize('name, value, fragment', [
    ('model.cone.count', 7, 'model.cone.count = 7'),
    ('publish_rate_hz', 0.0, '[1.0, 2000.0] Hz'),
    ('actuation.mode', 'servo', "'servo' is not one of"),
    ('mesh_angle_rad', 3.0, 'mesh_angle_rad = 3.0'),
])
def test_invalid_parameters_are_refused_at_start(ctx, name, value, fragment) -> None:
    with pytest.raises(ConfigError, match=fragment.replace('[', r'\[').replace(']', r'\]')):
        make_twin(ctx, **{name: value})


def test_run_time_parameter_changes(ctx) -> None:
    node = make_twin(ctx, real_time_factor=0.0)
    try:
        bad = node.set_parameters([Parameter('model.cone.count', value=9)])[0]
        assert not bad.successful and 'model.cone.count' in bad.reason
        bad = node.set_parameters([Parameter('actuation.mode', value='servo')])[0]
        assert not bad.successful and 'servo' in bad.reason
        bad = node.set_parameters([Parameter('model.cone.friction_table_mu', value=[0.1])])[0]
        assert not bad.successful and 'friction_table' in bad.reason
        ro = node.set_parameters([Parameter('preset', value='heavy_truck')])[0]
        assert not ro.successful
        assert node.set_parameters([Parameter('use_sim_time', value=False)])[0].successful
        # Rates apply at once.
        assert node.set_parameters([Parameter('publish_rate_hz', value=100.0),
                                    Parameter('real_time_factor', value=2.0)])[0].successful
        assert node.state.scheduler.period_s == pytest.approx(0.01)
        assert node.state.scheduler.real_time_factor == 2.0
        assert node.state.commands.timeout_s == 0.5
        assert node.set_parameters([Parameter('command_timeout_s', value=2.0)])[0].successful
        assert node.state.commands.timeout_s == 2.0
        # Model parameters apply at the next reset.
        ok = node.set_parameters([Parameter('model.cone.friction_coefficient', value=0.08)])[0]
        assert ok.successful and node.state.pending_reset
        assert node.state.sync.p.cone.friction_coefficient == 0.10
        node.reset()
        assert node.state.sync.p.cone.friction_coefficient == 0.08 and not node.state.pending_reset
    finally:
        node.destroy_node()


def test_services_reset_and_pause(ctx) -> None:
    node = make_twin(ctx, real_time_factor=0.0, publish_rate_hz=500.0)
    client_node = rclpy.create_node('twin_test_client', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    executor.add_node(client_node)

    def call(srv_type, name, request):
        client = client_node.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=10.0)
        future = client.call_async(request)
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        return future.result()

    def spin_for(seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)

    try:
        node.state.commands.offer('force', 70.0, node._now_s())
        node.state.commands.timeout_s = 0.0
        deadline = time.monotonic() + 30.0
        while node.state.shifts == 0 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        assert node.state.sync.phase.public_name == 'engaged' and node.state.shifts == 1
        assert call(SetBool, '/synchro_twin/pause', SetBool.Request(data=True)).success
        t_paused, sim_paused = node.state.sync.t, node.state.sim_ns
        spin_for(0.3)
        assert (node.state.sync.t, node.state.sim_ns) == (t_paused, sim_paused)
        assert call(SetBool, '/synchro_twin/pause', SetBool.Request(data=False)).success
        spin_for(0.2)
        assert node.state.sync.t > t_paused
        response = call(Trigger, '/synchro_twin/reset', Trigger.Request())
        assert response.success and 'neutral' in response.message
        assert node.state.sync.phase.public_name == 'neutral'
        assert node.state.commands.knob_force_n == 0.0
        stop = call(Trigger, '/synchro_twin/stop_recording', Trigger.Request())
        assert not stop.success and 'not recording' in stop.message
    finally:
        executor.shutdown()
        client_node.destroy_node()
        node.destroy_node()


def test_report_status_has_every_key(ctx) -> None:
    node = make_twin(ctx, real_time_factor=0.0)
    got = []
    try:
        node.pub_report.publish = got.append
        node.state.commands.offer('force', 70.0, node._now_s())
        node.state.commands.timeout_s = 0.0
        for _ in range(2000):
            node._on_tick()
            if got:
                break
        status = got[0]
        keys = [kv.key for kv in status.values]
        assert set(REPORT_KEYS) <= set(keys)
        assert status.level == status.OK and status.name == '/synchro_twin/shift'
        assert {kv.key: kv.value for kv in status.values}['outcome'] == 'engaged'
    finally:
        node.destroy_node()


def test_the_tick_runs_in_its_own_thread_and_a_failure_stops_it(ctx) -> None:
    node = make_twin(ctx, publish_rate_hz=1000.0)
    try:
        # No executor spins: the stepping thread alone advances the model.
        deadline = time.monotonic() + 10.0
        while node.state.sim_ns < 200_000_000 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert node.state.sim_ns >= 200_000_000 and node.failure is None

        def broken(*args):
            raise FloatingPointError('injected')

        with node.state.lock:
            node.state.sync.step = broken
        deadline = time.monotonic() + 5.0
        while node.failure is None and time.monotonic() < deadline:
            time.sleep(0.01)
        assert isinstance(node.failure, FloatingPointError)
        stalled = node.state.sim_ns
        time.sleep(0.1)
        assert node.state.sim_ns == stalled
    finally:
        node.destroy_node()


def test_invalid_start_parameter_exits_2_with_one_line() -> None:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.run(
        [sys.executable, '-m', 'synchro_ros.ros.twin_main', '--ros-args', '-p',
         'model.cone.half_angle_deg:=40.0'], env=env, capture_output=True, text=True,
        timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert 'model.cone.half_angle_deg' in lines[0] and '40.0' in lines[0] and '15.0' in lines[0]
    assert 'Traceback' not in proc.stderr


_FAULTY_TWIN = """
import sys
from synchro_ros.model import synchronizer
from synchro_ros.ros import twin_main
step, calls = synchronizer.Synchronizer.step, [0]


def faulty(self, *args):
    calls[0] += 1
    if calls[0] > 500:                       # 1 s into stepping at 500 Hz
        raise RuntimeError('injected model fault')
    return step(self, *args)


synchronizer.Synchronizer.step = faulty
sys.exit(twin_main.main(sys.argv[1:]))
"""


def test_a_failing_stepping_thread_ends_the_process_with_status_1() -> None:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.run([sys.executable, '-c', _FAULTY_TWIN, '--ros-args', '-r',
                           '__ns:=/faulty'], env=env, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert 'stepping stopped by an error' in proc.stderr
    assert 'RuntimeError: injected model fault' in proc.stderr


def test_two_shifts_ending_in_one_publish_step_publish_two_reports(ctx) -> None:
    # One 0.1 s model step (10 Hz, one substep) in which a pulled-back shift ends in
    # neutral and the linkage's rebound starts and aborts a second one (issue 10).
    from synchro_ros.model.state import Command
    node = make_twin(ctx, start=False, publish_rate_hz=10.0, **{'physics.max_step_s': 0.1})
    got = []
    try:
        node.pub_report.publish = got.append
        twin = node.state
        assert twin.substeps == 1
        twin.sync.step(0.006, Command(knob_force_n=70.0))
        with twin.lock:
            assert node._advance(Command(knob_force_n=-10.0))
        assert len(got) == 2 and all(s.message.startswith('aborted') for s in got)
        assert twin.shifts == 2
    finally:
        node.destroy_node()


@pytest.mark.parametrize('overrides, ros_time', [
    ({}, True), ({'stamp.origin': 'zero'}, False), ({'clock.publish': True}, False)])
def test_stamp_origin(ctx, overrides, ros_time) -> None:
    node = make_twin(ctx, start=False, **overrides)
    try:
        before = time.time_ns()
        node.start()
        offset = node.state.stamp_offset_ns
        if ros_time:     # the node's ROS time at start (the wall clock here)
            assert before <= offset <= time.time_ns()
        else:            # the simulated time alone
            assert offset == 0
        assert node.state.stamp_ns == offset + node.state.sim_ns
    finally:
        node.destroy_node()
