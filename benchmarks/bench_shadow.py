"""
Benchmark the shadow twin against today's twin (figures, not assertions).

Three processes run side by side: a plant twin at 1 kHz with sensors on (the
"measurement"), a shadow twin (``shadow.enabled``, default 500 Hz tick) following the
plant's ``joint_states``, and a reference twin at 1 kHz stepping on commands as today.
This script commands the same shifts on plant and reference (70 N until the report, a
reset, 0.3 s in neutral, again) and measures over ``--window`` seconds per round
(fresh shadow and reference each round, ``--rounds`` rounds):

- CPU share of one core of the shadow and of the reference, and their ratio (goal ≤ 1.5);
- whether the shadow keeps real time: the rate of measured samples it takes (its
  ``/diagnostics``) against the rate of the plant's samples seen here, and the lag of
  each prediction on ``shadow/joint_states`` behind the newest plant sample seen here
  at that moment
  (p50/p99, ms);
- shifts followed (``shadow/report``) against shifts commanded.

Run: ``AMENT_PREFIX_PATH=.venv ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=86
.venv/bin/python benchmarks/bench_shadow.py [--window 10] [--rounds 2]``. The machine
load is printed with the figures.
"""

import argparse
import os
import statistics
import struct
import time
from typing import Dict, List

from bench_twin import cpu_s, percentile, start, stop, twin_cmd
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

STAMP = struct.Struct('<iI')
PLANT, SHADOW, REF = '/bs_plant', '/bs_shadow', '/bs_ref'
SENSORS = ('sensors.enabled:=true', 'sensors.speed_noise_rad_s:=0.3',
           'sensors.position_noise_m:=2e-5', 'sensors.force_noise_n:=4.0',
           'sensors.encoder_pulses_per_rev:=4096', 'sensors.latency_s:=0.004')
COMMON = ('mesh_angle_rad:=0.05', 'command_timeout_s:=0.0')
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200,
                    reliability=ReliabilityPolicy.BEST_EFFORT)


def stamp_s(data: bytes) -> float:
    """Return the header stamp of a raw JointState [s]."""
    sec, nanosec = STAMP.unpack_from(data, 4)
    return sec + nanosec * 1e-9


class Bench:
    """Commands plant and reference, watches the plant's and the shadow's streams."""

    def __init__(self) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('shadow_bench', context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.plant_samples, self.plant_latest = 0, 0.0
        self.lags: List[float] = []
        self.reports = {PLANT: 0, REF: 0}
        self.followed = 0
        self.status: Dict[str, str] = {}
        self.taken: List[tuple] = []     # (monotonic s, measurements taken) per status
        self.seen: List[tuple] = []      # (monotonic s, plant samples seen here) likewise
        n = self.node
        n.create_subscription(JointState, f'{PLANT}/joint_states', self._plant, STREAM,
                              raw=True)
        n.create_subscription(JointState, f'{SHADOW}/shadow/joint_states', self._shadow,
                              STREAM, raw=True)
        for ns in (PLANT, REF):
            n.create_subscription(DiagnosticStatus, f'{ns}/shift_report',
                                  lambda m, ns=ns: self._report(ns), LATCHED)
        n.create_subscription(DiagnosticStatus, f'{SHADOW}/shadow/report',
                              lambda m: self._followed(), LATCHED)
        n.create_subscription(DiagnosticArray, '/diagnostics', self._diag, 20)
        self.force = {ns: n.create_publisher(Float64, f'{ns}/shift_force', 10)
                      for ns in (PLANT, REF)}
        self.reset = {ns: n.create_client(Trigger, f'{ns}/synchro_twin/reset')
                      for ns in (PLANT, REF)}

    def _plant(self, data: bytes) -> None:
        self.plant_samples += 1
        self.plant_latest = stamp_s(data)

    def _shadow(self, data: bytes) -> None:
        self.lags.append((self.plant_latest - stamp_s(data)) * 1e3)

    def _report(self, ns: str) -> None:
        self.reports[ns] += 1

    def _followed(self) -> None:
        self.followed += 1

    def _diag(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            if s.hardware_id == f'{SHADOW}/synchro_twin' and s.name.endswith(': shadow'):
                self.status = {kv.key: kv.value for kv in s.values}
                now = time.monotonic()
                self.taken.append((now, int(self.status['measurements_taken'])))
                self.seen.append((now, self.plant_samples))

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def wait(self, predicate, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end and not predicate():
            self.executor.spin_once(timeout_sec=0.01)
        return predicate()

    def shift(self) -> None:
        """One shift on plant and reference, then both reset and 0.3 s in neutral."""
        before = dict(self.reports)
        end = time.monotonic() + 5.0
        while time.monotonic() < end and any(self.reports[ns] == before[ns] for ns in before):
            for pub in self.force.values():
                pub.publish(Float64(data=70.0))
            self.spin_for(0.01)
        self.spin_for(0.05)
        for ns, pub in self.force.items():
            pub.publish(Float64(data=0.0))
            future = self.reset[ns].call_async(Trigger.Request())
            self.executor.spin_until_future_complete(future, timeout_sec=5.0)
        self.spin_for(0.3)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def rate(series: List[tuple], t0: float, t1: float) -> float:
    """Return the rate of a counter between its first and last reading in [t0, t1] [1/s]."""
    inside = [(t, n) for t, n in series if t0 <= t <= t1]
    (ta, na), (tb, nb) = inside[0], inside[-1]
    return (nb - na) / (tb - ta)


def run_round(bench: Bench, window_s: float) -> Dict[str, float]:
    """Start a fresh shadow and reference, shift for ``window_s``, return the figures."""
    shadow = start(twin_cmd(SHADOW, *COMMON, 'shadow.enabled:=true',
                            f'shadow.joint_states_topic:={PLANT}/joint_states'))
    ref = start(twin_cmd(REF, *COMMON, 'publish_rate_hz:=1000.0'))
    try:
        assert bench.wait(lambda: bench.status and all(
            c.service_is_ready() for c in bench.reset.values()), 30.0), 'twins not found'
        bench.shift()                                    # warm-up shift
        bench.lags.clear()
        followed0, shifts0 = bench.followed, bench.reports[REF]
        c0 = {p.pid: cpu_s(p.pid) for p in (shadow, ref)}
        t0 = time.monotonic()
        while time.monotonic() - t0 < window_s:
            bench.shift()
        wall = time.monotonic() - t0
        cpu = {p.pid: (cpu_s(p.pid) - c0[p.pid]) / wall * 100.0 for p in (shadow, ref)}
        return {'shadow_cpu': cpu[shadow.pid], 'ref_cpu': cpu[ref.pid],
                'taken': rate(bench.taken, t0, t0 + wall),
                'plant': rate(bench.seen, t0, t0 + wall),
                'lag_p50': percentile(bench.lags, 0.5), 'lag_p99': percentile(bench.lags, 0.99),
                'followed': bench.followed - followed0, 'shifts': bench.reports[REF] - shifts0,
                'refused': sum(int(v) for k, v in bench.status.items()
                               if k.startswith('refused_'))}
    finally:
        stop(shadow)
        stop(ref)


def main() -> None:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--window', type=float, default=10.0)
    parser.add_argument('--rounds', type=int, default=2)
    args = parser.parse_args()
    plant = start(twin_cmd(PLANT, *COMMON, *SENSORS, 'publish_rate_hz:=1000.0',
                           'model.cone.friction_coefficient:=0.112'))
    bench = Bench()
    rows = []
    try:
        for k in range(args.rounds):
            row = run_round(bench, args.window)
            rows.append(row)
            print(f'round {k + 1}: shadow {row["shadow_cpu"]:.1f} % of a core, reference '
                  f'{row["ref_cpu"]:.1f} % (ratio {row["shadow_cpu"] / row["ref_cpu"]:.2f}); '
                  f'samples taken {row["taken"]:.0f}/s, plant {row["plant"]:.0f}/s seen here, '
                  f'refused '
                  f'{row["refused"]}; prediction lag p50 {row["lag_p50"]:.1f} ms, p99 '
                  f'{row["lag_p99"]:.1f} ms; shifts followed {row["followed"]} of '
                  f'{row["shifts"]}', flush=True)
    finally:
        bench.close()
        stop(plant)
    ratio = statistics.mean(r['shadow_cpu'] for r in rows) / statistics.mean(
        r['ref_cpu'] for r in rows)
    print(f"CPU ratio shadow / today's twin at 1 kHz: {ratio:.2f} (goal <= 1.5), "
          f'{len(rows)} rounds of {args.window:g} s; load {os.getloadavg()[0]:.2f} '
          f'{os.getloadavg()[1]:.2f} on {os.cpu_count()} cores')


if __name__ == '__main__':
    main()
