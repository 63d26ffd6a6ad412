"""
``synchro_gearbox``: the layshaft gearbox model stepped in real time on the ROS graph.

The same stepping as ``synchro_twin`` (``twin_core.StepLoop`` on a steady-clock grid,
``RealTimeScheduler`` counting the whole steps due, never integrating a wall-clock
interval), one model step per publish period.  ``gear_request``, ``lever_force`` and
``clutch`` are taken by the stepping thread at each tick; the executor serves the
services and ``/diagnostics`` under the node's lock.  Topics, QoS, services and
parameters: docs/interfaces.md.
"""

import math
import time
import traceback
from typing import Any, List

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.type_support import check_is_valid_msg_type
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger
from synchro_ros.errors import ConfigError
from synchro_ros.io import cdr, gearbox_twin_session as gs
from synchro_ros.io.gearbox_config import load_gearbox_preset
from synchro_ros.io.session_writer import session_metadata
from synchro_ros.io.twin_session import report_items
from synchro_ros.model.gearbox import Gearbox, GearboxInputs
from synchro_ros.model.gearbox_actuator import ShiftActuator
from synchro_ros.model.simulate import warm_up
from synchro_ros.ros import gearbox_twin_params as gp
from synchro_ros.ros import qos
from synchro_ros.ros import twin_core as core
from synchro_ros.ros.gearbox_recording import GearboxRecording
from synchro_ros.ros.gearbox_requests import GearboxRequests
from synchro_ros.ros.twin_guard import HandOffLock

FAST_PERIOD_S, FAST_BUDGET_S = 0.005, 0.004   # real_time_factor 0: tick and its budget
TICK_BUDGET = 0.8                             # wall time stepping per tick / period


class GearboxNode(Node):
    """
    The live gearbox: steps the model, takes requests, publishes what it does.

    :raises ConfigError: for an invalid parameter or preset (naming it and its range).
    """

    def __init__(self, node_name: str = 'synchro_gearbox', **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.values = _declare(self)
        v = self.values
        self.preset = load_gearbox_preset(v['gearbox.preset'])
        self.params = self.preset.params
        try:
            self.gear0 = gs.parse_gear(v['initial.gear'], self.params.n_gears)
        except ConfigError as err:
            raise ConfigError(f'initial.gear: {err}') from None
        speed = v['initial.output_speed_rad_s']
        self.output_speed0 = self.preset.output_speed_rad_s if math.isnan(speed) else speed
        self.actuator_params = gp.actuator_params(v, self.preset.plan)
        self.lock = HandOffLock()
        self.fqn = self.get_fully_qualified_name()
        self.requests = GearboxRequests(v['command.max_lever_force_n'], v['command_timeout_s'])
        self.period_ns = round(1e9 / v['publish_rate_hz'])
        rtf = v['real_time_factor']
        self.scheduler = core.RealTimeScheduler(self.period_ns * 1e-9, rtf) if rtf > 0 else None
        self.meter = core.RateMeter()
        self.sim_ns, self.shifts, self.failure = 0, 0, None
        self.last_shift, self.last_gear = '', None
        self.encoder = cdr.JointStateEncoder(gs.joint_names(self.params))
        self._build()
        self.recording = GearboxRecording(self, v, self._metadata, lambda: self.sim_ns)
        self._make_endpoints()
        self._loop = core.StepLoop(self._on_tick, self.period_ns * 1e-9 if rtf > 0 else
                                   FAST_PERIOD_S, self._on_error, name=f'step {self.fqn}')
        self._started = False

    # -- model -------------------------------------------------------------------
    def _build(self) -> None:
        v = self.values
        mesh = None if math.isnan(v['mesh_angle_rad']) else v['mesh_angle_rad']
        self.box = Gearbox(self.params, self.output_speed0, gear=self.gear0, seed=v['seed'],
                           mesh_angle_rad=mesh)
        self.actuator = ShiftActuator(self.actuator_params)
        self.epoch_ns = self.sim_ns
        self.config = gs.encode_config(self.params, self.preset.name, self.gear0,
                                       self.output_speed0, v['seed'], mesh,
                                       self.epoch_ns * 1e-9)

    def _metadata(self) -> dict:
        v = self.values
        return session_metadata(
            self.params.to_mapping(), {'initial.output_speed_rad_s': self.output_speed0,
                                       'initial.gear': v['initial.gear']},
            {'mesh_angle_rad': None if math.isnan(v['mesh_angle_rad'])
             else v['mesh_angle_rad'], 'seed': v['seed']},
            extra={'mode': 'gearbox', 'node': self.fqn, 'preset': self.preset.name,
                   'publish_rate_hz': v['publish_rate_hz'],
                   'real_time_factor': v['real_time_factor'],
                   'command_fields': list(gs.COMMAND_FIELDS),
                   'joint_names': list(gs.joint_names(self.params))})

    # -- construction --------------------------------------------------------------
    def _make_endpoints(self) -> None:
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        self.pub_joints = self.create_publisher(JointState, 'joint_states', qos.STREAM,
                                                event_callbacks=quiet)
        self.pub_gear = self.create_publisher(String, 'gear', qos.LATCHED,
                                              event_callbacks=quiet)
        self.pub_report = self.create_publisher(DiagnosticStatus, 'shift_report', qos.LATCHED,
                                                event_callbacks=quiet)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', qos.DIAGNOSTICS,
                                              event_callbacks=quiet)
        # Taken by the stepping thread at each tick (no executor wake-up per message).
        for msg_type in (String, Vector3, Float64):
            check_is_valid_msg_type(msg_type)
        with self.handle:
            self._subs = [(kind, msg_type, _rclpy.Subscription(
                self.handle, msg_type, topic, profile.get_c_qos_profile()))
                for kind, msg_type, topic, profile in (
                    ('gear', String, 'gear_request', qos.RELIABLE_COMMAND),
                    ('lever', Vector3, 'lever_force', qos.COMMAND),
                    ('clutch', Float64, 'clutch', qos.RELIABLE_COMMAND))]
        self.create_service(Trigger, '~/reset', self._locked(self._on_reset))
        self.create_service(Trigger, '~/start_recording', self._locked(self._on_start_rec))
        self.create_service(Trigger, '~/stop_recording', self._locked(self.recording.on_stop))
        self.create_timer(1.0, self._locked(self._publish_diagnostics),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _locked(self, callback: Any) -> Any:
        def run(*args: Any) -> Any:
            with self.lock:
                return callback(*args)
        return run

    def start(self) -> None:
        """Publish the gear, start recording if enabled, load the kernel, start stepping."""
        if self._started:
            return
        self._started = True
        v = self.values
        self._publish_gear(self.box.gear_label)
        self.get_logger().info(
            f'{self.preset.name} gearbox ({self.params.n_gears} gears) at '
            f'{v["publish_rate_hz"]:g} Hz, real-time factor {v["real_time_factor"]:g}, '
            f'in {self.box.gear_label} at {self.output_speed0:g} rad/s')
        if v['recording.enabled']:
            with self.lock:
                self.recording.start(self.config, self.box.gear_label)
        warm_up()
        self._loop.start()

    # -- services ----------------------------------------------------------------
    def _on_reset(self, request: Any, response: Trigger.Response) -> Trigger.Response:
        self._build()
        self.requests.clear()
        self.recording.note_config(self.config)
        if self.scheduler is not None:
            self.scheduler.start(time.monotonic())
        self.meter.reset()
        self._publish_gear(self.box.gear_label)
        response.success, response.message = True, f'reset: in {self.box.gear_label} at ' \
            f'{self.output_speed0:g} rad/s output speed'
        return response

    def _on_start_rec(self, request: Any, response: Trigger.Response) -> Trigger.Response:
        response.message = self.recording.start(self.config, self.box.gear_label)
        response.success = self.recording.state == 'recording'
        return response

    # -- requests ----------------------------------------------------------------
    def _take_requests(self, now: float) -> None:
        req, log = self.requests, self.get_logger()
        for kind, msg_type, sub in self._subs:
            with sub:
                for _ in range(qos.COMMAND.depth):
                    taken = sub.take_message(msg_type, False)
                    if taken is None:
                        break
                    msg = taken[0]
                    if kind == 'gear':
                        reason, ok = req.gear(msg.data, self.box, self.actuator)
                        if ok:
                            log.info(reason)
                            reason = None
                    elif kind == 'lever':
                        reason = req.lever(msg.x, msg.y, msg.z, now)
                    else:
                        reason = req.clutch_pedal(msg.data)
                    if reason:
                        log.warning(f'{reason} ({req.rejected_total} refused so far)',
                                    throttle_duration_sec=1.0)

    # -- stepping ----------------------------------------------------------------
    def _on_error(self, exc: BaseException) -> None:
        self.failure = exc
        self.get_logger().fatal('stepping stopped by an error:\n' +
                                ''.join(traceback.format_exception(exc)).rstrip())

    def _on_tick(self) -> None:
        with self.lock:
            now = time.monotonic()
            self._take_requests(now)
            sched = self.scheduler
            due = -1 if sched is None else sched.due(now)
            deadline = now + (FAST_BUDGET_S if sched is None else
                              TICK_BUDGET * self._loop.period_s)
            taken = 0
            while taken != due and (taken == 0 or time.monotonic() < deadline):
                self.lock.hand_off()
                if self.box.status != 'running' or self._loop.stopping:
                    break
                self._step(now)
                taken += 1
            if sched is not None and 0 <= taken < due:
                sched.give_back(due - taken)
            self.meter.add(now, self.sim_ns * 1e-9)

    def _step(self, now: float) -> None:
        box, act = self.box, self.actuator
        force, select, clutch = act.inputs(box)
        lever_x, lever_y = self.requests.current_lever(now)
        inputs = (force + lever_x, select + lever_y, min(clutch, self.requests.clutch), 0.0)
        dt = self.period_ns * 1e-9
        self.recording.note_step(self.sim_ns * 1e-9, dt, inputs)
        result = box.step(dt, GearboxInputs(*inputs))
        self.sim_ns += self.period_ns
        reports = list(result.reports)
        for outcome, to_gear in act.advance(box, result.reports):
            self.recording.note_close(self.sim_ns * 1e-9, outcome, to_gear)
            report = box.close_shift(outcome)
            if report is not None:
                report['to_gear'] = to_gear
                reports.append(report)
        data = self.encoder.encode(self.sim_ns, *gs.joint_arrays(box))
        self.pub_joints.publish(data)
        self.recording.note_joints(data)
        label = self._label()
        if label != self.last_gear:
            self._publish_gear(label)
        for report in reports:
            self._publish_report(report)
        if result.status != 'running':
            self.get_logger().error(f'model failed: {result.message}; call ~/reset')

    def _label(self) -> str:
        # A requested shift is 'shifting' from the request until the gear (or neutral) is
        # reached, also while the clutch opens and across neutral on the way.
        return 'shifting' if self.actuator.busy else self.box.gear_label

    def _publish_gear(self, label: str) -> None:
        self.last_gear = label
        self.pub_gear.publish(String(data=label))
        self.recording.note_gear(label)

    def _publish_report(self, report: dict) -> None:
        self.shifts += 1
        summary = shift_summary(report)
        self.last_shift = summary
        level = qos.outcome_level(str(report.get('outcome', '')))
        items = report_items(report)
        name = f'{self.fqn}/shift'
        self.pub_report.publish(DiagnosticStatus(
            level=level, name=name, message=summary, hardware_id=self.fqn,
            values=[KeyValue(key=k, value=val) for k, val in items]))
        self.recording.note_report(level[0], name, summary, self.fqn, items)
        self.get_logger().info(f'shift {self.shifts}: {summary}')

    def _publish_diagnostics(self) -> None:
        self.pub_diag.publish(DiagnosticArray(status=self.diagnostics()))

    def diagnostics(self) -> List[DiagnosticStatus]:
        """Return ``<node>: model`` (gear, rates, requests, refusals) and ``<node>: recording``."""
        box, req, sched = self.box, self.requests, self.scheduler
        rtf, target = self.meter.factor(), self.values['real_time_factor']
        level, message = DiagnosticStatus.OK, f'gear {box.gear_label} ({box.phase})'
        if box.status != 'running':
            level, message = DiagnosticStatus.ERROR, f'model failed: {box.message}'
        elif target > 0 and math.isfinite(rtf) and abs(rtf / target - 1.0) > 0.05:
            level, message = DiagnosticStatus.WARN, f'{message}; behind real time ({rtf:.3f})'
        values = {'gear': box.gear_label, 'phase': box.phase,
                  'actuator_stage': self.actuator.stage,
                  'sim_time_s': f'{self.sim_ns * 1e-9:.6f}',
                  'real_time_factor': f'{target:g}',
                  'real_time_factor_achieved': f'{rtf:.4f}',
                  'step_overruns': str(sched.overruns if sched else 0),
                  'dropped_steps': str(sched.dropped_steps if sched else 0),
                  'requests_received': str(req.received),
                  'requests_rejected': str(req.rejected_total),
                  **{f'rejected.{k}': str(n) for k, n in req.rejected.items()},
                  'last_rejection': req.last_rejection,
                  'lever_timeouts': str(req.lever_timeouts),
                  'clutch': repr(req.clutch), 'shifts': str(self.shifts),
                  'last_shift': self.last_shift, 'recording': self.recording.state}
        model = DiagnosticStatus(level=level, name=f'{self.get_name()}: model',
                                 message=message, hardware_id=self.fqn,
                                 values=[KeyValue(key=k, value=v) for k, v in values.items()])
        return [model, self.recording.diagnostic_status(f'{self.get_name()}: recording',
                                                        self.fqn)]

    def close(self) -> None:
        """Stop stepping and finish a recording; call before destroying the node."""
        self._loop.stop()
        with self.lock:
            self.recording.stop()

    def destroy_node(self) -> None:
        """Stop stepping, then destroy the node."""
        self._loop.stop()
        for _, _, sub in self._subs:
            sub.destroy_when_not_in_use()
        super().destroy_node()


def _num(report: dict, key: str, fmt: str) -> str:
    value = report.get(key)
    return format(value, fmt) if isinstance(value, (int, float)) else '-'


def shift_summary(report: dict) -> str:
    """Return e.g. ``2 -> 3: engaged, 0.061 s (sync 0.007 s, peak sleeve force 429 N)``."""
    gears = ' -> '.join('N' if report.get(k) is None else str(report[k])
                        for k in ('from_gear', 'to_gear'))
    outcome = report.get('outcome', 'unknown')
    text = f'{gears}: {outcome}, {_num(report, "total_shift_time_s", ".3f")} s'
    if outcome in ('engaged', 'clash'):
        text += (f' (sync {_num(report, "sync_time_s", ".3f")} s, peak sleeve force '
                 f'{_num(report, "peak_sleeve_force_n", ".0f")} N)')
    return text


def _declare(node: Node) -> dict:
    """Declare every parameter read-only; return the values, checked."""
    overrides = getattr(node, '_parameter_overrides', {})
    values = {}
    for p in gp.GEARBOX_PARAMS:
        given = overrides.get(p.name)
        if given is not None and isinstance(given.value, int) and \
                not isinstance(given.value, bool) and isinstance(p.default, (float, str)):
            # 1000 for a double, 3 for initial.gear: what everybody writes.
            overrides[p.name] = Parameter(p.name, value=type(p.default)(given.value))
        desc = ParameterDescriptor(name=p.name, description=f'{p.description} '
                                   f'({p.unit}; applies {p.applies})', read_only=True)
        try:
            values[p.name] = node.declare_parameter(p.name, p.default, desc).value
        except InvalidParameterTypeException:
            raise ConfigError(f'parameter {p.name} = {given.value!r} has the wrong type: '
                              f'expected {type(p.default).__name__}') from None
    gp.check_all(values)
    return values
