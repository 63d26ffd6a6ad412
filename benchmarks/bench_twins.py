"""
Benchmark several synchro_twin instances side by side with one (figures, not assertions).

Prints, measured in one run at ``--rate`` (500 Hz) over ``--window`` seconds each:

- one twin in its own process: achieved real-time factor and CPU share of a core;
- three namespaced twins in one process (``synchro_twin --namespaces /a,/b,/c``, one
  executor): each twin's real-time factor and publish rate, the process's CPU;
- three twins in three processes: each twin's real-time factor, the total CPU;
- the total CPU of each setup against three times the single twin.

The real-time factor is the simulated ``joint_states`` stamp span over the wall span at
this probe (raw subscriptions: only the stamp is decoded). The machine load
(``os.getloadavg()``) is printed next to the figures since other work shares the cores.

Run: ``AMENT_PREFIX_PATH=.venv ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=95
.venv/bin/python benchmarks/bench_twins.py [--rate 500] [--window 20] [--count 3]``.
"""

import argparse
import os
import sys
import time
from typing import Dict, List

from bench_twin import cpu_s, STAMP, start, stop, twin_cmd
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState


class StampProbe:
    """Raw joint_states subscriptions on several namespaces, in a private context."""

    def __init__(self, namespaces: List[str]) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('bench_twins_probe', context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.samples: Dict[str, List[tuple]] = {ns: [] for ns in namespaces}
        for ns in namespaces:
            self.node.create_subscription(JointState, f'{ns}/joint_states',
                                          self._sink(ns), 100,
                                          raw=True)

    def _sink(self, ns: str):
        samples = self.samples[ns]

        def on_raw(data: bytes) -> None:
            sec, nanosec = STAMP.unpack_from(data, 4)
            samples.append((time.perf_counter(), sec + nanosec * 1e-9))
        return on_raw

    def spin_for(self, seconds: float) -> None:
        end = time.perf_counter() + seconds
        while time.perf_counter() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def wait_all(self, timeout: float = 30.0) -> None:
        end = time.perf_counter() + timeout
        while not all(self.samples.values()) and time.perf_counter() < end:
            self.executor.spin_once(timeout_sec=0.05)
        if not all(self.samples.values()):
            missing = [ns for ns, s in self.samples.items() if not s]
            raise RuntimeError(f'no joint_states from {missing}')

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def run_setup(commands: List[List[str]], namespaces: List[str], window_s: float,
              warmup_s: float = 2.0) -> dict:
    """Start the processes, measure every twin's RTF and rate and the total CPU."""
    procs = [start(cmd) for cmd in commands]
    probe = StampProbe(namespaces)
    try:
        probe.wait_all()
        probe.spin_for(warmup_s)
        first = {ns: len(s) for ns, s in probe.samples.items()}
        c0, w0 = sum(cpu_s(p.pid) for p in procs), time.perf_counter()
        load0 = os.getloadavg()[0]
        probe.spin_for(window_s)
        c1, w1 = sum(cpu_s(p.pid) for p in procs), time.perf_counter()
        load1 = os.getloadavg()[0]
    finally:
        probe.close()
        for p in procs:
            stop(p)
    twins = {}
    for ns, samples in probe.samples.items():
        window = samples[first[ns]:]
        wall = window[-1][0] - window[0][0]
        twins[ns] = {'rtf': (window[-1][1] - window[0][1]) / wall,
                     'rate_hz': (len(window) - 1) / wall}
    return {'twins': twins, 'cpu': (c1 - c0) / (w1 - w0), 'load': (load0, load1)}


def describe(name: str, result: dict) -> str:
    """Return one line per setup."""
    each = ', '.join(f'{ns} rtf {t["rtf"]:.4f} ({t["rate_hz"]:.0f} Hz)'
                     for ns, t in result['twins'].items())
    return (f'{name}: {each}; CPU {100 * result["cpu"]:.1f} % of a core '
            f'(load {result["load"][0]:.2f} -> {result["load"][1]:.2f})')


def main() -> int:
    """Run the three setups and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--rate', type=float, default=500.0, help='publish rate [Hz]')
    parser.add_argument('--window', type=float, default=20.0, help='[s] per setup')
    parser.add_argument('--count', type=int, default=3, help='twins in the multi setups')
    args = parser.parse_args()
    rate = f'publish_rate_hz:={args.rate}'
    print(f'synchro_twin x {args.count} at {args.rate:g} Hz '
          f'(ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID")}, {os.cpu_count()} CPUs, '
          f'load {os.getloadavg()[0]:.2f})', flush=True)
    one = run_setup([twin_cmd('/bt_one', rate)], ['/bt_one'], args.window)
    print(describe('one twin', one), flush=True)
    names = [f'/bt_in{k}' for k in range(1, args.count + 1)]
    cmd = [sys.executable, '-m', 'synchro_ros.ros.twin_main', '--namespaces', ','.join(names),
           '--ros-args', '-p', rate]
    inproc = run_setup([cmd], names, args.window)
    print(describe(f'{args.count} twins, one process', inproc), flush=True)
    names = [f'/bt_px{k}' for k in range(1, args.count + 1)]
    procs = run_setup([twin_cmd(ns, rate) for ns in names], names, args.window)
    print(describe(f'{args.count} twins, {args.count} processes', procs), flush=True)
    for name, r in (('one process', inproc), (f'{args.count} processes', procs)):
        worst = min(t['rtf'] for t in r['twins'].values())
        print(f'{name}: CPU {r["cpu"] / one["cpu"]:.2f}x one twin '
              f'({r["cpu"] / (args.count * one["cpu"]):.2f}x {args.count} x one twin); '
              f'worst real-time factor {worst:.4f} (goal 1.00 +- 0.01)', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
