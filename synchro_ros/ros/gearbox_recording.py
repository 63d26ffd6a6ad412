"""
Record sessions inside ``synchro_gearbox``.

The node's own publications (``joint_states``, ``gear``, ``shift_report``) go into the
file from the stepping thread as the CDR bytes it publishes; the configuration, the
inputs of every step and the shifts the node ends itself go into the channels of
:mod:`synchro_ros.io.gearbox_twin_session`; other topics come through the recorder's
subscriptions.  Log times are the node's simulation time.  A recording error never
stops the gearbox: it shows as ERROR in ``/diagnostics`` and in the service response.
"""

from typing import Any, Callable, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from std_srvs.srv import Trigger
from synchro_ros.io import cdr, gearbox_twin_session as gs, topic_qos
from synchro_ros.io.session_writer import WriterConfig
from synchro_ros.ros.session_recorder import SessionRecorder

_OWN = {'joint_states': ('sensor_msgs/msg/JointState', topic_qos.STREAM_YAML),
        'gear': ('std_msgs/msg/String', topic_qos.LATCHED_YAML),
        'shift_report': ('diagnostic_msgs/msg/DiagnosticStatus', topic_qos.LATCHED_YAML)}
_STRING, _ARRAY = 'std_msgs/msg/String', 'std_msgs/msg/Float64MultiArray'


class GearboxRecording:
    """
    Record the live gearbox's session.

    :param node: owns the recorder's subscriptions, resolves names, logs.
    :param values: the node's parameter values (``recording.*``).
    :param metadata: returns the ``synchro_ros`` metadata record at start.
    :param sim_time_ns: the log time source [ns].
    """

    def __init__(self, node: Node, values: dict, metadata: Callable[[], dict],
                 sim_time_ns: Callable[[], int]) -> None:
        self._node, self._values, self._metadata = node, values, metadata
        self._now_ns = sim_time_ns
        self._recorder: Optional[SessionRecorder] = None
        self._own: dict = {}
        self._last: Optional[tuple] = None    # (inputs, dt), next step's start time
        self._error = ''
        fqn = node.get_fully_qualified_name()
        self._topics = {'config': gs.config_topic(fqn), 'command': gs.command_topic(fqn),
                        'close': gs.close_topic(fqn)}

    @property
    def state(self) -> str:
        """Return ``off``, ``idle``, ``recording`` or ``failed``."""
        if self._error:
            return 'failed'
        return self._recorder.state if self._recorder is not None else 'off'

    @property
    def active(self) -> bool:
        """Return True while a file is being written."""
        return not self._error and self._recorder is not None and \
            self._recorder.state == 'recording'

    def start(self, config: bytes, gear: str) -> str:
        """Start a file with the model configuration in force; return its path or the error."""
        if self.active:
            return str(self._recorder.files[-1])
        values, self._error = self._values, ''
        try:
            resolve = self._node.resolve_topic_name
            wanted = {resolve(t) for t in values['recording.topics']}
            self._own = {k: resolve(k) for k in _OWN if resolve(k) in wanted}
            self._recorder = SessionRecorder(
                self._node, WriterConfig(directory=values['recording.directory'],
                                         compression=values['recording.compression'],
                                         max_loss_s=values['recording.max_loss_s']),
                topics=sorted(wanted - set(self._own.values())),
                metadata={'synchro_ros': self._metadata()}, time_source_ns=self._now_ns)
            path = self._recorder.start()
            for kind, topic in self._own.items():
                self._recorder.add_own_channel(topic, *_OWN[kind])
            for kind, type_name in (('config', _STRING), ('command', _ARRAY),
                                    ('close', _STRING)):
                self._recorder.add_own_channel(self._topics[kind], type_name,
                                               topic_qos.LATCHED_YAML)
            self.note_gear(gear)
            self.note_config(config)
        except Exception as err:  # noqa: B902 - ends the recording, not the gearbox
            self._fail(err)
        return self._error or str(path)

    def _fail(self, err: BaseException) -> None:
        text = str(err).strip().splitlines()
        self._error = f'recording failed: {text[0] if text else type(err).__name__}'
        self._node.get_logger().error(self._error)
        if self._recorder is not None:
            try:
                self._recorder.stop()
            except Exception:  # noqa: B902 - the first error is the one reported
                pass

    def _write(self, topic: Optional[str], data: bytes) -> None:
        if topic and self.active:
            try:
                self._recorder.write_own(topic, data, self._now_ns())
            except Exception as err:  # noqa: B902 - the tick must never see it
                self._fail(err)

    def note_config(self, config: bytes) -> None:
        """Write the configuration of a fresh model (start of recording, reset)."""
        self._last = None
        self._write(self._topics['config'], config)

    def note_step(self, t_start_s: float, dt_s: float, inputs: Sequence[float]) -> None:
        """Note one model step's inputs; a record is written only when they change."""
        if not self.active:
            return
        key = (tuple(inputs), dt_s)
        last = self._last
        if last is not None and last[0] == key and abs(last[1] - t_start_s) < 1e-9:
            self._last = (key, t_start_s + dt_s)
            return
        self._last = (key, t_start_s + dt_s)
        self._write(self._topics['command'], gs.encode_command((t_start_s, dt_s, *inputs)))

    def note_close(self, t_s: float, outcome: str, to_gear: Optional[int]) -> None:
        """Note a shift the node ended after the step ending at ``t_s``."""
        self._write(self._topics['close'], gs.encode_close(t_s, outcome, to_gear))

    def note_joints(self, data: bytes) -> None:
        """Write the published joint_states bytes."""
        self._write(self._own.get('joint_states'), data)

    def note_gear(self, label: str) -> None:
        """Write the published gear."""
        self._write(self._own.get('gear'), cdr.encode_string(label))

    def note_report(self, level: int, name: str, message: str, hardware_id: str,
                    items: list) -> None:
        """Write the published shift_report."""
        self._write(self._own.get('shift_report'), cdr.encode_diagnostic_status(
            level, name, message, hardware_id, items))

    def stop(self) -> str:
        """Finish the file (idempotent); return the files written or a reason."""
        if self._recorder is None:
            return 'not recording'
        if self._error:
            return self._error
        try:
            if self._last is not None:
                self._write(self._topics['command'],
                            gs.encode_command((self._last[1], 0.0) + (0.0,) * 4))
            self._last = None
            files = self._recorder.stop()
        except Exception as err:  # noqa: B902 - reported, the gearbox goes on
            self._fail(err)
            return self._error
        if self._recorder.state == 'failed':
            return f'recording failed: {self._recorder.error}'
        return ' '.join(str(f) for f in files)

    def diagnostic_status(self, name: str, hardware_id: str) -> DiagnosticStatus:
        """Return the recording status for ``/diagnostics``."""
        if self._error or self._recorder is None:
            return DiagnosticStatus(level=DiagnosticStatus.ERROR if self._error else
                                    DiagnosticStatus.OK, name=name,
                                    message=self._error or 'off', hardware_id=hardware_id)
        return self._recorder.diagnostic_status(name)

    def on_stop(self, request: Any, response: Trigger.Response) -> Trigger.Response:
        """Serve ``~/stop_recording``."""
        was = self.state
        response.message = self.stop()
        response.success = was == 'recording' and self.state != 'failed'
        return response
