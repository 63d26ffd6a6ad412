"""
Record ROS 2 topics into a session file: :class:`SessionRecorder` (no CLI here).

It subscribes with ``raw=True`` (exact CDR bytes), asks for a QoS compatible with
every publisher, as rosbag2 does, and writes through
:class:`~synchro_ros.io.session_writer.SessionWriter`. A file error stops recording,
never the node: the recorder turns ``failed`` and reports it through
:meth:`SessionRecorder.diagnostic_status`. ``synchro_record``
(:mod:`synchro_ros.ros.record_node`) and the twin's recording
(:mod:`synchro_ros.ros.twin_recording`) both use it.
"""

import importlib
import threading
from typing import Callable, Dict, List, Mapping, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from synchro_ros.errors import SessionFileError, SynchroError
from synchro_ros.io.qos_yaml import DURATION_INFINITE_NS, QosProfile as FileQos, to_yaml
from synchro_ros.io.session_writer import SessionWriter, WriterConfig

SUBSCRIPTION_DEPTH = 1000  # deep queue: a 1 kHz topic survives a ~1 s executor stall
DRAIN_MAX = 100  # messages taken in one callback beyond the one it was called for
# The node's own messages (write_own) go to the writer in batches of up to this many, or
# this old [s] (at most max_loss_s / 8): the writer's Python runs warm on a batch, about
# 7 us a message less than one at a time between the model's steps (bench_mcap_writer).
OWN_BATCH_MESSAGES = 64
OWN_BATCH_S = 0.02


def _duration_ns(duration: object) -> int:
    ns = int(getattr(duration, 'nanoseconds', DURATION_INFINITE_NS))
    return DURATION_INFINITE_NS if ns < 0 else min(ns, DURATION_INFINITE_NS)


def offered_profile(qos: QoSProfile) -> FileQos:
    """
    Return the file-side description of a publisher's offered QoS.

    :param qos: ``TopicEndpointInfo.qos_profile`` of a publisher.
    :return: the profile as ``offered_qos_profiles`` stores it.
    """
    return FileQos(
        history=qos.history.name.lower(), depth=int(qos.depth),
        reliability=qos.reliability.name.lower(), durability=qos.durability.name.lower(),
        deadline_ns=_duration_ns(qos.deadline), lifespan_ns=_duration_ns(qos.lifespan),
        liveliness=qos.liveliness.name.lower(),
        liveliness_lease_duration_ns=_duration_ns(qos.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(qos.avoid_ros_namespace_conventions))


def request_qos(offers: Sequence[QoSProfile]) -> QoSProfile:
    """
    Return a subscription QoS that connects to every offer (rosbag2's rule).

    Reliable only if all publishers are reliable; transient local only if all are.

    :param offers: the publishers' QoS profiles.
    :return: the profile to subscribe with.
    """
    reliable = bool(offers) and all(
        o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
    latched = bool(offers) and all(
        o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=SUBSCRIPTION_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def _is_hidden(topic: str) -> bool:
    return any(part.startswith('_') for part in topic.split('/') if part)


class SessionRecorder:
    """
    Record topics of a node's graph into a session file.

    Usage from a node: ``rec = SessionRecorder(node, WriterConfig(directory=...),
    topics=['joint_states', 'phase'], metadata={'synchro_ros': session_metadata(...)})``,
    ``rec.start()`` (returns the path), ``rec.stop()`` (returns the files), and put
    ``rec.diagnostic_status()`` into ``/diagnostics``.
    """

    def __init__(self, node: Node, config: WriterConfig,
                 topics: Optional[Sequence[str]] = None,
                 metadata: Optional[Mapping[str, Mapping[str, str]]] = None,
                 exclude: Sequence[str] = (),
                 time_source_ns: Optional[Callable[[], int]] = None,
                 discovery_period_s: float = 0.25,
                 name: Optional[str] = None) -> None:
        """
        Prepare a recorder; nothing is subscribed before :meth:`start`.

        :param node: the node that owns subscriptions and timers.
        :param config: where and how to write.
        :param topics: topic names (relative names resolve in the node's namespace);
            None records every non-hidden topic, as discovered.
        :param metadata: MCAP metadata records written into each file.
        :param exclude: absolute topic names never recorded.
        :param time_source_ns: log-time source [ns]; the node's clock if None (use the
            simulation time here when the twin is the clock).
        :param discovery_period_s: how often new publishers are looked for [s].
        :param name: session file base name; default ``synchro_<time>``.
        """
        self._node = node
        self._config = config
        self._wanted = None if topics is None else {self._resolve(t) for t in topics}
        self._metadata = metadata
        self._exclude = set(exclude)
        self._now_ns = time_source_ns or (lambda: node.get_clock().now().nanoseconds)
        self._discovery_period_s = discovery_period_s
        self._name = name
        self._lock = threading.Lock()
        self._writer: Optional[SessionWriter] = None
        self._subscriptions: Dict[str, object] = {}
        self._skipped: Dict[str, str] = {}
        self._timers: List[object] = []
        self._state = 'idle'
        self._error = ''
        self._files: List = []
        # The node's own messages are written in batches (see write_own), each batch at
        # most this old, so the writer's loss budget still holds.
        self._pending: List[tuple] = []
        self._batch_ns = round(min(OWN_BATCH_S, config.max_loss_s / 8.0) * 1e9)

    def _resolve(self, topic: str) -> str:
        try:
            return self._node.resolve_topic_name(topic)
        except Exception:  # noqa: B902 - invalid name: keep it, it will never match
            return topic

    # -- public ----------------------------------------------------------------
    @property
    def state(self) -> str:
        """Return ``idle``, ``recording`` or ``failed``."""
        return self._state

    @property
    def error(self) -> str:
        """Return the failure message; empty unless failed."""
        return self._error

    @property
    def files(self) -> List:
        """Return the files of the current or last session."""
        return list(self._writer.files) if self._writer else list(self._files)

    @property
    def message_count(self) -> int:
        """Return messages written in the current or last session."""
        return self._writer.message_count if self._writer else 0

    @property
    def topics(self) -> List[str]:
        """Return the topics subscribed so far."""
        return sorted(self._subscriptions)

    def start(self):
        """
        Create the session file and start subscribing.

        :return: the path of the new file.
        :raises SessionFileError: if the file cannot be created (state ``failed``).
        """
        if self._state == 'recording':
            return self._writer.path
        self._error = ''
        self._skipped = {}
        self._writer = SessionWriter(self._config, metadata=self._metadata, name=self._name)
        try:
            path = self._writer.open()
        except SessionFileError as exc:
            self._fail(exc)
            raise
        self._state = 'recording'
        self._timers = [
            self._node.create_timer(self._discovery_period_s, self._discover),
            self._node.create_timer(self._config.max_loss_s / 4.0, self._poll),
        ]
        self._discover()
        self._node.get_logger().info(f'recording to {path}')
        return path

    def stop(self) -> List:
        """
        Stop subscribing and finish the file (idempotent).

        :return: the files of the session.
        """
        self._teardown()
        with self._lock:
            if self._writer is not None and self._state == 'recording':
                self._write_pending()
                if self._state != 'recording':
                    return self.files
                try:
                    self._writer.finish()
                except SessionFileError as exc:
                    self._fail(exc)
                    return self.files
                self._state = 'idle'
                self._node.get_logger().info(
                    f'recorded {self._writer.message_count} messages to '
                    f'{", ".join(str(f) for f in self._writer.files)}')
        return self.files

    def diagnostic_status(self, name: str = 'recording') -> DiagnosticStatus:
        """
        Return the recording state for ``/diagnostics`` (ERROR when failed).

        :param name: the status name.
        :return: a DiagnosticStatus with state, file, message count and error.
        """
        level = {'failed': DiagnosticStatus.ERROR}.get(self._state, DiagnosticStatus.OK)
        path = self._writer.path if self._writer else None
        message = self._error if self._state == 'failed' else self._state
        values = [KeyValue(key='state', value=self._state),
                  KeyValue(key='file', value=str(path or '')),
                  KeyValue(key='messages', value=str(self.message_count)),
                  KeyValue(key='topics', value=','.join(self.topics))]
        if self._skipped:
            values.append(KeyValue(key='skipped', value=','.join(sorted(self._skipped))))
        return DiagnosticStatus(level=level, name=name, message=message, values=values,
                                hardware_id=self._node.get_fully_qualified_name())

    # -- internals -------------------------------------------------------------
    def _fail(self, exc: Exception) -> None:
        self._state = 'failed'
        self._error = str(exc)
        self._node.get_logger().error(self._error)
        self._teardown()

    def _teardown(self) -> None:
        for timer in self._timers:
            self._node.destroy_timer(timer)
        self._timers = []
        for sub in self._subscriptions.values():
            self._node.destroy_subscription(sub)
        self._subscriptions = {}

    def _poll(self) -> None:
        with self._lock:
            if self._state != 'recording':
                return
            try:
                if self._write_pending():   # the tick that would have is late or stopped
                    self._writer.flush()
                self._writer.poll()
            except SessionFileError as exc:
                self._fail(exc)

    def _discover(self) -> None:
        if self._state != 'recording':
            return
        for topic, types in self._node.get_topic_names_and_types():
            if topic in self._subscriptions or topic in self._skipped or not types:
                continue
            if topic in self._exclude:
                continue
            if self._wanted is None:
                if _is_hidden(topic):
                    continue
            elif topic not in self._wanted:
                continue
            self._subscribe(topic, types[0])

    def add_own_channel(self, topic: str, type_name: str, offered_qos_yaml: str) -> None:
        """
        Register a channel the node writes itself (not subscribed on the graph).

        :param topic: absolute channel name.
        :param type_name: ``pkg/msg/Type`` of the CDR bytes it will carry.
        :param offered_qos_yaml: ``offered_qos_profiles`` text for its metadata.
        """
        with self._lock:
            if self._state != 'recording':
                return
            try:
                self._writer.add_topic(topic, type_name, offered_qos_yaml)
            except SessionFileError as exc:
                self._fail(exc)

    def write_own(self, topic: str, data: bytes, log_time_ns: Optional[int] = None) -> None:
        """
        Append a message to a channel of :meth:`add_own_channel`; failures fail the session.

        The message waits in a batch (:data:`OWN_BATCH_MESSAGES`, :data:`OWN_BATCH_S`)
        that the next call, the flush timer or :meth:`stop` writes, in order.

        :param topic: the registered channel.
        :param data: exact CDR bytes.
        :param log_time_ns: log time [ns]; the recorder's time source if None.
        """
        log_time_ns = self._now_ns() if log_time_ns is None else log_time_ns
        with self._lock:
            if self._state != 'recording':
                return
            pending = self._pending
            pending.append((topic, data, log_time_ns))
            if len(pending) >= OWN_BATCH_MESSAGES or \
                    log_time_ns - pending[0][2] >= self._batch_ns:
                self._write_pending()

    def _write_pending(self) -> bool:
        """Write the batch of own messages (lock held); False if none was waiting."""
        pending, self._pending = self._pending, []
        try:
            for topic, data, log_time_ns in pending:
                self._writer.add_message(topic, data, log_time_ns)
        except SessionFileError as exc:
            self._fail(exc)
        return bool(pending)

    def _subscribe(self, topic: str, type_name: str) -> None:
        offers = [info.qos_profile for info in self._node.get_publishers_info_by_topic(topic)]
        if not offers:
            return  # No publisher yet: its QoS decides ours, so wait for it.
        try:
            msg_class = _import_message(type_name)
            with self._lock:
                self._writer.add_topic(topic, type_name,
                                       to_yaml([offered_profile(o) for o in offers]))
        except SessionFileError as exc:
            self._fail(exc)
            return
        except (SynchroError, ImportError, AttributeError) as exc:
            self._skipped[topic] = str(exc)
            self._node.get_logger().warning(f'not recording {topic} ({type_name}): {exc}')
            return
        add = self._writer.add_message
        now_ns = self._now_ns
        lock = self._lock

        def record(data: bytes, info: dict) -> None:
            log_time_ns = now_ns()
            with lock:
                if self._state != 'recording':
                    return
                try:
                    add(topic, data, log_time_ns, info.get('source_timestamp') or log_time_ns,
                        info.get('publication_sequence_number') or 0)
                except SessionFileError as exc:
                    self._fail(exc)

        def on_message(data: bytes, info: dict) -> None:
            record(data, info)
            # rclpy's executor spends some 0.3 ms of Python per message (wait set, one
            # coroutine each): take what else is queued on this topic now, so that a
            # recorder short of CPU keeps up with kHz topics instead of overflowing.
            handle = subscription.handle
            for _ in range(DRAIN_MAX):
                if self._state != 'recording':   # stopped or failed (subscriptions gone)
                    return
                try:
                    with handle:
                        taken = handle.take_message(msg_class, True)
                except InvalidHandle:
                    return
                if taken is None:
                    return
                record(*taken)

        subscription = self._node.create_subscription(
            msg_class, topic, on_message, request_qos(offers), raw=True)
        self._subscriptions[topic] = subscription


def _import_message(type_name: str):
    """Return the Python class of ``pkg/msg/Type`` (ImportError if not installed)."""
    parts = type_name.split('/')
    if len(parts) != 3:
        raise ImportError(f'unsupported type name {type_name!r}')
    module = importlib.import_module(f'{parts[0]}.{parts[1]}')
    return getattr(module, parts[2])
