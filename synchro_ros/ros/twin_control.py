"""
The executor-thread side of ``synchro_twin``: services, parameters and diagnostics.

``TwinControl`` is a mixin of :class:`synchro_ros.ros.twin_node.TwinNode`; the node
registers these callbacks wrapped in its lock (``TwinNode.locked``), so they never run
while the stepping thread is inside a tick.
"""

import math
from typing import List

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
import rclpy
from std_srvs.srv import SetBool, Trigger
from synchro_ros.errors import ConfigError, SynchroError
from synchro_ros.model import Synchronizer
from synchro_ros.ros import twin_params as tp


def stamp(ns: int) -> Time:
    """Return a ``builtin_interfaces/Time`` of ``ns`` nanoseconds."""
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class TwinControl:
    """Mixin of ``TwinNode``: reset and pause, parameter changes, ``/diagnostics``."""

    # -- services ---------------------------------------------------------------
    def reset(self) -> str:
        """
        Return to neutral with the configured initial speeds and model parameters.

        Takes the twin's lock: callable from any thread.

        :return: a one-line description of the new state.
        :raises ConfigError: if the parameters in force cannot build a model.
        """
        with self.lock:
            self.model_params, self.initial = tp.build_model(self.values)
            self.sync = self._new_model()
            self.model_epoch_ns = self.sim_ns
            self.commands.clear()
            self.pending_reset = False
            self.recording.note_config()
            self._publish_phase(self.sync.phase)
            return (f'reset to neutral: input {self.initial.input_speed_rad_s:g} rad/s, '
                    f'output {self.initial.output_speed_rad_s:g} rad/s')

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        try:
            response.message = self.reset()
            response.success = True
            self.get_logger().info(response.message)
        except SynchroError as err:
            response.success, response.message = False, str(err)
        return response

    def _on_pause(self, request: SetBool.Request, response: SetBool.Response
                  ) -> SetBool.Response:
        if self.paused and not request.data and self.scheduler is not None:
            self.scheduler.start(self._now_s())  # no catch-up for the paused time
        self.paused = bool(request.data)
        self.meter.reset()
        response.success = True
        response.message = f'{"paused" if self.paused else "running"} at simulated ' \
                           f't = {self.sync.t:.6f} s'
        return response

    # -- parameters ---------------------------------------------------------------
    def _on_set_parameters(self, params: List[rclpy.parameter.Parameter]) -> SetParametersResult:
        candidate = dict(self.values)
        for p in params:
            if p.name in tp.NODE_PARAM_BY_NAME:
                reason = tp.check_node_value(p.name, p.value)
                if reason:
                    return SetParametersResult(successful=False, reason=reason)
            if p.name in candidate:
                candidate[p.name] = p.value
        if any(p.name in tp.MODEL_SPECS or p.name.startswith(('initial.', 'mesh_', 'seed',
                                                              'actuation.'))
               for p in params):
            try:
                model_params, initial = tp.build_model(candidate)
                mesh = candidate['mesh_angle_rad']
                Synchronizer(model_params, initial, None if math.isnan(mesh) else mesh,
                             candidate['seed'], candidate['actuation.mode'])
            except ConfigError as err:
                return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params: List[rclpy.parameter.Parameter]) -> None:
        names = set()
        for p in params:
            if p.name == 'use_sim_time':
                self._use_sim_time = bool(p.value)
            if p.name in self.values:
                self.values[p.name] = p.value
                names.add(p.name)
        if names & {'publish_rate_hz', 'physics.max_step_s', 'real_time_factor'}:
            self._schedule()
        if names & {'command_timeout_s', 'command.max_knob_force_n',
                    'command.max_sleeve_velocity_m_s'}:
            self._apply_command_limits()
        reset_names = {n for n in names if n in tp.MODEL_SPECS or
                       tp.NODE_PARAM_BY_NAME.get(n, tp.NODE_PARAMS[0]).applies == tp.RESET}
        if reset_names:
            self.pending_reset = True
            self.get_logger().info(f'{", ".join(sorted(reset_names))} changed; applies at '
                                   'the next ~/reset')

    # -- diagnostics ------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        fqn = self.get_fully_qualified_name()
        rtf = self.meter.factor()
        target = self.values['real_time_factor']
        sched = self.scheduler
        level, message = DiagnosticStatus.OK, self.sync.phase.public_name
        if self.sync.status != 'running':
            level, message = DiagnosticStatus.ERROR, f'model failed: {self.sync.message}'
        elif self.paused:
            message += ' (paused)'
        elif target > 0 and math.isfinite(rtf) and abs(rtf / target - 1.0) > 0.05:
            level, message = DiagnosticStatus.WARN, f'{message}; behind real time ({rtf:.3f})'
        values = {
            'phase': self.sync.phase.public_name,
            'model_time_s': f'{self.sync.t:.6f}',
            'sim_time_s': f'{self.sim_ns * 1e-9:.6f}',
            'real_time_factor': f'{target:g}',
            'real_time_factor_achieved': f'{rtf:.4f}',
            'step_overruns': str(sched.overruns if sched else 0),
            'dropped_steps': str(sched.dropped_steps if sched else 0),
            'commands_received': str(self.commands.received),
            'commands_rejected': str(self.commands.rejected),
            'command_timeouts': str(self.commands.timeouts),
            'clock_jumps_ignored': str(self.log_clock.jumps_ignored),
            'knob_force_n': repr(self.commands.knob_force_n),
            'sleeve_velocity_m_s': repr(self.commands.sleeve_velocity_m_s),
            'paused': 'true' if self.paused else 'false',
            'shifts': str(self.shifts),
            'last_shift': self.last_report_summary,
            'pending_reset': 'true' if self.pending_reset else 'false',
            'recording': self.recording.state,
        }
        twin = DiagnosticStatus(level=level, name=fqn, message=message, hardware_id=fqn,
                                values=[KeyValue(key=k, value=v) for k, v in values.items()])
        recording = self.recording.diagnostic_status(f'{fqn}/recording')
        array = DiagnosticArray(status=[twin, recording])
        array.header.stamp = stamp(self.sim_ns)
        self.pub_diag.publish(array)
