"""
The health ledger of ``synchro_twin``: kept, saved, recorded and reported.

Every shift report (stepped on commands or, in shadow mode, predicted on the measured
force) goes into the ring's :class:`~synchro_ros.io.health.RingHealth`. Resets keep it;
with ``health.state_file`` it is read at start (a missing or corrupt file: one line in
the log, a fresh ledger) and written atomically within 0.5 s of every shift (by an
executor timer, outside the twin's lock: the stepping thread never waits for the disk)
and at close, so a restarted twin continues its count. A recording holds it on its own channel
``<node>/health``; ``/diagnostics`` carries the status ``<node name>: health``.
"""

import dataclasses
from typing import Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from synchro_ros.io import health as ledger
from synchro_ros.io.twin_session import format_value
from synchro_ros.model.layout import Peak
from synchro_ros.ros.twin_recording import TwinRecording
from synchro_ros.ros.twin_state import TwinState


class TwinHealth:
    """
    One twin's ledger.

    :param node: the twin node (logger).
    :param state: the twin's shared state (its name is the ring's).
    :param recording: the twin's recording (the ledger goes into the session).
    """

    def __init__(self, node: Node, state: TwinState, recording: TwinRecording) -> None:
        self._node, self._twin, self._recording = node, state, recording
        self.path = state.values['health.state_file']
        self.ledger, note = ledger.load(self.path, state.fqn)
        self.error = ''
        self._dirty = False
        if note:
            node.get_logger().warning(note)
        elif self.path:
            node.get_logger().info(f'health ledger of {self.ledger.shifts} shift(s) read from '
                                   f'{self.path}')
        recording.health_source = self.ledger.to_dict
        if self.path:
            node.create_timer(0.5, self.flush, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def note(self, report: dict, peak_temperature_k: Optional[float] = None) -> None:
        """
        Add one shift report, mark it for the state file and note it in the recording.

        :param report: the shift report.
        :param peak_temperature_k: the ring's peak temperature in the shift (None: the
            twin's own model's).
        """
        if peak_temperature_k is None:
            peak_temperature_k = float(self._twin.sync.PK[Peak.TEMP_MAX_K])
        self.ledger.note(report, peak_temperature_k)
        self._dirty = True
        self._recording.note_health(self.ledger.to_dict())

    def flush(self) -> None:
        """
        Write the state file if a shift came since the last write (any thread).

        The ledger is copied under the twin's lock and written outside it; a failure is
        logged and shown in the status, never raised.
        """
        with self._twin.lock:
            if not (self.path and self._dirty):
                return
            snapshot, self._dirty = dataclasses.replace(self.ledger), False
        try:
            ledger.save(self.path, snapshot)
            self.error = ''
        except OSError as err:
            self.error = f'health state file {self.path} not written: {err.strerror or err}'
            self._node.get_logger().error(self.error, throttle_duration_sec=5.0)

    def add_status(self, array: DiagnosticArray) -> None:
        """Append the ``<node name>: health`` status to a ``/diagnostics`` array."""
        doc = self.ledger.to_dict()
        values = [KeyValue(key=k, value=format_value(v)) for k, v in doc.items()
                  if k not in ('format', 'version', 'ring')]
        values.append(KeyValue(key='state_file', value=self.path))
        level = DiagnosticStatus.ERROR if self.error else DiagnosticStatus.OK
        message = self.error or (
            f'{self.ledger.shifts} shifts, '
            f'{self.ledger.cumulative_specific_friction_work_j_mm2:.4g} J/mm^2 friction work, '
            f'{self.ledger.clashes} clashes, {self.ledger.aborted} aborted')
        array.status.append(DiagnosticStatus(level=level, name=self._twin.status_name('health'),
                                             message=message,
                                             hardware_id=self._twin.hardware_id,
                                             values=values))
