"""
Benchmark the live gearbox (``synchro_gearbox``) against the twin at 1 kHz (figures only).

Prints, measured side by side in one run, for each process: the real-time factor
achieved (simulated stamp span / wall span at a probe in this process), the
joint_states rate and p50/p99 inter-arrival interval, and its CPU share of one core:

- ``synchro_twin`` at 1 kHz (the single synchronizer, idle in neutral);
- ``synchro_gearbox`` at 1 kHz idle (in gear 3);
- ``synchro_gearbox`` at 1 kHz shifting: a helper process in this script requests
  1 -> 2 -> ... -> 6 -> 1 ... through ``gear_request`` throughout the window (one
  request every ``--shift-every`` seconds), so the window is mostly synchronizing.

The runs are interleaved ``--rounds`` times and averaged; the ratios gearbox / twin of
CPU, and the gearbox's real-time factor (goal 1.00 +- 0.01, CPU <= 2x the twin's) are
printed with the machine load and the run counts.

Run: ``AMENT_PREFIX_PATH=.venv ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=86
.venv/bin/python benchmarks/bench_gearbox_twin.py [--window 20] [--rounds 2]
[--shift-every 0.6]``.
"""

import argparse
import os
import statistics
import sys
import threading
import time
from typing import Dict, List

from bench_twin import load, measure_stream, twin_cmd   # benchmarks/ is on sys.path
from diagnostic_msgs.msg import DiagnosticStatus
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile
from std_msgs.msg import String


def gearbox_cmd(namespace: str, *params: str) -> List[str]:
    """Return the command line of a live gearbox in ``namespace``."""
    cmd = [sys.executable, '-m', 'synchro_ros.ros.gearbox_main', '--ros-args',
           '-r', f'__ns:={namespace}']
    for p in params:
        cmd += ['-p', p]
    return cmd


class Shifter:
    """Requests 1 -> 6 -> 1 ... on ``gear_request`` from a thread, in a context of its own."""

    def __init__(self, namespace: str, every_s: float) -> None:
        """Start requesting on ``<namespace>/gear_request`` every ``every_s`` seconds."""
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('bench_shifter', context=self.ctx)
        self.pub = self.node.create_publisher(String, f'{namespace}/gear_request', 10)
        self.engaged: List[float] = []   # total shift times of the engaged shifts [s]
        self.other = 0                   # shifts with another outcome
        self.node.create_subscription(DiagnosticStatus, f'{namespace}/shift_report',
                                      self._on_report, QoSProfile(
                                          depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.every_s, self.sent = every_s, 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _on_report(self, msg: DiagnosticStatus) -> None:
        values = {kv.key: kv.value for kv in msg.values}
        if values.get('outcome') == 'engaged':
            self.engaged.append(float(values['total_shift_time_s']))
        else:
            self.other += 1

    def _run(self) -> None:
        gears = ['2', '3', '4', '5', '6', '5', '4', '3', '2', '1']
        next_at = time.monotonic() + self.every_s
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.02)
            if time.monotonic() >= next_at:
                self.pub.publish(String(data=gears[self.sent % len(gears)]))
                self.sent += 1
                next_at += self.every_s

    def close(self) -> None:
        """Stop requesting; destroy the node."""
        self._stop.set()
        self._thread.join()
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def main() -> int:
    """Run the interleaved measurements and print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--window', type=float, default=20.0, help='seconds measured per run')
    ap.add_argument('--rounds', type=int, default=2, help='interleaved rounds')
    ap.add_argument('--shift-every', type=float, default=0.6,
                    help='seconds between gear requests in the shifting run')
    args = ap.parse_args()
    print(f'load before: {load()}', flush=True)
    cases = {
        'twin 1 kHz': (twin_cmd('/bgt_twin', 'publish_rate_hz:=1000'), '/bgt_twin', False),
        'gearbox 1 kHz idle': (gearbox_cmd('/bgt_idle', 'initial.gear:=3'), '/bgt_idle',
                               False),
        'gearbox 1 kHz shifting': (gearbox_cmd('/bgt_shift', 'initial.gear:=1'),
                                   '/bgt_shift', True),
    }
    runs: Dict[str, List[Dict[str, float]]] = {}
    requests, engaged, other = 0, [], 0
    for _ in range(args.rounds):
        for name, (cmd, ns, shifting) in cases.items():
            shifter = Shifter(ns, args.shift_every) if shifting else None
            try:
                runs.setdefault(name, []).append(
                    measure_stream(cmd, f'{ns}/joint_states', args.window, warmup_s=3.0))
            finally:
                if shifter is not None:
                    requests, other = requests + shifter.sent, other + shifter.other
                    engaged += shifter.engaged
                    shifter.close()
    out = {name: {k: statistics.fmean(r[k] for r in rs) for k in rs[0]}
           for name, rs in runs.items()}
    print(f'{"run":<24} {"rtf":>7} {"rate Hz":>8} {"p50 ms":>7} {"p99 ms":>7} '
          f'{"CPU":>6}  (mean of {args.rounds} runs of {args.window:g} s)')
    for name, r in out.items():
        print(f'{name:<24} {r["rtf"]:7.4f} {r["rate_hz"]:8.1f} {r["p50_ms"]:7.3f} '
              f'{r["p99_ms"]:7.3f} {r["cpu"] * 100:5.1f}%')
    twin = out['twin 1 kHz']['cpu']
    for name in ('gearbox 1 kHz idle', 'gearbox 1 kHz shifting'):
        r = out[name]
        print(f'{name}: real-time factor {r["rtf"]:.4f} (goal 1.00 +- 0.01: '
              f'{"met" if abs(r["rtf"] - 1) <= 0.01 else "missed"}), CPU {r["cpu"] / twin:.2f}x '
              f'the twin\'s (goal <= 2x: {"met" if r["cpu"] <= 2 * twin else "missed"})')
    mean = f'{statistics.fmean(engaged):.3f}' if engaged else '-'
    print(f'shifting runs: {requests} gear requests, {len(engaged)} shifts engaged (mean '
          f'total shift time {mean} s), {other} other outcomes')
    print('per-run rtf: ' + ', '.join(
        f'{name} ' + '/'.join(f'{r["rtf"]:.4f}' for r in rs) for name, rs in runs.items()))
    print(f'load after: {load()} (uptime: {os.popen("uptime").read().strip()})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
