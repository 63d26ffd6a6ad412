"""
Record sessions inside ``synchro_twin``.

The ``recording.*`` parameters and the ``~/start_recording`` / ``~/stop_recording``
services around :class:`~synchro_ros.ros.session_recorder.SessionRecorder`.

A recording error never stops the twin: it shows as ERROR in ``/diagnostics`` and in
the service response.
"""

import functools
from typing import Any, Callable, Optional

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from std_srvs.srv import Trigger
from synchro_ros.errors import ConfigError
from synchro_ros.io import cdr, health, topic_qos, twin_session
from synchro_ros.io.session_writer import session_metadata, WriterConfig
from synchro_ros.ros import twin_params as tp
from synchro_ros.ros.session_recorder import SessionRecorder
from synchro_ros.ros.twin_state import scenario, TwinState


def _guarded(note: Callable) -> Callable:
    """Wrap a ``note_*`` method (called from the tick): any error fails the recording."""
    @functools.wraps(note)
    def run(self: 'TwinRecording', *args: Any) -> None:
        try:
            note(self, *args)
        except Exception as err:  # noqa: B902 - the tick must never see it
            self._fail(err)
    return run


class TwinRecording:
    """
    Record the twin's session into ``recording.directory``.

    :param node: the node that owns the recorder's subscriptions and timers, resolves
        topic names and logs.
    :param state: the twin's shared state (parameter values, model, simulated time).
    :param sim_time_ns: source of the log time [ns].
    """

    def __init__(self, node: Node, state: TwinState, sim_time_ns: Callable[[], int]) -> None:
        self._node = node
        self._twin = state
        self._sim_time_ns = sim_time_ns
        self._recorder: Optional[SessionRecorder] = None
        self._run: Optional[tuple] = None   # (dt, knob, velocity), next step's start time
        self._own: dict = {}                # own topic kind -> absolute topic recorded
        self._error = ''
        self._config_topic = twin_session.config_topic(state.fqn)
        self._command_topic = twin_session.command_topic(state.fqn)
        self._health_topic = twin_session.health_topic(state.fqn)
        self.health_source: Optional[Callable[[], dict]] = None   # the ledger, if kept

    @property
    def state(self) -> str:
        """Return ``off`` (never started), ``idle``, ``recording`` or ``failed``."""
        if self._error:
            return 'failed'
        return self._recorder.state if self._recorder is not None else 'off'

    def metadata(self) -> dict:
        """Return the ``synchro_ros`` metadata record: what re-simulates the session."""
        twin, values = self._twin, self._twin.values
        return session_metadata(
            twin.model_params.to_mapping(),
            {'initial.input_speed_rad_s': twin.initial.input_speed_rad_s,
             'initial.output_speed_rad_s': twin.initial.output_speed_rad_s},
            {'mesh_angle_rad': scenario(values, twin.initial).mesh_angle_rad,
             'seed': values['seed']},
            extra={'preset': values['preset'],
                   'actuation.mode': values['actuation.mode'],
                   'publish_rate_hz': values['publish_rate_hz'],
                   'real_time_factor': values['real_time_factor'],
                   'node': twin.fqn,
                   'sensors': twin.sensor_params.to_mapping()})

    def start(self) -> str:
        """
        Start a session file (idempotent while recording); never raises.

        :return: the file path, or the error message (state ``failed``).
        """
        if self.active:
            return str(self._recorder.files[-1])
        values = self._twin.values
        self._error = ''
        try:
            reason = tp.directory_reason(values['recording.directory'],
                                         tp.recording_root(self._twin.start_values))
            if reason:
                raise ConfigError(reason)
            config = WriterConfig(directory=values['recording.directory'],
                                  compression=values['recording.compression'],
                                  max_loss_s=values['recording.max_loss_s'],
                                  bag_folder=values['recording.bag_folder'])
            wanted = {self._node.resolve_topic_name(t) for t in values['recording.topics']}
            # The twin's own publications go into the file straight from the tick, as the
            # exact CDR a subscriber receives (io.cdr); the rest comes through raw
            # subscriptions. This saves a DDS round trip and an executor wake-up per tick.
            self._own = {name: topic for name, topic in self._own_topics().items()
                         if topic in wanted}
            self._recorder = SessionRecorder(
                self._node, config, topics=sorted(wanted - set(self._own.values())),
                metadata={'synchro_ros': self.metadata()}, time_source_ns=self._sim_time_ns)
            path = self._recorder.start()
            self._add_own_channels()
        except Exception as err:  # noqa: B902 - any failure ends the recording, not the twin
            self._fail(err)
        return self._error or str(path)

    @property
    def active(self) -> bool:
        """Return True while a session file is being written."""
        return not self._error and self._recorder is not None and \
            self._recorder.state == 'recording'

    def _fail(self, err: BaseException) -> None:
        """Stop recording after an error: logged, ERROR in ``<node>: recording``."""
        text = str(err).strip().splitlines()
        self._error = f'recording failed: {text[0] if text else type(err).__name__}'
        self._node.get_logger().error(self._error)
        self._run = None
        if self._recorder is not None:
            try:
                self._recorder.stop()   # keep what was written, drop the subscriptions
            except Exception:  # noqa: B902 - already failed; the first error is reported
                pass

    @_guarded
    def note_config(self) -> None:
        """Write the model configuration in force (at start of recording and every reset)."""
        if not self.active:
            return
        twin = self._twin
        self._run = None      # the next step starts a new command record
        self._write(self._config_topic, twin_session.encode_config(
            twin.model_params, twin.initial,
            scenario(twin.values, twin.initial).mesh_angle_rad, twin.values['seed'],
            twin.values['actuation.mode'], twin.model_epoch_ns * 1e-9, twin.stamp_offset_ns,
            sensors=twin.sensor_params))

    @_guarded
    def note_step(self, t_start_s: float, dt_s: float, knob_force_n: float,
                  sleeve_velocity_m_s: float) -> None:
        """
        Note one model step as the model received it (for re-simulation).

        A record is written only when the command or the step changes (or after a
        reset): it holds until the next record (see ``twin_session``).

        :param t_start_s: simulated time at the start of the step [s].
        :param dt_s: the step [s].
        :param knob_force_n: knob force applied [N].
        :param sleeve_velocity_m_s: sleeve velocity applied [m/s].
        """
        if not self.active:
            return
        key = (dt_s, knob_force_n, sleeve_velocity_m_s)
        run = self._run
        if run is not None and run[0] == key and abs(run[1] - t_start_s) < 1e-9:
            self._run = (key, t_start_s + dt_s)
            return
        self._run = (key, t_start_s + dt_s)
        self._write(self._command_topic, twin_session.encode_command(
            t_start_s, dt_s, knob_force_n, sleeve_velocity_m_s))

    def _note_end(self) -> None:
        """Close the last command record (dt 0) before the file is finished."""
        if self.active and self._run is not None:
            self._write(self._command_topic, twin_session.encode_command(
                self._run[1], 0.0, 0.0, 0.0))
        self._run = None

    def _own_topics(self) -> dict:
        resolve = self._node.resolve_topic_name
        return {'joint_states': resolve('joint_states'), 'phase': resolve('phase'),
                'shift_report': resolve('shift_report')}

    @_guarded
    def note_joints(self, data: bytes) -> None:
        """Write the twin's joint_states message: the CDR bytes it published."""
        topic = self._own.get('joint_states')
        if topic:
            self._write(topic, data)

    @_guarded
    def note_phase(self, name: str) -> None:
        """Write the twin's phase message as it publishes it."""
        topic = self._own.get('phase')
        if topic and self.active:
            self._write(topic, cdr.encode_string(name))

    @_guarded
    def note_report(self, level: int, name: str, message: str, hardware_id: str,
                    items: list) -> None:
        """Write the twin's shift_report message as it publishes it."""
        topic = self._own.get('shift_report')
        if topic and self.active:
            level = level[0] if isinstance(level, bytes) else int(level)   # rclpy: b'\x00'
            self._write(topic, cdr.encode_diagnostic_status(level, name, message,
                                                            hardware_id, items))

    @_guarded
    def note_health(self, doc: dict) -> None:
        """Write the ring's health ledger (at start of recording and after every shift)."""
        if self.active and self.health_source is not None:
            self._write(self._health_topic, health.encode_message(doc))

    def _add_own_channels(self) -> None:
        """Register model_config, applied_command and the twin's own publications."""
        own_qos = {'joint_states': ('sensor_msgs/msg/JointState', topic_qos.STREAM_YAML),
                   'phase': ('std_msgs/msg/String', topic_qos.LATCHED_YAML),
                   'shift_report': ('diagnostic_msgs/msg/DiagnosticStatus',
                                    topic_qos.LATCHED_YAML)}
        for name, topic in self._own.items():
            self._recorder.add_own_channel(topic, *own_qos[name])
        # What a latched subscription would have received first: the phase in force.
        self.note_phase(self._twin.sync.phase.public_name)
        self._recorder.add_own_channel(self._config_topic, twin_session.CONFIG_TYPE,
                                       twin_session.CONFIG_QOS)
        self._recorder.add_own_channel(self._command_topic, twin_session.COMMAND_TYPE,
                                       twin_session.COMMAND_QOS)
        if self.health_source is not None:
            self._recorder.add_own_channel(self._health_topic, twin_session.CONFIG_TYPE,
                                           twin_session.CONFIG_QOS)
            self.note_health(self.health_source())
        # A model already under way cannot be rebuilt from its parameters: the session
        # re-simulates from the next reset then (or from here when nothing ran yet).
        if self._twin.sync.t == 0.0:
            self.note_config()

    def _write(self, topic: str, data: bytes) -> None:
        # A write error fails the recording (state 'failed', logged); the twin goes on.
        if self.active:
            try:
                self._recorder.write_own(topic, data, self._sim_time_ns())
            except Exception as err:  # noqa: B902 - the tick must never see it
                self._fail(err)

    def stop(self) -> str:
        """
        Finish the session file (idempotent); never raises.

        :return: the files written, space separated, or a reason.
        """
        if self._recorder is None:
            return 'not recording'
        if self._error:
            return self._error
        try:
            self._note_end()
            files = self._recorder.stop()
        except Exception as err:  # noqa: B902 - reported, the twin goes on
            self._fail(err)
            return self._error
        if self._recorder.state == 'failed':
            return f'recording failed: {self._recorder.error}'
        return ' '.join(str(f) for f in files)

    def diagnostic_status(self, name: str) -> DiagnosticStatus:
        """
        Return the recording status for ``/diagnostics``.

        :param name: the status name.
        :return: the recorder's status, ERROR when failed, ``off`` before any start.
        """
        if self._error:
            return DiagnosticStatus(level=DiagnosticStatus.ERROR, name=name, message=self._error,
                                    hardware_id=self._twin.hardware_id)
        if self._recorder is None:
            return DiagnosticStatus(level=DiagnosticStatus.OK, name=name, message='off',
                                    hardware_id=self._twin.hardware_id)
        return self._recorder.diagnostic_status(name)

    def on_start(self, request: Trigger.Request, response: Trigger.Response
                 ) -> Trigger.Response:
        """Serve ``~/start_recording``: the message names the file or the error."""
        response.message = self.start()
        response.success = self.state == 'recording'
        return response

    def on_stop(self, request: Trigger.Request, response: Trigger.Response
                ) -> Trigger.Response:
        """Serve ``~/stop_recording``: the message names the files or the reason."""
        was = self.state
        response.message = self.stop()
        response.success = was == 'recording' and self.state != 'failed'
        return response
