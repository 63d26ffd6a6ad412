"""
Soak synchro_twin: resident set over a long run at 1 kHz with a shift every ~2 s.

The twin runs in its own process at 1 kHz. This process commands a shift (70 N on
``shift_force`` until the ``shift_report``), calls ``~/reset``, and starts again about
every 2 s. VmRSS of the twin (``/proc/PID/status``) is sampled every 5 s. Printed:
RSS at minute 1 and at the end and the growth between them [%] (goal: flat, <= 5 %),
the shifts completed, the real-time factor over the whole run (joint_states stamps vs
wall time at this probe) and the machine load.

Run: ``AMENT_PREFIX_PATH=.venv ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=91
.venv/bin/python benchmarks/bench_soak.py [--duration 600] [--rate 1000]``.
"""

import argparse
import os
import statistics
import sys
import time
from typing import List, Optional, Tuple

from bench_twin import cpu_s, start, stop, twin_cmd
from diagnostic_msgs.msg import DiagnosticStatus
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
NS = '/bench_soak'


def rss_kib(pid: int) -> int:
    """Return the resident set of a process [KiB] (VmRSS)."""
    with open(f'/proc/{pid}/status') as status:
        for line in status:
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    raise RuntimeError(f'no VmRSS for pid {pid}')


class Commander:
    """Subscribe to joint_states (first and last only) and command shifts."""

    def __init__(self) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('bench_soak_probe', context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.first: Optional[Tuple[float, float]] = None
        self.last: Optional[Tuple[float, float]] = None
        self.count = 0
        self.reports = 0
        self.completed = 0
        n = self.node
        n.create_subscription(JointState, f'{NS}/joint_states', self._on_joints, 100)
        n.create_subscription(DiagnosticStatus, f'{NS}/shift_report', self._on_report, LATCHED)
        self.force = n.create_publisher(Float64, f'{NS}/shift_force', 10)
        self.reset = n.create_client(Trigger, f'{NS}/synchro_twin/reset')

    def _on_joints(self, msg: JointState) -> None:
        sample = (time.perf_counter(), msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
        if self.first is None:
            self.first = sample
        self.last = sample
        self.count += 1

    def _on_report(self, msg: DiagnosticStatus) -> None:
        self.reports += 1
        self.completed += any(kv.key == 'completed' and kv.value == 'true'
                              for kv in msg.values)

    def spin_for(self, seconds: float) -> None:
        end = time.perf_counter() + seconds
        while time.perf_counter() < end:
            self.executor.spin_once(timeout_sec=min(0.01, max(0.0, end - time.perf_counter())))

    def shift(self, budget_s: float) -> None:
        """Reset, then push 70 N until a report or the budget runs out; release."""
        future = self.reset.call_async(Trigger.Request())
        self.executor.spin_until_future_complete(future, timeout_sec=1.0)
        before = self.reports
        end = time.perf_counter() + budget_s
        while time.perf_counter() < end and self.reports == before:
            self.force.publish(Float64(data=70.0))
            self.spin_for(0.01)
        self.force.publish(Float64(data=0.0))

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def window_median(samples: List[Tuple[float, int]], t0: float, t1: float) -> float:
    """Return the median RSS of the samples taken between t0 and t1 [KiB]."""
    values = [r for t, r in samples if t0 <= t <= t1]
    return statistics.median(values) if values else float('nan')


def main() -> int:
    """Run the soak and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--duration', type=float, default=600.0, help='[s], default 600')
    parser.add_argument('--rate', type=float, default=1000.0, help='publish rate [Hz]')
    parser.add_argument('--period', type=float, default=2.0, help='shift period [s]')
    args = parser.parse_args()
    load0 = os.getloadavg()
    proc = start(twin_cmd(NS, f'publish_rate_hz:={args.rate}'))
    cmd = Commander()
    samples: List[Tuple[float, int]] = []
    shifts = 0
    try:
        while not (cmd.first and cmd.reset.service_is_ready()):
            cmd.spin_for(0.1)
            if proc.poll() is not None:
                raise RuntimeError('the twin exited')
        t0 = time.perf_counter()
        c0 = cpu_s(proc.pid)
        next_sample = t0
        while time.perf_counter() - t0 < args.duration:
            began = time.perf_counter()
            cmd.shift(budget_s=args.period * 0.75)
            shifts += 1
            while time.perf_counter() < began + args.period:
                if time.perf_counter() >= next_sample:
                    samples.append((time.perf_counter() - t0, rss_kib(proc.pid)))
                    next_sample += 5.0
                cmd.spin_for(0.05)
        wall = time.perf_counter() - t0
        cpu = (cpu_s(proc.pid) - c0) / wall
        samples.append((wall, rss_kib(proc.pid)))
    finally:
        cmd.close()
        stop(proc)
    load1 = os.getloadavg()
    minute1 = window_median(samples, 50.0, 70.0) if wall > 120 else samples[1][1]
    end = window_median(samples, wall - 20.0, wall)
    (w0, s0), (w1, s1) = cmd.first, cmd.last
    print(f'synchro_twin soak, {wall:.0f} s at {args.rate:g} Hz, a shift every '
          f'{args.period:g} s (load {load0[0]:.2f} -> {load1[0]:.2f}, '
          f'{os.cpu_count()} CPUs)')
    print(f'RSS: start {samples[0][1] / 1024:.1f} MiB, minute 1 {minute1 / 1024:.1f} MiB, '
          f'end {end / 1024:.1f} MiB, max {max(r for _, r in samples) / 1024:.1f} MiB; '
          f'growth minute 1 -> end {100 * (end / minute1 - 1):+.2f} % (goal <= 5 %)')
    print(f'shifts commanded {shifts}, reports {cmd.reports}, completed {cmd.completed}; '
          f'joint_states {cmd.count} ({(cmd.count - 1) / (w1 - w0):.1f} Hz), real-time '
          f'factor {(s1 - s0) / (w1 - w0):.4f}; twin CPU {100 * cpu:.1f} % of a core')
    print('RSS samples [s: MiB]: ' + ' '.join(
        f'{t:.0f}:{r / 1024:.1f}' for t, r in samples[::max(1, len(samples) // 12)]))
    return 0


if __name__ == '__main__':
    sys.exit(main())
