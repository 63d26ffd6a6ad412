"""
Shadow mode of ``synchro_twin``: follow a measured synchronizer, publish the comparison.

With ``shadow.enabled`` the twin steps nothing on commands. At every tick of its
stepping thread :meth:`TwinShadow.tick` takes the measured ``JointState`` messages
queued on ``shadow.joint_states_topic`` (raw CDR, no executor), validates them
(:mod:`synchro_ros.io.measured_joints`) and hands each to the pure
:class:`~synchro_ros.model.shadow.ShadowFollower`, which runs the model beside the
measurement; predictions go out on ``shadow/joint_states`` (stamped with the
measurement's stamp), each shift's comparison on the latched ``shadow/report``, and the
status ``<node name>: shadow`` joins ``/diagnostics``.
"""

import math
from typing import Any, Callable, Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.exceptions import InvalidTopicNameException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.type_support import check_is_valid_msg_type
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from synchro_ros.errors import ConfigError, SynchroError
from synchro_ros.io.measured_joints import MeasuredJoints, parse_mapping, REASONS
from synchro_ros.io.twin_session import encode_joints, format_value
from synchro_ros.model.shadow import ShadowConfig, ShadowFollower
from synchro_ros.ros import qos
from synchro_ros.ros.twin_state import scenario, TwinState

# Measurements arrive at up to some kHz; a tick takes what queued since the last one.
MEASURED_DEPTH = 200
MEASURED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=MEASURED_DEPTH,
                      reliability=ReliabilityPolicy.BEST_EFFORT)


def _config(values: Dict[str, Any]) -> ShadowConfig:
    return ShadowConfig(sync_time_tolerance=values['shadow.sync_time_tolerance'],
                        min_friction_coefficient=values['shadow.min_friction_coefficient'],
                        use_cone_torque=values['shadow.cone_torque_from_effort'],
                        drive='knob_force' if values['shadow.force_topic'] else 'sleeve_force')


def summary(comparison: Dict[str, Any]) -> str:
    """Return a one-line summary of a shift's comparison."""
    def num(key: str, fmt: str) -> str:
        value = comparison.get(key)
        return format(value, fmt) if isinstance(value, (int, float)) else '-'
    text = (f'shift {comparison["shift"]} {comparison["outcome"]}: sync measured '
            f'{num("measured_sync_time_s", ".4f")} s, predicted '
            f'{num("predicted_sync_time_s", ".4f")} s, mu estimate '
            f'{num("cone_friction_coefficient_estimate", ".4f")}')
    return text + (f'; {comparison["problems"]}' if comparison['problems'] else '')


class TwinShadow:
    """
    The shadow side of one twin (built only with ``shadow.enabled``).

    :param node: the twin node (subscriptions, publishers, logger).
    :param state: the twin's shared state (model parameters and scenario in force).
    :param on_model_report: called with each shift report of the shadow's model and the
        ring's peak temperature in it (the twin publishes it and notes its health).
    :raises ConfigError: for a bad topic name or joint mapping.
    """

    def __init__(self, node: Node, state: TwinState,
                 on_model_report: Callable[[dict, float], None]) -> None:
        values = state.values
        self._node, self._twin, self._on_report = node, state, on_model_report
        self.joints = MeasuredJoints(parse_mapping(values['shadow.joint_map']),
                                     need_force=not values['shadow.force_topic'])
        self.follower = self._follower()
        self.knob_force_n = 0.0
        self.model_errors = 0
        self.level = DiagnosticStatus.OK
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        self.pub_joints = node.create_publisher(JointState, 'shadow/joint_states', qos.STREAM,
                                                event_callbacks=quiet)
        self.pub_report = node.create_publisher(DiagnosticStatus, 'shadow/report',
                                                qos.LATCHED, event_callbacks=quiet)
        check_is_valid_msg_type(JointState)
        check_is_valid_msg_type(Float64)
        self._subs: List[Any] = []
        try:
            with node.handle:
                self._sub = self._subscribe(JointState, values['shadow.joint_states_topic'],
                                            MEASURED)
                self._force_sub = self._subscribe(Float64, values['shadow.force_topic'],
                                                  qos.COMMAND) \
                    if values['shadow.force_topic'] else None
        except (_rclpy.RCLError, InvalidTopicNameException, ValueError, TypeError) as err:
            raise ConfigError(f'shadow topic: {str(err).splitlines()[0]}') from None

    def _subscribe(self, msg_type: Any, topic: str, profile: QoSProfile) -> Any:
        sub = _rclpy.Subscription(self._node.handle, msg_type, topic,
                                  profile.get_c_qos_profile())
        self._subs.append(sub)
        return sub

    def _follower(self) -> ShadowFollower:
        twin = self._twin
        return ShadowFollower(
            twin.model_params,
            lambda p, ini: scenario(twin.values, ini).model(p), _config(twin.values))

    def tick(self) -> None:
        """Take the queued measurements and follow them (stepping thread, under the lock)."""
        follower, twin = self.follower, self._twin
        if follower.shift is None and follower.params is not twin.model_params:
            self.follower = follower = self._rebuilt(follower)   # parameters of a reset
        config = _config(twin.values)
        if config != follower.config:
            follower.config = config
        if self._force_sub is not None:
            self._take_force()
        sleeve = config.drive == 'sleeve_force'
        with self._sub:
            for _ in range(MEASURED_DEPTH):
                taken = self._sub.take_message(JointState, True)
                if taken is None:
                    break
                sample = self.joints.take(taken[0])
                if sample is None:
                    continue
                if not sleeve and not math.isfinite(sample[4]):
                    sample = sample[:4] + (self.knob_force_n * follower.derived.force_gain,) \
                        + sample[5:]
                self._follow(sample, sample[4] if sleeve else self.knob_force_n)
        self._log_refusals()

    def _rebuilt(self, old: ShadowFollower) -> ShadowFollower:
        """Return a follower of the parameters in force that goes on counting."""
        new = self._follower()
        old.watch.limits = new.watch.limits
        new.watch, new.followed, new.lost = old.watch, old.followed, old.lost
        new.estimates, new.last = old.estimates, old.last
        return new

    def _take_force(self) -> None:
        with self._force_sub:
            for _ in range(qos.COMMAND.depth):
                taken = self._force_sub.take_message(Float64, False)
                if taken is None:
                    break
                if math.isfinite(taken[0].data):
                    self.knob_force_n = float(taken[0].data)
                else:
                    self.joints.refused['non_finite'] += 1

    def _follow(self, sample: tuple, drive: float) -> None:
        try:
            step = self.follower.offer(sample, drive)
        except SynchroError as err:   # the model refused what it was given: drop the shift
            self.follower.shift = None
            self.model_errors += 1
            self._node.get_logger().error(f'shadow: shift dropped, the model refused the '
                                          f'measurement: {err}', throttle_duration_sec=1.0)
            return
        self._twin.sim_ns = round(sample[0] * 1e9)
        for event in step.events:
            self._node.get_logger().info(f'shadow: {event}')
        for t, result in step.predictions:
            self.pub_joints.publish(encode_joints(round(t * 1e9), result.state, result.forces))
        for report, peak_k in step.model_reports:
            self._on_report(report, peak_k)
        if step.comparison is not None:
            self._publish_comparison(step.comparison)

    def _publish_comparison(self, comparison: Dict[str, Any]) -> None:
        twin = self._twin
        self.level = DiagnosticStatus.OK if comparison['in_band'] else DiagnosticStatus.WARN
        text = summary(comparison)
        self.pub_report.publish(DiagnosticStatus(
            level=self.level, name=f'{twin.fqn}/shadow', message=text,
            hardware_id=twin.fqn,
            values=[KeyValue(key=k, value=format_value(v)) for k, v in comparison.items()]))
        if self.level == DiagnosticStatus.WARN:
            self._node.get_logger().warning(f'shadow {text}')
        else:
            self._node.get_logger().info(f'shadow {text}')

    def _log_refusals(self) -> None:
        joints = self.joints
        if joints.last_refusal:
            self._node.get_logger().warning(
                f'measured joint_states refused ({joints.last_refusal}; '
                f'{sum(joints.refused.values())} so far)', throttle_duration_sec=1.0)
            joints.last_refusal = ''

    def add_status(self, array: DiagnosticArray) -> None:
        """Append the ``<node name>: shadow`` status to a ``/diagnostics`` array."""
        twin, follower = self._twin, self.follower
        trend = follower.trend()
        last: Optional[Dict[str, Any]] = follower.last
        values = {'measurements_taken': self.joints.taken,
                  **{f'refused_{r}': self.joints.refused[r] for r in REASONS},
                  'shifts_followed': follower.followed, 'shifts_lost': follower.lost,
                  'false_starts': follower.watch.false_starts,
                  'model_errors': self.model_errors,
                  'following': follower.shift is not None,
                  'friction_estimates': ' '.join(f'{m:.4f}' for m in follower.estimates),
                  'friction_estimate_mean': trend['mean'],
                  'friction_estimate_trend_per_shift': trend['slope_per_shift']}
        for key in ('sync_time_residual_rel', 'delta_omega_residual_rad_s',
                    'peak_sleeve_force_residual_n', 'cone_friction_coefficient_estimate'):
            values[f'last_{key}'] = last.get(key) if last else None
        message = summary(last) if last else f'waiting for a shift on ' \
            f'{self._sub.get_topic_name()}'
        array.status.append(DiagnosticStatus(
            level=self.level, name=twin.status_name('shadow'), message=message,
            hardware_id=twin.hardware_id,
            values=[KeyValue(key=k, value=format_value(v)) for k, v in values.items()]))

    def destroy(self) -> None:
        """Release the raw subscriptions (before the node is destroyed)."""
        for sub in self._subs:
            sub.destroy_when_not_in_use()
