"""
Live view of ``synchro_twin`` in Foxglove: a Foxglove WebSocket server inside the twin.

With ``foxglove.enabled`` the twin serves its topics with the foxglove-sdk package (an
optional dependency: ``pip install 'synchro_ros[live]'``) on ``foxglove.host`` (default
127.0.0.1, this machine only) and ``foxglove.port`` (default 8765). Every topic the twin
publishes is one channel, named as the ROS topic, with its ``ros2msg`` schema (the text
rosbag2 stores, :mod:`synchro_ros.io.msg_schema`), encoding ``cdr`` and the very CDR bytes
of the ROS publication. The node wraps its publishers with :meth:`LiveView.tee`; nothing is
serialized for the live view while no client subscribes to the channel, and
``foxglove.max_rate_hz`` (0: no limit) thins each channel's stream. A latched topic
(``phase``, ``shift_report``) behaves as it does on the ROS graph: a client that subscribes
gets its last message at once. Messages reach the server in bursts, in order: each waits
at most ``BURST_S`` (a latched one sends the burst at once). The server wakes once per
burst instead of once per message, which takes its cost per message at 1 kHz from about
45 to 15-20 us of CPU (``bench_live_view.py``).

A live-view error (the port taken, a schema not installed, a failed send) never stops the
twin: it is logged once and shows as ERROR in ``/diagnostics`` (``<node>: live view``);
the twin goes on publishing on the ROS graph.
"""

import os
import time
from typing import Any, Dict, List, Optional, Set, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy
from rclpy.serialization import serialize_message
from synchro_ros.errors import ConfigError
from synchro_ros.io import msg_schema
from synchro_ros.ros.twin_state import TwinState

MISSING_SDK = ('foxglove.enabled is true but the foxglove-sdk package is not installed '
               "(pip install 'synchro_ros[live]', or pip install foxglove-sdk)")
COMPONENT = 'live view'
BURST_S = 0.01          # the longest a message waits for its burst (a viewer's frame: 16 ms)
BURST_MESSAGES = 16     # a burst's most messages


def load_sdk() -> Any:
    """
    Import the foxglove-sdk package.

    :return: the ``foxglove`` module.
    :raises ConfigError: when it is not installed (:data:`MISSING_SDK`).
    """
    # One worker thread for the SDK's tokio runtime (its default: one per core) saves
    # about a quarter of the server's CPU per message at 1 kHz: fewer cross-thread
    # wake-ups. Read when the SDK starts its runtime; a value set by the user wins.
    os.environ.setdefault('TOKIO_WORKER_THREADS', '1')
    try:
        import foxglove
        foxglove.start_server   # noqa: B018 - an unrelated 'foxglove' package has none
    except (ImportError, AttributeError):
        raise ConfigError(MISSING_SDK) from None
    return foxglove


def type_name_of(msg_type: type) -> str:
    """Return ``pkg/msg/Type`` of an rclpy message class."""
    return f'{msg_type.__module__.split(".")[0]}/msg/{msg_type.__name__}'


class _Tee:
    """A publisher that also sends each message to the live view (same CDR bytes)."""

    __slots__ = ('_publisher', '_view', '_topic')

    def __init__(self, publisher: Any, view: 'LiveView') -> None:
        self._publisher = publisher
        self._view = view
        self._topic = publisher.topic_name

    def publish(self, msg: Any) -> None:
        self._publisher.publish(msg)
        self._view.send(self._topic, msg)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._publisher, name)


class _Listener:
    """The foxglove ``ServerListener``: counts subscriptions, sends latched messages."""

    def __init__(self, view: 'LiveView') -> None:
        self.subscriptions = 0
        self._view = view

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.subscriptions += 1
        self._view.send_latched(channel.topic)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self.subscriptions = max(0, self.subscriptions - 1)


class LiveView:
    """
    The Foxglove WebSocket server of one twin; a no-op when ``foxglove.enabled`` is false.

    :param node: the twin node (logger, name).
    :param state: the twin's state (``foxglove.*`` values, log clock, names).
    :raises ConfigError: when enabled and foxglove-sdk is not installed.
    """

    def __init__(self, node: Node, state: TwinState) -> None:
        values = state.values
        self.enabled = bool(values['foxglove.enabled'])
        self.host, self.port = values['foxglove.host'], int(values['foxglove.port'])
        self._sdk = load_sdk() if self.enabled else None
        self._node = node
        self._state = state
        self._context = self._sdk.Context() if self.enabled else None
        self._channels: Dict[str, Any] = {}
        self._latched: Set[str] = set()           # topics whose last message is kept
        self._latest: Dict[str, bytes] = {}
        self._listener = _Listener(self)
        rate = values['foxglove.max_rate_hz']
        self._gap_ns = round(1e9 / rate) if rate > 0 else 0   # foxglove.max_rate_hz
        self._due_ns: Dict[str, int] = {}
        self._pending: List[Tuple[Any, bytes, int]] = []   # (channel, data, log time)
        self._pending_since = 0.0
        self._server: Optional[Any] = None
        self.error = ''
        self.sent = 0

    def tee(self, publisher: Any) -> Any:
        """
        Return ``publisher``, wrapped to serve its messages too when the view is enabled.

        :param publisher: an rclpy publisher of the twin (or None).
        :return: the publisher itself, or a wrapper with the same ``publish``.
        """
        if not self.enabled or publisher is None:
            return publisher
        try:
            type_name = type_name_of(publisher.msg_type)
            schema = self._sdk.Schema(name=type_name, encoding=msg_schema.SCHEMA_ENCODING,
                                      data=msg_schema.message_definition(type_name).encode())
            self._channels[publisher.topic_name] = self._sdk.Channel(
                publisher.topic_name, schema=schema, message_encoding='cdr',
                context=self._context)
            if publisher.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL:
                self._latched.add(publisher.topic_name)
        except Exception as err:  # noqa: B902 - a live-view error never stops the twin
            self._fail(err)
        return _Tee(publisher, self)

    def start(self) -> None:
        """Start serving (when enabled); an error is reported, never raised."""
        if not self.enabled or self._server is not None or self.error:
            return
        try:
            self._server = self._sdk.start_server(
                name=self._state.fqn, host=self.host, port=self.port,
                context=self._context, server_listener=self._listener)
            self.port = self._server.port   # the port bound (foxglove.port 0: any free one)
        except Exception as err:  # noqa: B902 - a live-view error never stops the twin
            self._fail(err)
            return
        self._node.get_logger().info(
            f'live view (Foxglove WebSocket) on ws://{self.host}:{self.port}')

    def send(self, topic: str, msg: Any) -> None:
        """
        Send one message on ``topic``'s channel (bytes as they are, else serialized).

        Nothing is done while no client subscribes to the channel or after an error.

        :param topic: the resolved topic name of a tee'd publisher.
        :param msg: the CDR bytes published, or the rclpy message.
        """
        channel = self._channels.get(topic)
        if channel is None or self.error:
            return
        latched = topic in self._latched
        try:
            if latched:
                msg = self._latest[topic] = msg if isinstance(msg, bytes) \
                    else serialize_message(msg)
            if self._server is None or not channel.has_sinks() or \
                    (self._gap_ns and not latched and self._held(topic)):
                return
            data = msg if isinstance(msg, bytes) else serialize_message(msg)
            if not self._pending:
                self._pending_since = time.monotonic()
            self._pending.append((channel, data, self._state.log_clock()))
            if latched or len(self._pending) >= BURST_MESSAGES or self._burst_due():
                self.flush()
        except Exception as err:  # noqa: B902 - a live-view error never stops the twin
            self._fail(err)

    def flush(self) -> None:
        """Hand the waiting messages to the server, in order (errors fail the view)."""
        pending, self._pending = self._pending, []
        for channel, data, log_time_ns in pending:
            channel.base.log(data, log_time_ns, None)   # bytes: no wrapper checks
        self.sent += len(pending)

    def flush_due(self) -> None:
        """Flush when the oldest waiting message is ``BURST_S`` old (call every tick)."""
        if self._pending and self._burst_due():
            try:
                self.flush()
            except Exception as err:  # noqa: B902 - a live-view error never stops the twin
                self._fail(err)

    def _burst_due(self) -> bool:
        return time.monotonic() - self._pending_since >= BURST_S

    def _held(self, topic: str) -> bool:
        """Return True if ``topic``'s next message is not due yet (``max_rate_hz``)."""
        now, due = time.monotonic_ns(), self._due_ns.get(topic)
        if due is not None and now < due:
            return True
        # On a grid of the gap while the messages keep up with it, else from now.
        self._due_ns[topic] = now + self._gap_ns if due is None or now - due >= self._gap_ns \
            else due + self._gap_ns
        return False

    def send_latched(self, topic: str) -> None:
        """Send the last message of a latched topic again (a client subscribed to it)."""
        data = self._latest.get(topic)
        if data is not None and not self.error:
            try:
                self._channels[topic].log(data, log_time=self._state.log_clock())
            except Exception as err:  # noqa: B902 - a live-view error never stops the twin
                self._fail(err, stop=False)     # in a server callback: no stop() from here

    def _fail(self, err: BaseException, stop: bool = True) -> None:
        text = str(err).strip().splitlines()
        self.error = f'live view failed: {text[0] if text else type(err).__name__}'
        self._node.get_logger().error(self.error)
        if stop:
            self.stop()

    def stop(self) -> None:
        """Stop serving (idempotent); never raises."""
        server, self._server = self._server, None
        if server is not None:
            try:
                if not self.error:
                    self.flush()
                server.stop()
            except Exception:  # noqa: B902 - stopping; nothing left to report to
                pass

    def diagnostic_status(self) -> DiagnosticStatus:
        """Return the ``<node>: live view`` status: serving, off or failed (ERROR)."""
        twin = self._state
        level, message = DiagnosticStatus.OK, 'off'
        if self.error:
            level, message = DiagnosticStatus.ERROR, self.error
        elif self._server is not None:
            message = f'serving ws://{self.host}:{self.port}'
        values = {'address': f'{self.host}:{self.port}',
                  'channels': ','.join(sorted(self._channels)),
                  'subscriptions': str(self._listener.subscriptions),
                  'messages_sent': str(self.sent)}
        return DiagnosticStatus(level=level, name=twin.status_name(COMPONENT), message=message,
                                hardware_id=twin.hardware_id,
                                values=[KeyValue(key=k, value=v) for k, v in values.items()])

    def with_status(self, array: DiagnosticArray) -> DiagnosticArray:
        """Return the ``/diagnostics`` array with the live-view status added when enabled."""
        if self.enabled:
            array.status.append(self.diagnostic_status())
        return array
