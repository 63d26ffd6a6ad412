"""
``synchro_twin``: the synchronizer model stepped in real time on the ROS graph.

A stepping thread wakes on a steady-clock grid every publish period; each tick
advances the model by the whole publish periods of simulated time that are due
(simulated time target = wall time elapsed x ``real_time_factor``), catching up when
a tick was late and counting overruns. The wall-clock interval itself is never
integrated. The executor thread serves commands, services, parameters and
diagnostics; one lock per twin keeps them and the tick apart. Topics, QoS, services
and parameters: docs/interfaces.md.
"""

import math
import signal
import sys
import threading
import time
import traceback
from typing import Any, Callable, List, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.type_support import check_is_valid_msg_type
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import SetBool, Trigger
from synchro_ros.errors import ConfigError, SynchroError
from synchro_ros.model import Command, Phase, Synchronizer
from synchro_ros.model.jit import warm_up
from synchro_ros.ros import twin_core as core
from synchro_ros.ros import twin_params as tp
from synchro_ros.ros.twin_control import stamp, TwinControl
from synchro_ros.ros.twin_params_ros import declare_all
from synchro_ros.ros.twin_recording import TwinRecording

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
JOINT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.BEST_EFFORT)
FAST_PERIOD_S = 0.005   # real_time_factor 0: tick period ...
FAST_BUDGET_S = 0.004   # ... and wall time spent stepping per tick (the rest: executor)
TICK_BUDGET = 0.8       # wall time stepping per tick / period; steps left are due again
REPORT_LEVEL = {'OK': DiagnosticStatus.OK, 'WARN': DiagnosticStatus.WARN,
                'ERROR': DiagnosticStatus.ERROR}
USAGE = ('usage: synchro_twin [--help] [--namespaces /NS1,/NS2,...] [--allow-duplicate] '
         '[--ros-args '
         '-p NAME:=VALUE ... -r __ns:=/NAMESPACE --params-file FILE]\n'
         '--namespaces runs one twin per namespace in this process (one executor).\n'
         '--allow-duplicate runs even if a node of the same name is on the graph.\n'
         'The synchronizer digital twin. Parameters and topics: README.md, '
         'docs/interfaces.md.')


class TwinNode(TwinControl, Node):
    """
    The digital-twin node: steps the model, takes commands, publishes what it does.

    :param kwargs: passed to :class:`rclpy.node.Node` (context, parameter_overrides).
    :raises ConfigError: for an invalid parameter (naming it, its range and value).
    """

    def __init__(self, node_name: str = 'synchro_twin', **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        # The tick runs in its own thread; every executor callback that touches the
        # twin's state takes this lock too (see locked()).
        self.lock = core.HandOffLock()
        self.failure: Optional[BaseException] = None
        self.values = declare_all(self)
        self._use_sim_time = bool(self.get_parameter('use_sim_time').value)
        preset = self.values.pop('_preset')
        self.params_file = self.values.pop('_params_file')
        self.model_params, self.initial = tp.build_model(self.values)
        self.sync = self._new_model()
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.commands = core.CommandFilter()
        self._command = Command()
        self._apply_command_limits()
        # Simulated time is its own timeline from 0 (as in other simulators): exact to
        # the nanosecond in stamps and re-simulation keys; /clock carries it.
        self.sim_ns = 0
        self.model_epoch_ns = 0  # simulated time of the last reset
        self.paused = False
        self.pending_reset = False
        self.shifts = 0
        self.last_report_summary = ''
        self.meter = core.RateMeter(1.0)
        self._last_dropped = 0
        self._make_endpoints()
        self._loop = core.StepLoop(self._on_tick, FAST_PERIOD_S, self._on_loop_error,
                                   name=f'step {self.get_fully_qualified_name()}')
        self._schedule()
        self._diag_timer = self.create_timer(1.0, self.locked(self._publish_diagnostics),
                                             clock=self.steady)
        self.add_on_set_parameters_callback(self.locked(self._on_set_parameters))
        self.add_post_set_parameters_callback(self.locked(self._after_set_parameters))
        # log_time is the ROS time of reception: simulation time when the twin is the
        # clock, the node's clock otherwise.
        # Filtered (core.SaneClock): a peer's /clock cannot move session times backwards
        # or jump them.
        self.log_clock = core.SaneClock(
            (lambda: self.sim_ns) if self.values['clock.publish'] else self._ros_now_ns,
            round(self.values['clock.max_jump_s'] * 1e9))
        self.recording = TwinRecording(self, self.log_clock)
        self._publish_phase(self.sync.phase)
        self.get_logger().info(
            f'{preset.name} twin at {self.values["publish_rate_hz"]:g} Hz, real-time factor '
            f'{self.values["real_time_factor"]:g}, actuation {self.values["actuation.mode"]}'
            + (f', params file {self.params_file}' if self.params_file else ''))
        if self.values['recording.enabled']:
            self.recording.start()
        # Load (or compile, the first time) the model's kernel before the first tick, so
        # the first ticks are not late.
        warm_up()
        self._loop.start()

    def locked(self, callback: Callable) -> Callable:
        """
        Return ``callback`` wrapped to run under the twin's lock (executor callbacks).

        :param callback: a subscription, service, timer or parameter callback.
        :return: the wrapped callback.
        """
        lock = self.lock

        def run(*args: Any) -> Any:
            with lock:
                return callback(*args)
        return run

    # -- construction ----------------------------------------------------------
    def _new_model(self) -> Synchronizer:
        mesh = self.values['mesh_angle_rad']
        try:
            return Synchronizer(self.model_params, self.initial,
                                None if math.isnan(mesh) else mesh, self.values['seed'],
                                self.values['actuation.mode'])
        except ConfigError as err:
            raise ConfigError(f'parameter {err}') from None

    def _make_endpoints(self) -> None:
        # Every QoS event handler is one more entity the executor scans on each wake-up
        # (500-1000 times a second): go without the default ones (they only log). A
        # best-effort volatile subscription is compatible with every publisher anyway.
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        self.pub_joints = self.create_publisher(JointState, 'joint_states', JOINT_QOS,
                                                event_callbacks=quiet)
        self.pub_phase = self.create_publisher(String, 'phase', LATCHED, event_callbacks=quiet)
        self.pub_report = self.create_publisher(DiagnosticStatus, 'shift_report', LATCHED,
                                                event_callbacks=quiet)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10,
                                              event_callbacks=quiet)
        self.pub_clock = self.create_publisher(ClockMsg, '/clock', CLOCK_QOS,
                                               event_callbacks=quiet) \
            if self.values['clock.publish'] else None
        # Commands are taken by the stepping thread at each tick, not by the executor: no
        # executor wake-up, GIL hand-off or lock wait on the command path (reception to
        # the step applying it: 0.1 ms p50, 0.4 ms p99 on a loaded machine).
        check_is_valid_msg_type(Float64)   # loads the type support
        with self.handle:
            self._command_subs = [
                (kind, _rclpy.Subscription(self.handle, Float64, topic,
                                           COMMAND_QOS.get_c_qos_profile()))
                for kind, topic in (('force', 'shift_force'), ('velocity', 'sleeve_velocity'))]
        self.create_service(Trigger, '~/reset', self.locked(self._on_reset))
        self.create_service(SetBool, '~/pause', self.locked(self._on_pause))

    def _apply_command_limits(self) -> None:
        self.commands.max_knob_force_n = self.values['command.max_knob_force_n']
        self.commands.max_sleeve_velocity_m_s = self.values['command.max_sleeve_velocity_m_s']
        self.commands.timeout_s = self.values['command_timeout_s']

    def _schedule(self) -> None:
        """Set the stepping period and (re)create the scheduler from the current rates."""
        period = 1.0 / self.values['publish_rate_hz']
        self.substeps = max(1, math.ceil(period / self.values['physics.max_step_s'] - 1e-9))
        self.period_ns = round(period * 1e9)
        rtf = self.values['real_time_factor']
        self.scheduler = core.RealTimeScheduler(period, rtf) if rtf > 0 else None
        self.meter.reset()
        self._loop.period_s = period if rtf > 0 else FAST_PERIOD_S

    # -- commands ---------------------------------------------------------------
    @staticmethod
    def _now_s() -> float:
        # CLOCK_MONOTONIC, the clock of the stepping loop, without a Time object per call.
        return time.monotonic()

    def _ros_now_ns(self) -> int:
        # The node's ROS time, called for every recorded message: without use_sim_time it
        # is the system clock, read without building a Time object (1000s of calls a
        # second).
        return self.get_clock().now().nanoseconds if self._use_sim_time else time.time_ns()

    def _offer(self, kind: str, value: float) -> None:
        if not self.commands.offer(kind, value, self._now_s()):
            self.get_logger().warning(f'{self.commands.last_rejection} '
                                      f'({self.commands.rejected} rejected so far)',
                                      throttle_duration_sec=1.0)

    # -- stepping ---------------------------------------------------------------
    def _on_tick(self) -> None:
        with self.lock:
            self._tick()

    def _on_loop_error(self, exc: BaseException) -> None:
        self.failure = exc
        self.get_logger().fatal('stepping stopped by an error:\n' +
                                ''.join(traceback.format_exception(exc)).rstrip())

    def _tick(self) -> None:
        core.take_queued(self._command_subs, Float64, self._offer, COMMAND_QOS.depth)
        now = self._now_s()
        if self.paused or self.sync.status != 'running':
            self._publish_clock()
            return
        force, velocity = self.commands.current(now)
        command = self._command
        if (force, velocity) != (command.knob_force_n, command.sleeve_velocity_m_s):
            command = self._command = Command(knob_force_n=force, sleeve_velocity_m_s=velocity)
        # Steps until those due are taken or the wall-time budget is spent (at least
        # one); the lock is handed to a waiting executor callback between publish steps,
        # and between model steps when one publish step outlasts a period (_advance).
        sched = self.scheduler
        due = -1 if sched is None else sched.due(now)   # -1: as many as the budget allows
        deadline = now + (FAST_BUDGET_S if sched is None else TICK_BUDGET * self._loop.period_s)
        taken, sync = 0, self.sync
        while taken != due and (taken == 0 or self._now_s() < deadline):
            self.lock.hand_off()
            if not (self._may_step(sched, sync) and self._advance(command)):
                break
            taken += 1
        if sched is not None:
            if taken < due:
                sched.give_back(due - taken)
            dropped = sched.dropped_steps
            if dropped > self._last_dropped:
                self.get_logger().warning(
                    f'stepping fell behind the wall clock: {dropped} steps dropped so far',
                    throttle_duration_sec=5.0)
                self._last_dropped = dropped
        self.meter.add(now, self.sim_ns * 1e-9)
        self._publish_clock()

    def _may_step(self, sched: Optional[core.RealTimeScheduler], sync: Synchronizer) -> bool:
        # Nothing changed under the tick (reset, pause, rates, stop) while it handed the
        # lock off: the tick's command and schedule still hold.
        return (sync is self.sync and sync.status == 'running' and not self.paused
                and sched is self.scheduler and not self._loop.stopping)

    def _advance(self, command: Command) -> bool:
        """Step the model by one publish period and publish; False if cut short."""
        period_ns, substeps, sync, lock = self.period_ns, self.substeps, self.sync, self.lock
        dt = period_ns * 1e-9 / substeps
        recording = self.recording.active
        # Between model steps only when this publish step outlasts a period.
        late_s, loop = self._now_s() + self._loop.period_s, self._loop
        for _ in range(substeps):
            if lock.waiting and self._now_s() > late_s and lock.hand_off():
                if self.sync is not sync:
                    return False    # reset meanwhile: the rest is void
                recording = self.recording.active
            if loop.stopping:
                return False        # the twin stops: so does a long publish step
            if recording:
                self.recording.note_step(self.model_epoch_ns * 1e-9 + sync.t, dt,
                                         command.knob_force_n, command.sleeve_velocity_m_s)
            result = sync.step(dt, command)
            for event in result.events:
                self.get_logger().debug(
                    f'{event.time_s:.6f} s: {event.from_phase.public_name} -> '
                    f'{event.to_phase.public_name} ({event.reason})')
                self._publish_phase(event.to_phase)
            if result.report is not None:
                self._publish_report(result.report)
            if result.status != 'running':
                self.get_logger().error(f'model failed: {result.message}; call ~/reset')
                break
        self.sim_ns += period_ns
        # Published as exact CDR bytes (io.cdr): 2-3 us to encode, against some 50 us for
        # rclpy's conversion of a JointState; the session records the same bytes.
        data = core.encode_joints(self.sim_ns, result.state, result.forces)
        self.pub_joints.publish(data)
        if recording:
            self.recording.note_joints(data)
        return True

    def _publish_clock(self) -> None:
        if self.pub_clock is not None:
            self.pub_clock.publish(ClockMsg(clock=stamp(self.sim_ns)))

    def _publish_phase(self, phase: Phase) -> None:
        self.pub_phase.publish(String(data=phase.public_name))
        self.recording.note_phase(phase.public_name)

    def _publish_report(self, report: dict) -> None:
        outcome = report.get('outcome', '')
        self.shifts += 1
        summary = core.report_summary(report)
        self.last_report_summary = summary
        level = REPORT_LEVEL[core.REPORT_LEVELS.get(outcome, 'WARN')]
        items = core.report_items(report)
        name, fqn = f'{self.get_fully_qualified_name()}/shift', self.get_fully_qualified_name()
        self.pub_report.publish(DiagnosticStatus(
            level=level, name=name, message=summary, hardware_id=fqn,
            values=[KeyValue(key=k, value=v) for k, v in items]))
        self.recording.note_report(level, name, summary, fqn, items)
        self.get_logger().info(f'shift {self.shifts}: {summary}')

    def close(self) -> None:
        """Stop stepping and recording (finish the file); call before destroying the node."""
        self._loop.stop()
        with self.lock:
            self.recording.stop()

    def destroy_node(self) -> None:
        """Stop stepping, then destroy the node (a recording is finished by close())."""
        self._loop.stop()
        for _, sub in self._command_subs:
            sub.destroy_when_not_in_use()
        super().destroy_node()


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``synchro_twin`` until SIGINT or SIGTERM; exit 2 for an invalid parameter."""
    argv = list(sys.argv if argv is None else ['synchro_twin', *argv])
    extra = remove_ros_args(argv)[1:]
    if extra in (['-h'], ['--help']):
        print(USAGE)
        return 0
    try:
        namespaces, allow_duplicate = core.parse_args(extra)
    except ValueError as err:
        print(f'synchro_twin: {err}', file=sys.stderr)
        return 2
    stop = threading.Event()
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as err:  # noqa: B902 - rcl reports bad --ros-args as RCLError
        print(f'synchro_twin: bad ROS arguments: {str(err).splitlines()[0]}', file=sys.stderr)
        return 2
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    nodes: List[TwinNode] = []
    try:
        for namespace in namespaces or [None]:
            nodes.append(TwinNode() if namespace is None else TwinNode(namespace=namespace))
    except (SynchroError, _rclpy.RCLError) as err:
        # RCLError: rcl cannot make the node (e.g. security asked of a DDS without it).
        print(f'synchro_twin: {" ".join(str(err).split())}', file=sys.stderr)
        for node in nodes:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    for node in nodes:
        executor.add_node(node)
    core.settle_gc()
    # A 5 Hz timer doing nothing wakes the loop: a signal or a failed stepping thread is
    # seen within 0.2 s.
    nodes[0].create_timer(0.2, lambda: None, clock=Clock(clock_type=ClockType.STEADY_TIME))
    duplicates = None if allow_duplicate else core.DuplicateCheck(
        [node.get_fully_qualified_name() for node in nodes])
    try:
        refusal = core.spin(executor, nodes, stop, duplicates)
        if refusal:
            print(f'synchro_twin: {refusal}', file=sys.stderr)
            return 2
    finally:
        for node in nodes:
            node.close()
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 1 if any(node.failure for node in nodes) else 0


if __name__ == '__main__':
    sys.exit(main())
