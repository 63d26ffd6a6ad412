"""joint_commands (sensor_msgs/JointState, ros2_control style): parsing, position loop, twin."""

import math
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from synchro_ros.ros import joint_commands as jc
from synchro_ros.ros import qos
from synchro_ros.ros.twin_core import CommandFilter
from test_twin_inprocess import make_twin

NAMES = ['clutch_gear', 'sleeve']


@pytest.mark.parametrize('fields, mode, expected', [
    (([], [], [0.0, 70.0]), 'force', ('force', 70.0)),
    (([], [0.0, 0.1], []), 'velocity', ('velocity', 0.1)),
    (([0.0, 0.005], [], []), 'velocity', ('position', 0.005)),
])
def test_one_interface_for_the_sleeve(fields, mode, expected) -> None:
    assert jc.parse(NAMES, *fields, mode) == expected


@pytest.mark.parametrize('names, fields, mode, reason', [
    (['clutch_gear'], ([], [], [1.0]), 'force', "joint 'sleeve' once"),
    (['sleeve', 'sleeve'], ([], [], [1.0, 1.0]), 'force', "joint 'sleeve' once"),
    (NAMES, ([], [], [70.0]), 'force', '1 effort values for 2 names'),
    (NAMES, ([], [], []), 'force', 'got none'),
    (NAMES, ([0.0, 0.0], [], [0.0, 70.0]), 'force', 'got position, force'),
    (NAMES, ([], [], [0.0, 70.0]), 'velocity', 'effort commands need actuation.mode force'),
    (NAMES, ([0.0, 0.005], [], []), 'force', 'position commands need actuation.mode velocity'),
    (NAMES, ([], [], [0.0, math.nan]), 'force', 'not finite'),
])
def test_bad_messages_are_refused_with_a_reason(names, fields, mode, reason) -> None:
    with pytest.raises(ValueError, match=reason):
        jc.parse(names, *fields, mode)


def test_position_loop_around_the_velocity_servo() -> None:
    f = CommandFilter(max_sleeve_velocity_m_s=0.2, timeout_s=0.5, position_gain_1_s=40.0,
                      max_sleeve_position_m=0.009)
    assert f.offer('velocity', 0.1, 0.0)
    assert f.offer('position', 0.008, 0.0)        # supersedes the velocity command
    assert f.current(0.1, 0.007)[1] == pytest.approx(0.04)       # 40/s x 1 mm
    assert f.current(0.1, 0.0)[1] == pytest.approx(0.2)          # within the limit
    assert f.current(0.1, 0.009)[1] == pytest.approx(-0.04)
    assert not f.offer('position', 0.0091, 0.1, 'joint_commands')
    assert not f.offer('position', -1e-6, 0.1)
    assert 'range 0 .. 0.009 m' in f.last_rejection and f.rejected == 2
    assert f.current(0.7, 0.0) == (0.0, 0.0) and f.timeouts == 1   # the target timed out
    assert f.offer('position', 0.004, 1.0) and f.offer('velocity', -0.1, 1.0)
    assert f.current(1.1, 0.0)[1] == -0.1         # a velocity command ends the target


def _drive(ctx, overrides, message, until, timeout_s=30.0):
    node = make_twin(ctx, real_time_factor=0.0, command_timeout_s=0.0, **overrides)
    client = rclpy.create_node('joint_commander', context=ctx)
    pub = client.create_publisher(JointState, '/joint_commands', qos.COMMAND)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    executor.add_node(client)
    try:
        deadline = time.monotonic() + timeout_s
        while not until(node) and time.monotonic() < deadline:
            pub.publish(message)
            executor.spin_once(timeout_sec=0.02)
        return node, until(node)
    finally:
        executor.shutdown()
        client.destroy_node()
        node.destroy_node()


def test_effort_commands_shift_the_twin(ctx) -> None:
    msg = JointState(name=['sleeve'], effort=[70.0])
    node, done = _drive(ctx, {}, msg, lambda n: n.state.shifts > 0)
    assert done and node.state.sync.phase.public_name == 'engaged'
    assert node.state.commands.rejected == 0


def test_position_target_engages_in_velocity_mode(ctx) -> None:
    msg = JointState(name=['sleeve'], position=[0.0085])
    node, done = _drive(ctx, {'actuation.mode': 'velocity'}, msg,
                        lambda n: n.state.sync.phase.public_name == 'engaged')
    assert done
    assert node.state.commands.sleeve_position_m == 0.0085


def test_refused_joint_commands_are_counted(ctx) -> None:
    msg = JointState(name=['sleeve'], position=[0.0085])     # force mode: refused
    node, _ = _drive(ctx, {}, msg, lambda n: n.state.commands.rejected >= 3)
    assert node.state.commands.rejected >= 3 and node.state.shifts == 0
    assert 'position commands need actuation.mode velocity' in \
        node.state.commands.last_rejection
