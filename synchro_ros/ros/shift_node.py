"""
``synchro_shift``: send one shift to a twin, wait for its outcome, print the report.

Exit codes: 0 engaged, 1 clash (or a shift that ended without engaging), 2 timeout,
no twin found or bad input.
"""

import argparse
import json
import math
import signal
import sys
import threading
import time
from typing import Any, Dict, List, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticStatus
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger
from synchro_ros.console import Parser, pipe_safe
from synchro_ros.io.twin_session import parse_report
from synchro_ros.model import DriverProfile, Phase, RampProfile, StepProfile
from synchro_ros.ros import qos

EXIT_ENGAGED, EXIT_CLASH, EXIT_TIMEOUT = 0, 1, 2
LATCHED_SUB = qos.LATCHED_SUBSCRIPTION
COMMAND_QOS = qos.RELIABLE_COMMAND


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``synchro_shift``."""
    parser = Parser(
        prog='synchro_shift',
        description='Send a shift (knob force profile) to a synchro_twin, wait for engaged, '
                    'clash or a timeout, and print the shift report. Exit code 0 engaged, '
                    '1 clash, 2 timeout or no twin found.')
    parser.add_argument('-n', '--namespace', default='/',
                        help='namespace of the twin (default: /)')
    parser.add_argument('--profile', choices=('step', 'ramp', 'driver'), default='driver',
                        help='step: force at once; ramp: rise at --ramp-rate; driver: rise in '
                             '--rise-s, hold until engaged, release (default)')
    parser.add_argument('--force', type=float, default=70.0,
                        help='knob force [N], negative pulls back (default: 70)')
    parser.add_argument('--ramp-rate', type=float, default=2000.0,
                        help='ramp profile rise rate [N/s] (default: 2000)')
    parser.add_argument('--rise-s', type=float, default=0.05,
                        help='driver profile rise time [s] (default: 0.05)')
    parser.add_argument('--release-s', type=float, default=0.05,
                        help='driver profile release time after the outcome [s] (default: 0.05)')
    parser.add_argument('--timeout', '--hold-timeout', dest='timeout', type=float, default=5.0,
                        help='give up when the shift has not ended after this [s] (default: 5)')
    parser.add_argument('--discovery-timeout', type=float, default=10.0,
                        help='wait this long for the twin to appear [s] (default: 10)')
    parser.add_argument('--rate-hz', type=float, default=100.0,
                        help='command publish rate [Hz] (default: 100)')
    parser.add_argument('--reset', action='store_true',
                        help="call the twin's ~/reset first (back to neutral)")
    parser.add_argument('--json', action='store_true',
                        help='print the report as one JSON object and nothing else on stdout')
    return parser


def _check(args: argparse.Namespace) -> Optional[str]:
    for name in ('force', 'ramp_rate', 'rise_s', 'release_s', 'timeout',
                 'discovery_timeout', 'rate_hz'):
        if not math.isfinite(getattr(args, name)):
            return f'--{name.replace("_", "-")} must be a finite number'
    if args.rate_hz <= 0 or args.timeout <= 0 or args.discovery_timeout < 0:
        return '--rate-hz and --timeout must be positive, --discovery-timeout >= 0'
    if args.rise_s < 0 or args.release_s < 0 or args.ramp_rate <= 0:
        return '--rise-s and --release-s must be >= 0, --ramp-rate > 0'
    if not args.namespace.startswith('/'):
        args.namespace = '/' + args.namespace
    return None


class ShiftCommander:
    """
    Drive one shift on a twin: discovery, optional reset, the force profile, outcome.

    :param node: the node to publish and subscribe with.
    :param args: parsed options of :func:`build_parser`.
    """

    def __init__(self, node: Node, args: argparse.Namespace) -> None:
        self.node = node
        self.args = args
        ns = args.namespace.rstrip('/')
        self.topic_phase = f'{ns}/phase'
        self.topic_force = f'{ns}/shift_force'
        self.service_reset = f'{ns}/synchro_twin/reset'
        self.phases: List[str] = []
        self.reports: List[DiagnosticStatus] = []
        self.pub = node.create_publisher(Float64, self.topic_force, COMMAND_QOS)
        node.create_subscription(String, self.topic_phase, self._on_phase, LATCHED_SUB)
        node.create_subscription(DiagnosticStatus, f'{ns}/shift_report', self._on_report,
                                 LATCHED_SUB)
        self.profile = {'step': lambda: StepProfile(args.force),
                        'ramp': lambda: RampProfile(args.force, args.ramp_rate),
                        'driver': lambda: DriverProfile(args.force, args.rise_s,
                                                        args.release_s)}[args.profile]()
        self.armed = False
        self.shift_seen = False
        self.report: Optional[DiagnosticStatus] = None

    def _on_phase(self, msg: String) -> None:
        self.phases.append(msg.data)
        if self.armed and self.report is None and msg.data != 'neutral':
            self.shift_seen = True

    def _on_report(self, msg: DiagnosticStatus) -> None:
        # A latched report of an earlier shift arrives before this shift has begun.
        if self.armed and self.shift_seen and self.report is None:
            self.report = msg

    def discover(self, spin: Any) -> bool:
        """
        Wait until the twin's phase publisher and command subscriber exist.

        :param spin: ``spin(seconds)`` processes callbacks for that long.
        :return: True when found within the discovery timeout.
        """
        deadline = time.monotonic() + self.args.discovery_timeout
        while True:
            if self.node.count_publishers(self.topic_phase) > 0 and \
                    self.node.count_subscribers(self.topic_force) > 0 and self.phases:
                return True
            if time.monotonic() >= deadline:
                return False
            spin(0.05)

    def reset(self, spin: Any) -> Optional[str]:
        """
        Call the twin's ``~/reset``.

        :return: None on success, else the reason.
        """
        client = self.node.create_client(Trigger, self.service_reset)
        if not client.wait_for_service(timeout_sec=self.args.discovery_timeout):
            return f'no reset service at {self.service_reset}'
        future = client.call_async(Trigger.Request())
        deadline = time.monotonic() + self.args.discovery_timeout
        while not future.done() and time.monotonic() < deadline:
            spin(0.02)
        if not future.done() or not future.result().success:
            return 'reset failed: ' + (future.result().message if future.done() else 'timeout')
        self.phases.clear()
        return None

    def run(self, spin: Any) -> Optional[DiagnosticStatus]:
        """
        Publish the profile until the report arrives (and the driver released) or timeout.

        :param spin: ``spin(seconds)`` processes callbacks for that long.
        :return: the shift report, or None on timeout.
        """
        self.armed = True
        period = 1.0 / self.args.rate_hz
        t0 = time.monotonic()
        done_at = None
        while True:
            t = time.monotonic() - t0
            phase = Phase.from_name(self.phases[-1]) if self.phases else Phase.NEUTRAL
            if self.report is not None and done_at is None:
                done_at = t
                phase = Phase.CLASH if 'clash' in self.phases else Phase.ENGAGED
            force = self.profile(t, phase).knob_force_n
            if done_at is not None and self.args.profile != 'driver':
                force = 0.0
            self.pub.publish(Float64(data=float(force)))
            if done_at is not None and (self.args.profile != 'driver' or force == 0.0):
                return self.report
            if done_at is None and t > self.args.timeout:
                self.pub.publish(Float64(data=0.0))
                return None
            spin(max(0.0, t0 + t + period - time.monotonic()))


def format_report(status: DiagnosticStatus) -> str:
    """
    Return a shift report as aligned key/value lines.

    :param status: the ``shift_report`` message.
    :return: the text, headed by the summary.
    """
    width = max((len(kv.key) for kv in status.values), default=0)
    lines = [status.message]
    lines += [f'  {kv.key:<{width}}  {kv.value if kv.value != "" else "-"}'
              for kv in status.values]
    return '\n'.join(lines)


def report_json(status: DiagnosticStatus) -> Dict[str, Any]:
    """
    Return a shift report as a JSON-ready dict (values parsed back to numbers).

    :param status: the ``shift_report`` message.
    :return: key -> value, plus ``summary``.
    """
    out = parse_report([(kv.key, kv.value) for kv in status.values])
    out = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
           for k, v in out.items()}
    out['summary'] = status.message
    return out


def exit_code(status: Optional[DiagnosticStatus]) -> int:
    """
    Return the exit code of an outcome.

    :param status: the report, or None after a timeout.
    :return: 0 engaged, 1 clash or aborted, 2 timeout.
    """
    if status is None:
        return EXIT_TIMEOUT
    outcome = next((kv.value for kv in status.values if kv.key == 'outcome'), '')
    return EXIT_ENGAGED if outcome == 'engaged' else EXIT_CLASH


@pipe_safe
def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``synchro_shift``; see :func:`build_parser` and :func:`exit_code`."""
    argv = list(sys.argv if argv is None else ['synchro_shift', *argv])
    args = build_parser().parse_args(remove_ros_args(argv)[1:])
    problem = _check(args)
    if problem:
        print(f'synchro_shift: {problem}', file=sys.stderr)
        return 2
    stop = threading.Event()
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    node = rclpy.create_node('synchro_shift')
    executor = SingleThreadedExecutor()
    executor.add_node(node)

    def spin(seconds: float) -> None:
        if stop.is_set():
            raise KeyboardInterrupt
        end = time.monotonic() + seconds
        executor.spin_once(timeout_sec=max(seconds, 0.0))
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=max(end - time.monotonic(), 0.0))

    commander = ShiftCommander(node, args)
    try:
        return _run(commander, args, spin)
    except KeyboardInterrupt:
        print('synchro_shift: interrupted', file=sys.stderr)
        return 2
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def _run(commander: ShiftCommander, args: argparse.Namespace, spin: Any) -> int:
    if not commander.discover(spin):
        print(f'synchro_shift: no twin found at {args.namespace} (no publisher of '
              f'{commander.topic_phase} within {args.discovery_timeout:g} s)', file=sys.stderr)
        return EXIT_TIMEOUT
    if args.reset:
        problem = commander.reset(spin)
        if problem:
            print(f'synchro_shift: {problem}', file=sys.stderr)
            return EXIT_TIMEOUT
    elif commander.phases[-1] != 'neutral':
        print(f'synchro_shift: the twin at {args.namespace} is in phase '
              f'{commander.phases[-1]}, not neutral; pass --reset', file=sys.stderr)
        return EXIT_TIMEOUT
    status = commander.run(spin)
    if status is None:
        last = commander.phases[-1] if commander.phases else 'unknown'
        print(f'synchro_shift: timeout: no shift outcome within {args.timeout:g} s '
              f'(phase {last})', file=sys.stderr)
        return EXIT_TIMEOUT
    if args.json:
        print(json.dumps(report_json(status)))
    else:
        print(format_report(status))
    return exit_code(status)


if __name__ == '__main__':
    sys.exit(main())
