"""
``synchro_twin --lifecycle`` driven from another process, as ``ros2 lifecycle set`` does.

The probe calls the twin's lifecycle_msgs ChangeState/GetState services and watches
what it publishes: nothing before activation or while inactive, joint_states while
active; shutdown ends the twin's process with status 0.
"""

import os
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import State, Transition, TransitionEvent
from lifecycle_msgs.srv import ChangeState, GetState
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

NS = '/tlc1'
NODE = f'{NS}/synchro_twin'
TIMEOUT_S = 20.0


class LifecycleProbe:
    """A client node in a private context: lifecycle services, joint_states, events."""

    def __init__(self) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('lifecycle_probe', context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.joints = []
        self.events = []
        self.diagnostics = []
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)
        self.node.create_subscription(JointState, f'{NS}/joint_states',
                                      self.joints.append, 10)
        self.node.create_subscription(TransitionEvent, f'{NODE}/transition_event',
                                      self.events.append, 10)
        self.change = self.node.create_client(ChangeState, f'{NODE}/change_state')
        self.get = self.node.create_client(GetState, f'{NODE}/get_state')

    def _on_diag(self, msg: DiagnosticArray) -> None:
        if any(s.hardware_id == NODE for s in msg.status):
            self.diagnostics.append(msg)

    def call(self, client, request):
        assert client.wait_for_service(timeout_sec=TIMEOUT_S), client.srv_name
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=TIMEOUT_S)
        assert future.done(), f'{client.srv_name} did not answer'
        return future.result()

    def state(self) -> str:
        return self.call(self.get, GetState.Request()).current_state.label

    def transition(self, transition_id: int) -> bool:
        return self.call(self.change, ChangeState.Request(
            transition=Transition(id=transition_id))).success

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def test_lifecycle_transitions_from_another_process() -> None:
    cmd = [sys.executable, '-m', 'synchro_ros.ros.twin_main', '--lifecycle', '--ros-args',
           '-r', f'__ns:={NS}', '-p', 'publish_rate_hz:=100.0']
    proc = subprocess.Popen(cmd, env=dict(os.environ, PYTHONUNBUFFERED='1'),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    probe = LifecycleProbe()
    try:
        assert probe.state() == 'unconfigured'
        probe.spin_for(1.0)
        assert probe.joints == []                     # nothing before configure
        assert probe.transition(Transition.TRANSITION_CONFIGURE)
        assert probe.state() == 'inactive'
        probe.spin_for(1.0)
        assert probe.joints == [] and probe.diagnostics == []   # nor while inactive
        assert probe.transition(Transition.TRANSITION_ACTIVATE)
        assert probe.state() == 'active'
        probe.spin_for(1.5)
        assert len(probe.joints) > 20                 # 100 Hz once active
        assert probe.diagnostics                      # 1 Hz
        assert probe.transition(Transition.TRANSITION_DEACTIVATE)
        probe.spin_for(0.3)                           # in flight before the transition
        held = len(probe.joints)
        probe.spin_for(1.0)
        assert len(probe.joints) == held              # held: nothing published
        assert probe.transition(Transition.TRANSITION_ACTIVATE)
        probe.spin_for(1.0)
        assert len(probe.joints) > held + 20
        # Resumed where it held: stamps go on by the published periods, no jump.
        gaps = [(b.header.stamp.sec - a.header.stamp.sec) * 1e9 +
                b.header.stamp.nanosec - a.header.stamp.nanosec
                for a, b in zip(probe.joints[held - 1:], probe.joints[held:])]
        assert all(g == 10_000_000 for g in gaps), gaps[:5]
        assert not probe.transition(Transition.TRANSITION_CLEANUP)   # not from active
        assert probe.transition(Transition.TRANSITION_DEACTIVATE)
        assert probe.transition(Transition.TRANSITION_CLEANUP)
        assert probe.state() == 'unconfigured'
        assert probe.transition(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
        assert proc.wait(timeout=TIMEOUT_S) == 0      # finalized: the process ends
        probe.spin_for(0.2)
        goals = [e.goal_state.id for e in probe.events]
        assert State.PRIMARY_STATE_ACTIVE in goals and State.PRIMARY_STATE_FINALIZED in goals
    finally:
        probe.close()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        print(proc.stdout.read())


def test_shutdown_while_active_finishes_the_recording(tmp_path) -> None:
    from rclpy.lifecycle import TransitionCallbackReturn
    from rclpy.parameter import Parameter
    from synchro_ros.io import session_reader
    from synchro_ros.ros.twin_lifecycle import LifecycleTwin
    success = TransitionCallbackReturn.SUCCESS
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = LifecycleTwin(context=ctx, parameter_overrides=[
            Parameter('real_time_factor', value=0.0),
            Parameter('recording.enabled', value=True),
            Parameter('recording.directory', value=str(tmp_path))])
        assert node.trigger_configure() == success
        assert not list(tmp_path.iterdir())           # nothing recorded before activation
        assert node.trigger_activate() == success
        deadline = time.monotonic() + 10.0
        while node.state.sim_ns < 100_000_000 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert node.trigger_shutdown() == success and node.finalized
        node.close()                                  # as synchro_twin's exit does: again
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    files = list(tmp_path.glob('*.mcap'))
    assert len(files) == 1
    summary = session_reader.read_summary(files[0])
    assert summary.message_count > 10
