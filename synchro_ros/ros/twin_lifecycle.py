"""
``synchro_twin --lifecycle``: the twin as a managed (lifecycle) node.

The standard lifecycle_msgs services (``~/change_state``, ``~/get_state``,
``~/get_available_states``, ``~/get_available_transitions``,
``~/get_transition_graph``) and ``~/transition_event`` come from rclpy.lifecycle.
Parameters are declared and checked at construction, as in the plain twin (an
invalid one ends the start, exit 2); then:

- configure: the model is built from the parameter values in force (a failure names
  the parameter and leaves the node unconfigured);
- activate: stepping, publishing and recording (``recording.enabled``) start; the
  phase in force is published;
- deactivate: the model holds where it is (no steps, no catch-up afterwards) and
  nothing is published; an open recording stays open;
- cleanup: the recording is finished and the model returns to neutral;
- shutdown (from any primary state): stepping and recording stop; the process ends
  when all its twins are finalized.

Outside the active state the twin publishes nothing (joint_states, phase,
shift_report, /diagnostics, /clock); commands, services and parameters are served.
"""

from typing import Any, Callable, Optional

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNodeMixin, LifecycleState, TransitionCallbackReturn
from synchro_ros.errors import ConfigError
from synchro_ros.ros.twin_node import TwinNode

_PUBLISHERS = ('pub_joints', 'pub_phase', 'pub_report', 'pub_diag', 'pub_clock')


class _Gate:
    """A publisher that publishes only while ``is_open()`` (a lifecycle publisher)."""

    def __init__(self, publisher: Any, is_open: Callable[[], bool]) -> None:
        self._publisher = publisher
        self._is_open = is_open

    def publish(self, msg: Any) -> None:
        if self._is_open():
            self._publisher.publish(msg)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._publisher, name)


class LifecycleTwin(LifecycleNodeMixin, TwinNode):
    """
    A :class:`TwinNode` driven by the lifecycle state machine (unconfigured at first).

    :param kwargs: passed to :class:`TwinNode`.
    :raises ConfigError: for an invalid parameter (naming it, its range and value).
    """

    def __init__(self, node_name: str = 'synchro_twin', **kwargs: Any) -> None:
        TwinNode.__init__(self, node_name, **kwargs)
        LifecycleNodeMixin.__init__(self)
        self._active = False
        self.finalized = False
        self._on_finalized: Optional[Callable[[], None]] = None
        self.state.inactive = True
        for name in _PUBLISHERS:
            if getattr(self, name) is not None:
                setattr(self, name, _Gate(getattr(self, name), lambda: self._active))
        self._diag_timer.cancel()
        self._guard_change_state()

    def _guard_change_state(self) -> None:
        # rclpy's ChangeState service raises (and ends the executor) for a transition
        # that the current state does not offer: answer success = false instead.
        service = self._service_change_state
        serve = service.callback

        def guarded(request: Any, response: Any) -> Any:
            try:
                return serve(request, response)
            except _rclpy.RCLError as err:
                self.get_logger().warning(
                    f'transition {request.transition.id} {request.transition.label!r} '
                    f'refused: {str(err).split(",")[0]}')
                response.success = False
                return response
        service.callback = guarded

    def when_finalized(self, callback: Callable[[], None]) -> None:
        """Call ``callback`` (from the executor) once the node is finalized."""
        self._on_finalized = callback

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Build the model from the parameter values in force."""
        try:
            self.control.reset()
        except ConfigError as err:
            self.get_logger().error(f'configure failed: {err}')
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start (the first time) or resume stepping, publishing and recording."""
        self._active = True
        twin = self.state
        with twin.lock:
            if twin.scheduler is not None:
                twin.scheduler.start(self._now_s())   # no catch-up for the held time
            twin.meter.reset()
            twin.inactive = False
            if self._started:
                self._publish_phase(twin.sync.phase)
                if twin.values['recording.enabled']:
                    self.recording.start()            # again after a cleanup
        self.start()                                  # idempotent
        self._diag_timer.reset()
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Hold the model and stop publishing."""
        with self.state.lock:
            self.state.inactive = True
            self._active = False
        self._diag_timer.cancel()
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Finish the recording and return the model to neutral."""
        with self.state.lock:
            self.recording.stop()
        try:
            self.control.reset()
        except ConfigError as err:
            self.get_logger().error(f'cleanup: {err}')
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop stepping and recording; the node is finalized."""
        self._active = False
        self.state.inactive = True
        self._diag_timer.cancel()
        self.close()
        self.finalized = True
        if self._on_finalized is not None:
            self._on_finalized()
        return TransitionCallbackReturn.SUCCESS
