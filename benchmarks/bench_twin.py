"""
Benchmark synchro_twin on the live graph (figures, not assertions).

Prints, measured side by side in one run:

- real-time factor achieved over 30 s at 500 Hz and over 60 s at 1 kHz (simulated
  stamp span / wall span at the probe);
- p50/p99 joint_states inter-arrival interval at 500 Hz and 1 kHz at the probe, and at
  1 kHz the publish interval seen by the twin itself (a publish-time log);
- CPU share of one core of the twin at 1 kHz against two bare rclpy nodes publishing
  the same 5-joint JointState at 1 kHz: one from an rclpy steady timer (the plain
  rclpy way), one from the twin's own stepping thread (``twin_core.StepLoop``), and
  the twin with ``recording.enabled:=true`` (a temporary directory) against the twin
  without; these four runs are interleaved ``--rounds`` times and averaged;
- command-to-effect latency from another process: publish a knob force, wait for the
  first joint_states whose sleeve effort shows it (rigid linkage), p50/p99;
- the real-time factor while another process floods ``shift_force``.

``--load N`` runs N busy-loop processes beside the twin for the whole benchmark (a
loaded machine, reproducibly); ``--only latency`` (or ``burst``, or ``cpu``: the CPU
comparisons) measures that alone.

Run: ``AMENT_PREFIX_PATH=.venv ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=85
.venv/bin/python benchmarks/bench_twin.py [--rtf-duration 30] [--duration-1k 60]
[--window 10] [--rounds 2] [--load N]
[--only latency|burst|cpu]``. The machine load is printed with the figures.
"""

import argparse
import json
import os
import signal
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

STAMP = struct.Struct('<iI')
EFFORT = struct.Struct('<d')
JOINTS = ['clutch_gear', 'synchro_ring', 'sleeve', 'output_shaft', 'driveline']


REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def start(cmd: List[str]) -> subprocess.Popen:
    """Start a child in its own process group (the package from this source tree)."""
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [REPO_ROOT, env.get('PYTHONPATH')]))
    return subprocess.Popen(cmd, env=env, start_new_session=True, cwd=REPO_ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def stop(proc: subprocess.Popen) -> None:
    """SIGINT, then SIGKILL."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def twin_cmd(namespace: str, *params: str) -> List[str]:
    """Return the command line of a twin in ``namespace``."""
    cmd = [sys.executable, '-m', 'synchro_ros.ros.twin_main', '--ros-args',
           '-r', f'__ns:={namespace}']
    for p in params:
        cmd += ['-p', p]
    return cmd


def cpu_s(pid: int) -> float:
    """Return user + system CPU seconds of a process (Linux /proc)."""
    with open(f'/proc/{pid}/stat') as stat:
        fields = stat.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def percentile(values: List[float], q: float) -> float:
    """Return the q-quantile (0..1) of values, nearest rank."""
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, int(round(q * (len(ordered) - 1)))))]


class Probe:
    """Subscriber and command publisher in a private context."""

    def __init__(self, topic: str, command_topic: Optional[str] = None,
                 raw: bool = False, depth: int = 100) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('bench_probe', context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.samples: List[tuple] = []
        # raw: only the stamp is read from the CDR bytes, so the probe (Python too, on
        # the same cores) costs less and disturbs the intervals it measures less.
        self.node.create_subscription(JointState, topic,
                                      self._on_raw if raw else self._on_msg, depth, raw=raw)
        self.pub = self.node.create_publisher(Float64, command_topic, 10) \
            if command_topic else None

    def _on_msg(self, msg: JointState) -> None:
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        effort = msg.effort[2] if len(msg.effort) > 2 else 0.0
        self.samples.append((time.perf_counter(), stamp, effort))

    def _on_raw(self, data: bytes) -> None:
        sec, nanosec = STAMP.unpack_from(data, 4)   # after the CDR encapsulation header
        # The twin's effort array (5 doubles) ends the message: effort[2] is the sleeve's.
        effort = EFFORT.unpack_from(data, len(data) - 24)[0]
        self.samples.append((time.perf_counter(), sec + nanosec * 1e-9, effort))

    def spin_for(self, seconds: float) -> None:
        end = time.perf_counter() + seconds
        while time.perf_counter() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def wait_first(self, timeout: float = 20.0) -> None:
        end = time.perf_counter() + timeout
        while not self.samples and time.perf_counter() < end:
            self.executor.spin_once(timeout_sec=0.05)
        if not self.samples:
            raise RuntimeError('no joint_states received')

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def measure_stream(cmd: List[str], topic: str, window_s: float, warmup_s: float = 2.0
                   ) -> Dict[str, float]:
    """Run a publisher process; measure intervals, simulated rate and its CPU share."""
    proc = start(cmd)
    probe = Probe(topic, raw=True)
    try:
        probe.wait_first()
        probe.spin_for(warmup_s)
        first = len(probe.samples)
        c0, w0 = cpu_s(proc.pid), time.perf_counter()
        probe.spin_for(window_s)
        c1, w1 = cpu_s(proc.pid), time.perf_counter()
        window = probe.samples[first:]
    finally:
        probe.close()
        stop(proc)
    arrivals = [w for w, _, _ in window]
    intervals = [b - a for a, b in zip(arrivals, arrivals[1:])]
    wall = arrivals[-1] - arrivals[0]
    return {'rate_hz': (len(window) - 1) / wall,
            'rtf': (window[-1][1] - window[0][1]) / wall,
            'p50_ms': percentile(intervals, 0.5) * 1e3,
            'p99_ms': percentile(intervals, 0.99) * 1e3,
            'max_ms': max(intervals) * 1e3,
            'cpu': (c1 - c0) / (w1 - w0)}


def measure_latency(samples: int, rate_hz: float) -> Dict[str, float]:
    """Command-to-effect latency from this process to the twin and back [ms]."""
    proc = start(twin_cmd('/bench_lat', f'publish_rate_hz:={rate_hz}',
                          'model.linkage.stiffness_n_per_m:=0.0', 'command_timeout_s:=0.0'))
    # Raw and a short queue: a probe that falls behind 1000 JointState/s on a loaded
    # machine would otherwise measure its own backlog (~100 ms at depth 100).
    probe = Probe('/bench_lat/joint_states', '/bench_lat/shift_force', raw=True, depth=2)
    latencies = []
    try:
        probe.wait_first()
        while probe.node.count_subscribers('/bench_lat/shift_force') == 0:
            probe.spin_for(0.05)
        probe.spin_for(1.0)
        sign = 1.0
        for _ in range(samples):
            sign = -sign
            start_n = len(probe.samples)
            t0 = time.perf_counter()
            probe.pub.publish(Float64(data=2.0 * sign))   # below the neutral holding force
            end = t0 + 1.0
            while time.perf_counter() < end:
                probe.executor.spin_once(timeout_sec=0.001)
                hit = next((w for w, _, e in probe.samples[start_n:] if e * sign > 1.0), None)
                if hit is not None:
                    latencies.append(hit - t0)
                    break
            probe.spin_for(0.03)
    finally:
        probe.close()
        stop(proc)
    return {'n': len(latencies), 'p50_ms': percentile(latencies, 0.5) * 1e3,
            'p99_ms': percentile(latencies, 0.99) * 1e3, 'max_ms': max(latencies) * 1e3}


def measure_burst(window_s: float, force_n: float = 5.0) -> Dict[str, float]:
    """Real-time factor of a 500 Hz twin while this process floods shift_force."""
    proc = start(twin_cmd('/bench_burst', 'publish_rate_hz:=500'))
    probe = Probe('/bench_burst/joint_states', '/bench_burst/shift_force')
    try:
        probe.wait_first()
        probe.spin_for(1.0)
        first, sent = len(probe.samples), 0
        t0 = time.perf_counter()
        msg = Float64(data=force_n)   # below the neutral holding force: no shift starts
        while time.perf_counter() - t0 < window_s:
            for _ in range(50):
                probe.pub.publish(msg)
            sent += 50
            probe.executor.spin_once(timeout_sec=0.0)
        wall = time.perf_counter() - t0
        probe.spin_for(0.2)
        window = probe.samples[first:]
    finally:
        probe.close()
        stop(proc)
    return {'rate': sent / wall,
            'rtf': (window[-1][1] - window[0][1]) / (window[-1][0] - window[0][0])}


def bare_publisher(rate_hz: float, loop: str) -> int:
    """
    Publish a 5-joint JointState at ``rate_hz`` (the baseline).

    ``loop`` ``timer``: from an rclpy steady timer (the plain rclpy way); ``thread``:
    from the twin's own stepping thread (``twin_core.StepLoop``), the executor idle.
    """
    rclpy.init()
    node = rclpy.create_node('bare_publisher')
    pub = node.create_publisher(JointState, '/bench_bare/joint_states', 10)
    msg = JointState(name=list(JOINTS))
    steady = Clock(clock_type=ClockType.STEADY_TIME)

    def tick() -> None:
        ns = time.time_ns()
        msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 10 ** 9, ns % 10 ** 9
        msg.position = [0.1, 0.2, 0.3, 0.4, 0.5]
        msg.velocity = [1.0, 2.0, 3.0, 4.0, 5.0]
        msg.effort = [0.0, 0.0, 0.0, 0.0, 0.0]
        pub.publish(msg)

    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stepper = None
    if loop == 'timer':
        node.create_timer(1.0 / rate_hz, tick, clock=steady)
    else:
        from synchro_ros.ros.twin_core import StepLoop
        stepper = StepLoop(tick, 1.0 / rate_hz, print)
        stepper.start()
    try:
        executor.spin()
    except KeyboardInterrupt:
        pass
    finally:
        if stepper is not None:
            stepper.stop()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def instrumented_twin(stats_path: str, ros_args: List[str]) -> int:
    """
    Run synchro_twin with a publish-time log; write its intervals to ``stats_path``.

    The wrapper adds one ``perf_counter()`` per publish period: the intervals seen by
    the twin itself, free of the probe's own scheduling delays.
    """
    from synchro_ros.ros import twin_main, twin_node
    stamps: List[float] = []
    advance = twin_node.TwinNode._advance

    def timed_advance(self, command) -> bool:
        done = advance(self, command)
        stamps.append(time.perf_counter())
        return done

    twin_node.TwinNode._advance = timed_advance
    code = twin_main.main(ros_args)
    stamps = [t for t in stamps if t > stamps[0] + 2.0]   # past the warm-up
    intervals = [b - a for a, b in zip(stamps, stamps[1:])]
    with open(stats_path, 'w') as out:
        json.dump({'p50_ms': percentile(intervals, 0.5) * 1e3,
                   'p99_ms': percentile(intervals, 0.99) * 1e3,
                   'max_ms': max(intervals) * 1e3, 'n': len(intervals)}, out)
    return code


def compare_cpu(window_s: float, rounds: int) -> Dict[str, Dict[str, float]]:
    """
    Measure the CPU of the twin, the twin recording and two bare publishers at 1 kHz.

    The four runs are interleaved, ``rounds`` times, so that a change in the machine's
    speed over the minutes of the benchmark hits all of them alike; the figures of a
    run are averaged over the rounds.
    """
    me = [sys.executable, os.path.abspath(__file__)]
    runs: Dict[str, List[Dict[str, float]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        cases = {
            'twin': (twin_cmd('/bench_cpu', 'publish_rate_hz:=1000'), '/bench_cpu'),
            'twin, recording': (twin_cmd('/bench_rec', 'publish_rate_hz:=1000',
                                         'recording.enabled:=true',
                                         f'recording.directory:={tmp}'), '/bench_rec'),
            'bare, rclpy timer': (me + ['--bare-publisher', '1000', 'timer'], '/bench_bare'),
            'bare, stepping thread': (me + ['--bare-publisher', '1000', 'thread'],
                                      '/bench_bare'),
        }
        for _ in range(rounds):
            for name, (cmd, ns) in cases.items():
                runs.setdefault(name, []).append(
                    measure_stream(cmd, f'{ns}/joint_states', window_s))
        size = sum(os.path.getsize(os.path.join(tmp, f)) for f in os.listdir(tmp))
    out = {name: {k: statistics.fmean(r[k] for r in rs) for k in rs[0]}
           for name, rs in runs.items()}
    out['twin, recording']['mb'] = size / 1e6
    return out


def main() -> int:
    """Run every measurement and print the figures."""
    if sys.argv[1:2] == ['--instrumented-twin']:
        return instrumented_twin(sys.argv[2], sys.argv[3:])
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--rtf-duration', type=float, default=30.0, help='500 Hz run [s]')
    parser.add_argument('--duration-1k', type=float, default=60.0, help='1 kHz run [s]')
    parser.add_argument('--window', type=float, default=10.0)
    parser.add_argument('--latency-samples', type=int, default=200)
    parser.add_argument('--rounds', type=int, default=2,
                        help='interleaved rounds of the CPU comparisons')
    parser.add_argument('--load', type=int, default=0,
                        help='busy-loop processes beside the twin')
    parser.add_argument('--only', choices=['latency', 'burst', 'cpu'],
                        help='only this measurement')
    parser.add_argument('--bare-publisher', nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.bare_publisher:
        return bare_publisher(float(args.bare_publisher[0]), args.bare_publisher[1])
    # Each in a session of its own, as independent work is: with autogroup scheduling a
    # session shares one CPU share, and busy loops in the benchmark's own session would
    # load the probe, not the machine.
    busy = [subprocess.Popen([sys.executable, '-c', 'while True: pass'],
                             start_new_session=True) for _ in range(args.load)]
    try:
        if busy:
            time.sleep(5.0)     # let the load average show them
        return run_all(args)
    finally:
        for proc in busy:
            proc.kill()
            proc.wait()


def print_latency(samples: int) -> None:
    """Measure and print the command-to-effect latency at 1 kHz."""
    lat = measure_latency(samples, 1000.0)
    print(f'command-to-effect latency at 1 kHz ({lat["n"]} samples): p50 {lat["p50_ms"]:.2f} '
          f'ms, p99 {lat["p99_ms"]:.2f} ms, max {lat["max_ms"]:.1f} ms; load {load()}',
          flush=True)


def print_burst(window_s: float) -> None:
    """Measure and print the real-time factor under a command flood."""
    burst = measure_burst(window_s)
    print(f'command burst of {burst["rate"]:.0f} commands/s from another process: twin '
          f'real-time factor {burst["rtf"]:.4f}; load {load()}', flush=True)


def run_all(args: argparse.Namespace) -> int:
    """Run the measurements asked for and print the figures."""
    print(f'synchro_twin benchmark (ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID")}, '
          f'{os.cpu_count()} CPUs, {args.load} busy loops beside, load {load()})', flush=True)
    if args.only == 'latency':
        print_latency(args.latency_samples)
        return 0
    if args.only == 'burst':
        print_burst(args.window)
        return 0
    if args.only == 'cpu':
        print_cpu(args.window, args.rounds)
        return 0
    rtfs = print_realtime(args)
    print_cpu(args.window, args.rounds)
    print_latency(args.latency_samples)
    print_burst(args.window)
    if statistics.fmean(rtfs) < 0.99:
        print('note: the twin fell behind real time on this machine', flush=True)
    return 0


def print_realtime(args: argparse.Namespace) -> List[float]:
    """Print real-time factor and publish intervals at 500 Hz and 1 kHz; return the rtfs."""
    r = measure_stream(twin_cmd('/bench500', 'publish_rate_hz:=500'), '/bench500/joint_states',
                       args.rtf_duration)
    print(f'real-time factor over {args.rtf_duration:g} s at 500 Hz: {r["rtf"]:.4f} '
          f'(goal 1.00 +- 0.01); rate {r["rate_hz"]:.1f} Hz', flush=True)
    print(f'500 Hz publish interval: p50 {r["p50_ms"]:.3f} ms, p99 {r["p99_ms"]:.3f} ms, '
          f'max {r["max_ms"]:.1f} ms; twin CPU {100 * r["cpu"]:.1f} % of a core', flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        stats = os.path.join(tmp, 'stats.json')
        cmd = [sys.executable, os.path.abspath(__file__), '--instrumented-twin', stats,
               *twin_cmd('/bench1k', 'publish_rate_hz:=1000')[3:]]
        twin = measure_stream(cmd, '/bench1k/joint_states', args.duration_1k)
        with open(stats) as f:
            inside = json.load(f)
    print(f'real-time factor over {args.duration_1k:g} s at 1 kHz: {twin["rtf"]:.4f} '
          f'(goal 1.00 +- 0.01); load {load()}', flush=True)
    print(f'1 kHz publish interval: p50 {twin["p50_ms"]:.3f} ms, p99 {twin["p99_ms"]:.3f} ms, '
          f'max {twin["max_ms"]:.1f} ms; rate {twin["rate_hz"]:.1f} Hz, rtf {twin["rtf"]:.4f}',
          flush=True)
    print(f'1 kHz publish interval at the twin itself: p50 {inside["p50_ms"]:.3f} ms, p99 '
          f'{inside["p99_ms"]:.3f} ms, max {inside["max_ms"]:.1f} ms (goal p99 <= 2 ms)',
          flush=True)
    return [r['rtf'], twin['rtf']]


def print_cpu(window_s: float, rounds: int) -> None:
    """Print the CPU of the twin against the bare publishers and with recording on."""
    cpu = compare_cpu(window_s, rounds)
    plain, rec = cpu['twin'], cpu['twin, recording']
    for name in ('bare, rclpy timer', 'bare, stepping thread'):
        bare = cpu[name]
        print(f'CPU at 1 kHz: twin {100 * plain["cpu"]:.1f} %, bare JointState publisher '
              f'({name[6:]}) {100 * bare["cpu"]:.1f} % of a core; ratio '
              f'{plain["cpu"] / bare["cpu"]:.2f}x (goal <= 1.5x); bare p50 '
              f'{bare["p50_ms"]:.3f} ms, p99 {bare["p99_ms"]:.3f} ms', flush=True)
    print(f'CPU at 1 kHz with recording on: {100 * rec["cpu"]:.1f} % of a core, '
          f'{rec["cpu"] / plain["cpu"] - 1:+.1%} against the twin without (goal <= +30 %), '
          f'{100 * (rec["cpu"] - plain["cpu"]):+.1f} points; rtf {rec["rtf"]:.4f}, p99 '
          f'{rec["p99_ms"]:.3f} ms, {rec["mb"]:.1f} MB written; load {load()}', flush=True)


def load() -> str:
    """Return the 1/5/15-minute load averages (other work shares the cores)."""
    return '/'.join(f'{x:.2f}' for x in os.getloadavg())


if __name__ == '__main__':
    sys.exit(main())
