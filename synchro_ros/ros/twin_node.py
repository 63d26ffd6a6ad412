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
import time
import traceback
from typing import Any, Callable, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.type_support import check_is_valid_msg_type
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import SetBool, Trigger
from synchro_ros.io import twin_session
from synchro_ros.io.twin_session import encode_joints, report_items, report_summary
from synchro_ros.model import Command, Phase, Synchronizer
from synchro_ros.model.simulate import warm_up
from synchro_ros.model.state import X_SL
from synchro_ros.ros import qos
from synchro_ros.ros import twin_core as core
from synchro_ros.ros import twin_guard
from synchro_ros.ros import twin_params as tp
from synchro_ros.ros.joint_commands import JointCommands
from synchro_ros.ros.live_view import LiveView
from synchro_ros.ros.twin_control import stamp, TwinControl
from synchro_ros.ros.twin_health import TwinHealth
from synchro_ros.ros.twin_params_ros import declare_all, expand_topics, topics_reason
from synchro_ros.ros.twin_recording import TwinRecording
from synchro_ros.ros.twin_shadow import TwinShadow
from synchro_ros.ros.twin_state import TwinState

FAST_PERIOD_S = 0.005   # real_time_factor 0: tick period ...
FAST_BUDGET_S = 0.004   # ... and wall time spent stepping per tick (the rest: executor)
TICK_BUDGET = 0.8       # wall time stepping per tick / period; steps left are due again


class TwinNode(Node):
    """
    The digital-twin node: steps the model, takes commands, publishes what it does.

    Construction declares the parameters, builds the model and the endpoints; nothing
    steps before :meth:`start`. The parts share one :class:`TwinState` (:attr:`state`):
    :attr:`control` (services, parameters, diagnostics) and :attr:`recording`.

    :param kwargs: passed to :class:`rclpy.node.Node` (context, parameter_overrides).
    :raises ConfigError: for an invalid parameter (naming it, its range and value).
    """

    def __init__(self, node_name: str = 'synchro_twin', **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        values = declare_all(self)
        self.preset = values.pop('_preset')
        self.params_file = values.pop('_params_file')
        self.state = TwinState.from_values(self.get_fully_qualified_name(), values)
        self.state.use_sim_time = bool(self.get_parameter('use_sim_time').value)
        self.state.apply_command_limits()
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.live = LiveView(self, self.state)   # tees the publishers when enabled
        self._command = Command()
        self._last_dropped = 0
        self._started = False
        self._make_publishers()
        self._loop = core.StepLoop(self._on_tick, FAST_PERIOD_S, self._on_loop_error,
                                   name=f'step {self.get_fully_qualified_name()}')
        self._schedule()
        # log_time is the ROS time of reception: simulation time when the twin is the
        # clock, the node's clock otherwise.
        # Filtered (twin_guard.SaneClock): a peer's /clock cannot move session times backwards
        # or jump them.
        self.state.log_clock = twin_guard.SaneClock(
            (lambda: self.state.sim_ns) if values['clock.publish'] else self._ros_now_ns,
            round(values['clock.max_jump_s'] * 1e9))
        self.recording = TwinRecording(self, self.state, self.state.log_clock)
        self.health = TwinHealth(self, self.state, self.recording)
        # Shadow mode: the measurement drives the model, commands are not stepped.
        self.shadow = TwinShadow(self, self.state, self._publish_report) \
            if values['shadow.enabled'] else None
        self.control = TwinControl(self.state, self.recording, self._publish_phase,
                                   self._schedule, self._now_s, self._topics_reason,
                                   self.get_logger())
        self._make_callbacks()

    def start(self) -> None:
        """
        Publish the phase, start recording if enabled, load the kernel and start stepping.

        Idempotent. The kernel is loaded (or compiled, the first time) before the first
        tick, so the first ticks are not late.
        """
        if self._started:
            return
        self._started = True
        values = self.state.values
        self.state.stamp_offset_ns = self._stamp_origin_ns()
        self._publish_phase(self.state.sync.phase)
        self.get_logger().info(
            f'{self.preset.name} twin at {values["publish_rate_hz"]:g} Hz, real-time factor '
            f'{values["real_time_factor"]:g}, actuation {values["actuation.mode"]}'
            + (f', params file {self.params_file}' if self.params_file else ''))
        if values['recording.enabled']:
            with self.state.lock:
                self.recording.start()
        warm_up()
        self.live.start()
        self._loop.start()

    def _stamp_origin_ns(self) -> int:
        # Header stamps = this + simulated time: the node's ROS time now (wall clock, or
        # /clock with use_sim_time), so peers comparing stamps with now() see current
        # ones; integers, so re-simulation stays exact. The twin as the clock: 0.
        if self.state.values['clock.publish'] or self.state.values['stamp.origin'] == 'zero':
            return 0
        return max(0, self.get_clock().now().nanoseconds - self.state.sim_ns)

    @property
    def failure(self) -> Optional[BaseException]:
        """Return the exception that stopped the stepping thread, None while it runs."""
        return self.state.failure

    def reset(self) -> str:
        """
        Return to neutral (see :meth:`TwinControl.reset`); callable from any thread.

        :return: a one-line description of the new state.
        :raises ConfigError: if the parameters in force cannot build a model.
        """
        return self.control.reset()

    def locked(self, callback: Callable) -> Callable:
        """
        Return ``callback`` wrapped to run under the twin's lock (executor callbacks).

        :param callback: a subscription, service, timer or parameter callback.
        :return: the wrapped callback.
        """
        lock = self.state.lock

        def run(*args: Any) -> Any:
            with lock:
                return callback(*args)
        return run

    # -- construction ----------------------------------------------------------
    def _make_publishers(self) -> None:
        # Every QoS event handler is one more entity the executor scans on each wake-up
        # (500-1000 times a second): go without the default ones (they only log).
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        tee = self.live.tee
        self.pub_joints = tee(self.create_publisher(JointState, 'joint_states', qos.STREAM,
                                                    event_callbacks=quiet))
        self.pub_phase = tee(self.create_publisher(String, 'phase', qos.LATCHED,
                                                   event_callbacks=quiet))
        self.pub_report = tee(self.create_publisher(DiagnosticStatus, 'shift_report',
                                                    qos.LATCHED, event_callbacks=quiet))
        self.pub_diag = tee(self.create_publisher(DiagnosticArray, '/diagnostics',
                                                  qos.DIAGNOSTICS, event_callbacks=quiet))
        self.pub_clock = tee(self.create_publisher(ClockMsg, '/clock', qos.CLOCK,
                                                   event_callbacks=quiet)) \
            if self.state.values['clock.publish'] else None
        # Commands are taken by the stepping thread at each tick, not by the executor: no
        # executor wake-up, GIL hand-off or lock wait on the command path (reception to
        # the step applying it: 0.1 ms p50, 0.4 ms p99 on a loaded machine).
        check_is_valid_msg_type(Float64)   # loads the type support
        with self.handle:
            self._command_subs = [
                (kind, _rclpy.Subscription(self.handle, Float64, topic,
                                           qos.COMMAND.get_c_qos_profile()))
                for kind, topic in (('force', 'shift_force'), ('velocity', 'sleeve_velocity'))]
        self.joint_commands = JointCommands(self, self._raw_subscription)

    def _raw_subscription(self, msg_type: Any, topic: str) -> Any:
        # A subscription outside the executor, taken by the stepping thread.
        check_is_valid_msg_type(msg_type)
        with self.handle:
            return _rclpy.Subscription(self.handle, msg_type, topic,
                                       qos.COMMAND.get_c_qos_profile())

    def _make_callbacks(self) -> None:
        control, recording = self.control, self.recording
        self.create_service(Trigger, '~/reset', self.locked(control.on_reset))
        self.create_service(SetBool, '~/pause', self.locked(control.on_pause))
        self.create_service(Trigger, '~/start_recording', self.locked(recording.on_start))
        self.create_service(Trigger, '~/stop_recording', self.locked(recording.on_stop))
        self._diag_timer = self.create_timer(1.0, self.locked(self._publish_diagnostics),
                                             clock=self.steady)
        self.add_on_set_parameters_callback(self.locked(control.on_set_parameters))
        self.add_post_set_parameters_callback(self.locked(control.after_set_parameters))

    def _topics_reason(self, topics: Sequence[str]) -> Optional[str]:
        # At run time only the twin's own topics, /diagnostics and those given at start.
        start = self.state.start_values
        own = list(tp.DEFAULT_RECORDED_TOPICS) + (['/clock'] if start['clock.publish'] else [])
        allowed = set(expand_topics(self, own + list(start['recording.topics'])))
        return topics_reason(self, topics, allowed)

    def _schedule(self) -> None:
        """Set the stepping period and (re)create the scheduler from the current rates."""
        twin = self.state
        period = 1.0 / twin.values['publish_rate_hz']
        twin.substeps = max(1, math.ceil(period / twin.values['physics.max_step_s'] - 1e-9))
        twin.period_ns = round(period * 1e9)
        rtf = twin.values['real_time_factor']
        twin.scheduler = core.RealTimeScheduler(period, rtf) if rtf > 0 else None
        twin.meter.reset()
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
        return self.get_clock().now().nanoseconds if self.state.use_sim_time \
            else time.time_ns()

    def _offer(self, kind: str, value: float) -> None:
        commands = self.state.commands
        if not commands.offer(kind, value, self._now_s()):
            self.get_logger().warning(f'{commands.last_rejection} '
                                      f'({commands.rejected} rejected so far)',
                                      throttle_duration_sec=1.0)

    # -- stepping ---------------------------------------------------------------
    def _on_tick(self) -> None:
        with self.state.lock:
            self._tick()
            self.live.flush_due()

    def _on_loop_error(self, exc: BaseException) -> None:
        self.state.failure = exc
        self.get_logger().fatal('stepping stopped by an error:\n' +
                                ''.join(traceback.format_exception(exc)).rstrip())

    def _tick(self) -> None:
        twin = self.state
        if self.shadow is not None:
            self.shadow.tick()
            self._publish_clock()
            return
        core.take_queued(self._command_subs, Float64, self._offer, qos.COMMAND.depth)
        now = self._now_s()
        self.joint_commands.take(twin.commands, twin.values['actuation.mode'], now,
                                 qos.COMMAND.depth)
        if twin.paused or twin.inactive or twin.sync.status != 'running':
            self._publish_clock()
            return
        force, velocity = twin.commands.current(now, float(twin.sync.y[X_SL]))
        command = self._command
        if (force, velocity) != (command.knob_force_n, command.sleeve_velocity_m_s):
            command = self._command = Command(knob_force_n=force, sleeve_velocity_m_s=velocity)
        # Steps until those due are taken or the wall-time budget is spent (at least
        # one); the lock is handed to a waiting executor callback between publish steps,
        # and between model steps when one publish step outlasts a period (_advance).
        sched = twin.scheduler
        due = -1 if sched is None else sched.due(now)   # -1: as many as the budget allows
        deadline = now + (FAST_BUDGET_S if sched is None else TICK_BUDGET * self._loop.period_s)
        taken, sync = 0, twin.sync
        while taken != due and (taken == 0 or self._now_s() < deadline):
            twin.lock.hand_off()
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
        twin.meter.add(now, twin.sim_ns * 1e-9)
        self._publish_clock()

    def _may_step(self, sched: Optional[core.RealTimeScheduler], sync: Synchronizer) -> bool:
        # Nothing changed under the tick (reset, pause, rates, stop) while it handed the
        # lock off: the tick's command and schedule still hold.
        twin = self.state
        return (sync is twin.sync and sync.status == 'running' and not twin.paused
                and not twin.inactive
                and sched is twin.scheduler and not self._loop.stopping)

    def _advance(self, command: Command) -> bool:
        """Step the model by one publish period and publish; False if cut short."""
        twin, recording = self.state, self.recording
        period_ns, substeps, sync, lock = twin.period_ns, twin.substeps, twin.sync, twin.lock
        dt = period_ns * 1e-9 / substeps
        active = recording.active
        # Between model steps only when this publish step outlasts a period.
        late_s, loop = self._now_s() + self._loop.period_s, self._loop
        for _ in range(substeps):
            if lock.waiting and self._now_s() > late_s and lock.hand_off():
                if twin.sync is not sync:
                    return False    # reset meanwhile: the rest is void
                active = recording.active
            if loop.stopping:
                return False        # the twin stops: so does a long publish step
            if active:
                recording.note_step(twin.model_epoch_ns * 1e-9 + sync.t, dt,
                                    command.knob_force_n, command.sleeve_velocity_m_s)
            result = sync.step(dt, command)
            for event in result.events:
                self.get_logger().debug(
                    f'{event.time_s:.6f} s: {event.from_phase.public_name} -> '
                    f'{event.to_phase.public_name} ({event.reason})')
                self._publish_phase(event.to_phase)
            for report in result.reports:   # two shifts may end within one step
                self._publish_report(report)
            if result.status != 'running':
                self.get_logger().error(f'model failed: {result.message}; call ~/reset')
                break
        twin.sim_ns += period_ns
        # Published as exact CDR bytes (io.cdr): 2-3 us to encode, against some 50 us for
        # rclpy's conversion of a JointState; the session records the same bytes.
        data = encode_joints(twin.stamp_ns, result.state, result.forces, twin.sensors)
        self.pub_joints.publish(data)
        if active:
            recording.note_joints(data)
        return True

    def _publish_clock(self) -> None:
        if self.pub_clock is not None:
            self.pub_clock.publish(ClockMsg(clock=stamp(self.state.sim_ns)))

    def _publish_phase(self, phase: Phase) -> None:
        self.pub_phase.publish(String(data=phase.public_name))
        self.recording.note_phase(phase.public_name)

    def _publish_report(self, report: dict, peak_temperature_k: Optional[float] = None) -> None:
        twin = self.state
        self.health.note(report, peak_temperature_k)
        twin.shifts += 1
        report = twin_session.with_start_stamp(report, twin.stamp_offset_ns + twin.model_epoch_ns)
        summary = report_summary(report)
        twin.last_report_summary = summary
        level = qos.outcome_level(report.get('outcome', ''))
        items = report_items(report)
        name, fqn = f'{twin.fqn}/shift', twin.fqn
        self.pub_report.publish(DiagnosticStatus(
            level=level, name=name, message=summary, hardware_id=fqn,
            values=[KeyValue(key=k, value=v) for k, v in items]))
        self.recording.note_report(level, name, summary, fqn, items)
        self.get_logger().info(f'shift {twin.shifts}: {summary}')

    def _publish_diagnostics(self) -> None:
        array = self.control.diagnostics()
        self.health.add_status(array)
        if self.shadow is not None:
            self.shadow.add_status(array)
        self.pub_diag.publish(self.live.with_status(array))

    def close(self) -> None:
        """Stop stepping and recording (finish the file); call before destroying the node."""
        self._loop.stop()
        self.live.stop()
        self.health.flush()
        with self.state.lock:
            self.recording.stop()

    def destroy_node(self) -> None:
        """Stop stepping, then destroy the node (a recording is finished by close())."""
        self._loop.stop()
        for _, sub in self._command_subs:
            sub.destroy_when_not_in_use()
        self.joint_commands.destroy()
        if self.shadow is not None:
            self.shadow.destroy()
        super().destroy_node()
