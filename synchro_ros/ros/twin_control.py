"""
The executor-thread side of ``synchro_twin``: services, parameters and diagnostics.

:class:`TwinControl` works on the twin's :class:`~synchro_ros.ros.twin_state.TwinState`
through the collaborators it is given; the node registers its callbacks wrapped in the
state's lock, so they never run while the stepping thread is inside a tick.
"""

import math
from typing import Callable, List, Optional, Sequence

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.parameter import Parameter
from std_srvs.srv import SetBool, Trigger
from synchro_ros.errors import ConfigError, SynchroError
from synchro_ros.model import Phase
from synchro_ros.ros import twin_params as tp
from synchro_ros.ros.twin_recording import TwinRecording
from synchro_ros.ros.twin_state import new_model, TwinState

RATE_PARAMS = frozenset({'publish_rate_hz', 'physics.max_step_s', 'real_time_factor'})
COMMAND_PARAMS = frozenset({'command_timeout_s', 'command.max_knob_force_n',
                            'command.position_gain_1_s', 'model.sleeve.travel_m',
                            'command.max_sleeve_velocity_m_s'})


def stamp(ns: int) -> Time:
    """Return a ``builtin_interfaces/Time`` of ``ns`` nanoseconds."""
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class TwinControl:
    """
    Reset and pause, parameter changes and ``/diagnostics`` of one twin.

    :param state: the twin's shared state.
    :param recording: the twin's recording (notes resets, gives its status).
    :param publish_phase: publishes (and records) the phase in force.
    :param reschedule: applies the rates in force to the stepping.
    :param now_s: the steady clock of the stepping [s].
    :param check_topics: the reason a run-time ``recording.topics`` is refused, or None.
    :param logger: the node's logger.
    """

    def __init__(self, state: TwinState, recording: TwinRecording,
                 publish_phase: Callable[[Phase], None], reschedule: Callable[[], None],
                 now_s: Callable[[], float],
                 check_topics: Callable[[Sequence[str]], Optional[str]],
                 logger: RcutilsLogger) -> None:
        self._twin = state
        self._recording = recording
        self._publish_phase = publish_phase
        self._reschedule = reschedule
        self._now_s = now_s
        self._check_topics = check_topics
        self._logger = logger

    # -- services ---------------------------------------------------------------
    def reset(self) -> str:
        """
        Return to neutral with the configured initial speeds and model parameters.

        Takes the twin's lock: callable from any thread.

        :return: a one-line description of the new state.
        :raises ConfigError: if the parameters in force cannot build a model.
        """
        twin = self._twin
        with twin.lock:
            twin.rebuild()
            self._recording.note_config()
            self._publish_phase(twin.sync.phase)
            return (f'reset to neutral: input {twin.initial.input_speed_rad_s:g} rad/s, '
                    f'output {twin.initial.output_speed_rad_s:g} rad/s')

    def on_reset(self, request: Trigger.Request, response: Trigger.Response
                 ) -> Trigger.Response:
        """Serve ``~/reset``."""
        try:
            response.message = self.reset()
            response.success = True
            self._logger.info(response.message)
        except SynchroError as err:
            response.success, response.message = False, str(err)
        return response

    def on_pause(self, request: SetBool.Request, response: SetBool.Response
                 ) -> SetBool.Response:
        """Serve ``~/pause``: true pauses, false resumes without catching up."""
        twin = self._twin
        if twin.paused and not request.data and twin.scheduler is not None:
            twin.scheduler.start(self._now_s())  # no catch-up for the paused time
        twin.paused = bool(request.data)
        twin.meter.reset()
        response.success = True
        response.message = f'{"paused" if twin.paused else "running"} at simulated ' \
                           f't = {twin.sync.t:.6f} s'
        return response

    # -- parameters ---------------------------------------------------------------
    def on_set_parameters(self, params: List[Parameter]) -> SetParametersResult:
        """Refuse, with a reason, a change that is invalid or that a peer may not make."""
        twin = self._twin
        candidate = dict(twin.values)
        for p in params:
            reason = self._reason(p.name, p.value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            if p.name in candidate:
                candidate[p.name] = p.value
        if any(p.name in tp.MODEL_SPECS or p.name.startswith(('initial.', 'mesh_', 'seed',
                                                              'actuation.'))
               for p in params):
            try:
                for values in tp.each_table_alone(candidate, [p.name for p in params]):
                    new_model(values)
            except ConfigError as err:
                return SetParametersResult(successful=False,
                                           reason=str(err).removeprefix('parameter '))
        return SetParametersResult(successful=True)

    def _reason(self, name: str, value: object) -> str:
        """Return why one run-time change is refused, empty if it is not."""
        if name == 'use_sim_time':
            if value != self._twin.use_sim_time:
                return ('use_sim_time is read-only after start (a peer publishing /clock '
                        'would set the session log times)')
            return ''
        if name not in tp.NODE_PARAM_BY_NAME:
            return ''
        reason = tp.check_node_value(name, value) or \
            tp.run_time_reason(name, value, self._twin.start_values)
        if not reason and name == 'recording.topics':
            reason = self._check_topics(value)
        return reason or ''

    def after_set_parameters(self, params: List[Parameter]) -> None:
        """Apply accepted changes: rates and command limits at once, the model at reset."""
        twin = self._twin
        names = set()
        for p in params:
            if p.name == 'use_sim_time':
                twin.use_sim_time = bool(p.value)
            if p.name in twin.values:
                twin.values[p.name] = p.value
                names.add(p.name)
        if names & RATE_PARAMS:
            self._reschedule()
        if names & COMMAND_PARAMS:
            twin.apply_command_limits()
        reset_names = {n for n in names if n in tp.MODEL_SPECS or
                       tp.NODE_PARAM_BY_NAME.get(n, tp.NODE_PARAMS[0]).applies == tp.RESET}
        if reset_names:
            twin.pending_reset = True
            self._logger.info(f'{", ".join(sorted(reset_names))} changed; applies at '
                              'the next ~/reset')

    # -- diagnostics ------------------------------------------------------------
    def diagnostics(self) -> DiagnosticArray:
        """
        Return the ``/diagnostics`` array: ``<node>: model`` and ``<node>: recording``.

        Names follow ROS usage (``<node name>: <component>``); the ``hardware_id`` of both
        is the twin's fully qualified node name, which tells twins in namespaces apart.
        """
        twin = self._twin
        rtf = twin.meter.factor()
        target = twin.values['real_time_factor']
        sched = twin.scheduler
        level, message = DiagnosticStatus.OK, twin.sync.phase.public_name
        if twin.sync.status != 'running':
            level, message = DiagnosticStatus.ERROR, f'model failed: {twin.sync.message}'
        elif twin.paused:
            message += ' (paused)'
        elif target > 0 and math.isfinite(rtf) and abs(rtf / target - 1.0) > 0.05:
            level, message = DiagnosticStatus.WARN, f'{message}; behind real time ({rtf:.3f})'
        values = {
            'phase': twin.sync.phase.public_name,
            'model_time_s': f'{twin.sync.t:.6f}',
            'sim_time_s': f'{twin.sim_ns * 1e-9:.6f}',
            'real_time_factor': f'{target:g}',
            'real_time_factor_achieved': f'{rtf:.4f}',
            'step_overruns': str(sched.overruns if sched else 0),
            'dropped_steps': str(sched.dropped_steps if sched else 0),
            'commands_received': str(twin.commands.received),
            'commands_rejected': str(twin.commands.rejected),
            'command_timeouts': str(twin.commands.timeouts),
            'clock_jumps_ignored': str(twin.log_clock.jumps_ignored if twin.log_clock else 0),
            'knob_force_n': repr(twin.commands.knob_force_n),
            'sleeve_velocity_m_s': repr(twin.commands.sleeve_velocity_m_s),
            'paused': 'true' if twin.paused else 'false',
            'shifts': str(twin.shifts),
            'last_shift': twin.last_report_summary,
            'pending_reset': 'true' if twin.pending_reset else 'false',
            'recording': self._recording.state,
        }
        status = DiagnosticStatus(level=level, name=twin.status_name('model'), message=message,
                                  hardware_id=twin.hardware_id,
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
        recording = self._recording.diagnostic_status(twin.status_name('recording'))
        array = DiagnosticArray(status=[status, recording])
        array.header.stamp = stamp(twin.stamp_ns)
        return array
