"""
Replay an MCAP session onto ROS 2 topics with its recorded timing (``synchro_replay``).

Messages are published as the recorded CDR bytes (``Publisher.publish(bytes)``), at
their ``log_time`` spacing divided by ``--rate``, each topic with the QoS its
publishers offered (latched topics are re-latched). Topics whose type cannot be
imported are skipped with one warning per type; the rest plays.

A gap between two messages longer than ``--max-gap`` (default 10 s) of log time is
cut to that length, with one warning per gap: absurd log times (a peer that sent
``/clock`` jumps) cannot make playback wait for ever.

``--resimulate`` hands the file to :func:`synchro_ros.cli.resimulate.run`, which
re-runs the recorded commands through a fresh model and compares.
"""

import argparse
import importlib
import math
from pathlib import Path
import signal
import sys
import threading
import time
from typing import Dict, Optional, Sequence

from builtin_interfaces.msg import Time
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock
from synchro_ros.console import Parser, pipe_safe
from synchro_ros.errors import ConfigError, SynchroError
from synchro_ros.io import session_reader
from synchro_ros.io.qos_yaml import from_yaml

_NS = 1_000_000_000
MAX_GAP_S = 10.0


def import_message_class(type_name: str) -> type:
    """
    Return the Python class of ``pkg/msg/Type`` (or ``pkg/srv/Type_Event``).

    :param type_name: a three-part interface name.
    :return: the generated message class.
    :raises ImportError: if the package or type is not installed.
    """
    parts = type_name.split('/')
    if len(parts) != 3:
        raise ImportError(f'unsupported type name {type_name!r}')
    module = importlib.import_module(f'{parts[0]}.{parts[1]}')
    try:
        return getattr(module, parts[2])
    except AttributeError as exc:
        raise ImportError(f'{parts[0]}.{parts[1]} has no {parts[2]}') from exc


def replay_qos(offered_qos_yaml: str) -> QoSProfile:
    """
    Return the publisher QoS that reproduces the recorded offers.

    Reliability and durability come from the offers when they all agree (else
    reliable, volatile, as rosbag2 falls back); depth is the recorded one, or 1 for
    latched topics (their last value) and 10 otherwise when it was not recorded.

    :param offered_qos_yaml: the channel's ``offered_qos_profiles`` text.
    :return: the profile to publish with.
    """
    try:
        offers = from_yaml(offered_qos_yaml)
    except ConfigError:
        offers = []
    reliability, durability, depth = 'reliable', 'volatile', 0
    first = (offers[0].reliability, offers[0].durability) if offers else None
    if offers and all((o.reliability, o.durability) == first for o in offers):
        reliability, durability = offers[0].reliability, offers[0].durability
        depth = max(o.depth for o in offers)
    latched = durability == 'transient_local'
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth or (1 if latched else 10),
        reliability=(ReliabilityPolicy.BEST_EFFORT if reliability == 'best_effort'
                     else ReliabilityPolicy.RELIABLE),
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def _check_timing(rate: float, start_offset_s: float, clock_hz: float,
                  max_gap_s: float) -> None:
    """Raise ConfigError unless the playback options are finite and in range."""
    if not 0.0 < rate < math.inf:
        raise ConfigError(f'--rate must be > 0 and finite, got {rate}')
    if not (0.0 <= start_offset_s < 1e9 and 0.0 <= clock_hz <= 1e4):
        raise ConfigError('--start-offset must be in [0, 1e9) s and --clock in '
                          '[0, 10000] Hz')
    if not 0.0 < max_gap_s < math.inf:
        raise ConfigError(f'--max-gap must be > 0 and finite, got {max_gap_s}')


class SessionPlayer:
    """Publish the messages of one session file with their recorded timing."""

    def __init__(self, node: Node, path: Path, topics: Optional[Sequence[str]] = None,
                 rate: float = 1.0, start_offset_s: float = 0.0,
                 clock_hz: float = 0.0, max_gap_s: float = MAX_GAP_S) -> None:
        """
        Read the file's summary and create one publisher per playable topic.

        :param node: the node that owns the publishers.
        :param path: the MCAP file.
        :param topics: only these topics; all if None.
        :param rate: playback speed factor (> 0).
        :param start_offset_s: skip this much of the start of the session [s].
        :param clock_hz: publish ``/clock`` from the log times at this rate; 0 = never.
        :param max_gap_s: the longest wait between two messages, in log time [s].
        :raises SessionFileError: if the file cannot be read.
        :raises ConfigError: for a bad rate, offset, clock rate or gap.
        """
        _check_timing(rate, start_offset_s, clock_hz, max_gap_s)
        self._max_gap_ns = int(max_gap_s * _NS)
        self.gaps_cut = 0
        self._node = node
        self._path = Path(path)
        self._rate = rate
        self._summary = session_reader.read_summary(self._path)
        self._start_ns = self._summary.start_ns + int(start_offset_s * _NS)
        self._clock_period_s = 1.0 / clock_hz if clock_hz else 0.0
        self._clock_pub = None
        if clock_hz:
            self._clock_pub = node.create_publisher(
                Clock, '/clock', QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.publishers: Dict[str, object] = {}
        self.skipped: Dict[str, str] = {}
        self.published = 0
        wanted = set(topics) if topics else None
        warned = set()
        for topic in self._summary.topics:
            if wanted is not None and topic.topic not in wanted:
                continue
            try:
                msg_class = import_message_class(topic.type_name)
            except ImportError as exc:
                self.skipped[topic.topic] = topic.type_name
                if topic.type_name not in warned:
                    warned.add(topic.type_name)
                    node.get_logger().warning(
                        f'skipping topics of type {topic.type_name} (cannot import: {exc})')
                continue
            self.publishers[topic.topic] = node.create_publisher(
                msg_class, topic.topic, replay_qos(topic.offered_qos_profiles))

    def wait_for_subscribers(self, timeout_s: float, stop: threading.Event) -> bool:
        """
        Wait until every publisher with messages has a subscriber, or timeout.

        :param timeout_s: the longest wait [s].
        :param stop: set to abandon the wait.
        :return: whether all were matched.
        """
        counts = {t.topic: t.message_count for t in self._summary.topics}
        pubs = [p for t, p in self.publishers.items() if counts.get(t, 0) > 0]
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not stop.is_set():
            if all(p.get_subscription_count() > 0 for p in pubs):
                time.sleep(0.2)  # let the subscribers match us back
                return True
            time.sleep(0.02)
        return False

    def play_once(self, stop: threading.Event) -> int:
        """
        Publish every selected message once, timed by log time (gaps cut to max_gap_s).

        :param stop: set to end playback early.
        :return: messages published in this pass.
        """
        t0 = time.monotonic()
        count = 0
        self._cut_ns = 0            # log time skipped so far by cut gaps
        previous = self._start_ns
        for msg in session_reader.iter_messages(self._path, topics=list(self.publishers),
                                                start_ns=self._start_ns):
            gap = msg.log_time_ns - previous
            if gap > self._max_gap_ns:
                self._cut_ns += gap - self._max_gap_ns
                self.gaps_cut += 1
                self._node.get_logger().warning(
                    f'{gap / _NS:.6g} s without messages before log time '
                    f'{msg.log_time_ns / _NS:.9g} s: waiting {self._max_gap_ns / _NS:g} s '
                    '(--max-gap)')
            previous = max(previous, msg.log_time_ns)
            elapsed_ns = msg.log_time_ns - self._start_ns - self._cut_ns
            target = t0 + elapsed_ns / _NS / self._rate
            if not self._wait_until(target, t0, stop):
                break
            data = msg.data if isinstance(msg.data, bytes) else bytes(msg.data)
            self.publishers[msg.topic].publish(data)
            count += 1
        self.published += count
        return count

    def _wait_until(self, target: float, t0: float, stop: threading.Event) -> bool:
        while True:
            if stop.is_set():
                return False
            now = time.monotonic()
            if self._clock_pub is not None:
                self._publish_clock(now, t0)
            remaining = target - now
            if remaining <= 0.0:
                return True
            step = min(remaining, self._clock_period_s or remaining, 0.1)
            time.sleep(step)

    def _publish_clock(self, now: float, t0: float) -> None:
        ns = self._start_ns + self._cut_ns + int((now - t0) * self._rate * _NS)
        ns = min(max(ns, 0), (2 ** 31 - 1) * _NS)
        self._clock_pub.publish(Clock(clock=Time(sec=ns // _NS, nanosec=ns % _NS)))


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``synchro_replay``."""
    parser = Parser(
        prog='synchro_replay',
        description='Replay an MCAP session onto ROS 2 topics with its recorded timing '
                    'and QoS, or re-simulate it (--resimulate).')
    parser.add_argument('file', help="MCAP session file (ours or rosbag2's)")
    parser.add_argument('--rate', type=float, default=1.0,
                        help='playback speed factor (default: 1.0)')
    parser.add_argument('--loop', action='store_true', help='play again and again')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='play only these topics')
    parser.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                        help='skip the first S seconds of the session')
    parser.add_argument('--clock', type=float, nargs='?', const=100.0, default=0.0,
                        metavar='HZ', help='publish /clock from the log times '
                                           '(default rate 100 Hz)')
    parser.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='S',
                        help='wait up to S seconds for a subscriber on each topic first')
    parser.add_argument('--linger', type=float, default=0.5, metavar='S',
                        help='stay S seconds after the last message (delivery, latching)')
    parser.add_argument('--max-gap', type=float, default=MAX_GAP_S, metavar='S',
                        help='wait at most S seconds between two messages (default 10)')
    parser.add_argument('--resimulate', action='store_true',
                        help='re-run the recorded commands through a fresh model and compare')
    parser.add_argument('--rtol', type=float, default=1e-6,
                        help='--resimulate: relative tolerance per signal (default 1e-6)')
    parser.add_argument('--atol', type=float, default=1e-9,
                        help='--resimulate: absolute tolerance per signal (default 1e-9)')
    parser.add_argument('--set', action='append', metavar='KEY=VALUE',
                        help='--resimulate: replace a recorded model parameter (what-if)')
    parser.add_argument('--max-steps', type=int, default=None, metavar='N',
                        help='--resimulate: refuse a session that asks for more model steps '
                             'than N (default: 10 million)')
    return parser


def _resimulate(path: Path, args: argparse.Namespace) -> int:
    """Hand the file to the re-simulation command (offline, no ROS graph)."""
    from synchro_ros.cli import resimulate
    return int(resimulate.run(path, args))


@pipe_safe
def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``synchro_replay``; return the exit status."""
    argv = list(sys.argv if argv is None else ['synchro_replay', *argv])
    args = build_parser().parse_args(remove_ros_args(argv)[1:])
    path = Path(args.file)
    if not path.is_file():
        print(f'synchro_replay: no such file: {path}', file=sys.stderr)
        return 2
    if args.resimulate:
        return _resimulate(path, args)
    stop = threading.Event()
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    node = rclpy.create_node('synchro_replay')
    status = 0
    try:
        player = SessionPlayer(node, path, topics=args.topics, rate=args.rate,
                               start_offset_s=args.start_offset, clock_hz=args.clock,
                               max_gap_s=args.max_gap)
        if args.wait_for_subscribers > 0:
            player.wait_for_subscribers(args.wait_for_subscribers, stop)
        while not stop.is_set():
            if player.play_once(stop) == 0 or not args.loop:
                break
        stop.wait(args.linger)
        print(f'played {player.published} messages on {len(player.publishers)} topics'
              + (f', skipped {len(player.skipped)}' if player.skipped else ''), flush=True)
    except SynchroError as exc:
        print(f'synchro_replay: {exc}', file=sys.stderr)
        status = 2
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
