"""
Benchmark the session recorder side by side with a bare raw subscriber.

One publisher process sends sensor_msgs/JointState at ``--rate`` Hz on ``--topics``
topics. At the same time, in separate processes: a bare ``raw=True`` subscriber that
does nothing with the bytes, and ``synchro_record`` with zstd, lz4 and none, plus one
more zstd recorder that is killed with SIGKILL at the end. Printed: CPU share of each
process over the same window (and the ratio recorder / bare), bytes per second of
session per compression, and the data lost on SIGKILL after recovery.

Run: ``python benchmarks/bench_recorder.py [--duration 10] [--rate 1000] [--topics 1]``
(with the ROS environment of the README; uses ROS_DOMAIN_ID, default 79).
"""

import argparse
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

REPO_ROOT = Path(__file__).resolve().parents[1]
TICKS_PER_S = os.sysconf('SC_CLK_TCK')


def _cpu_s(pid: int) -> float:
    """Return user+system CPU time [s] of a process from /proc."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS_PER_S


def _env() -> dict:
    env = dict(os.environ)
    env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    env.setdefault('ROS_DOMAIN_ID', '79')
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONPATH'] = str(REPO_ROOT)
    env['PYTHONUNBUFFERED'] = '1'
    return env


def _spawn(args: list) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, *args], env=_env(), cwd=REPO_ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_line(proc: subprocess.Popen, prefix: str) -> str:
    while True:
        line = proc.stdout.readline()
        if line.startswith(prefix):
            return line.strip()
        if not line:
            raise RuntimeError(f'process ended: {proc.stderr.read()[-2000:]}')


def _publisher(args: argparse.Namespace) -> None:
    """Publish JointState on each topic at the rate until SIGTERM."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState
    rclpy.init()
    node = rclpy.create_node('bench_publisher')
    pubs = [node.create_publisher(JointState, t, QoSProfile(depth=1000)) for t in args.names]
    msg = JointState(name=['clutch_gear', 'synchro_ring', 'sleeve', 'output_shaft', 'driveline'],
                     position=[0.0] * 5, velocity=[0.0] * 5, effort=[0.0] * 5)
    t0 = time.monotonic()
    sent = [0]

    def tick() -> None:
        due = int((time.monotonic() - t0) * args.rate) + 1
        while sent[0] < due:
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.position[0] = float(sent[0])
            for pub in pubs:
                pub.publish(msg)
            sent[0] += 1

    node.create_timer(1.0 / args.rate, tick)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.spin()


def _bare(args: argparse.Namespace) -> None:
    """Subscribe raw to the topics and discard the bytes (the cost floor)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('bench_bare')
    count = [0]

    def on_message(data: bytes, info: dict) -> None:
        count[0] += 1

    for topic in args.names:
        node.create_subscription(JointState, topic, on_message, QoSProfile(depth=1000),
                                 raw=True)
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    print('ready', flush=True)
    while not stop:
        executor.spin_once(timeout_sec=0.1)
    print(json.dumps({'received': count[0]}), flush=True)


def _run(args: argparse.Namespace) -> None:
    from synchro_ros.io.session_reader import read_summary, recover
    topics = [f'/bench/joint_states_{i}' for i in range(args.topics)]
    work = Path(tempfile.mkdtemp(prefix='bench_recorder_'))
    procs = {'bare': _spawn([__file__, 'bare', *topics])}
    paths = {}
    for name, compression in (('zstd', 'zstd'), ('lz4', 'lz4'), ('none', 'none'),
                              ('killed', 'zstd')):
        procs[name] = _spawn(['-m', 'synchro_ros.ros.record_node', '-o', str(work / name),
                              '--compression', compression, *topics])
        paths[name] = Path(_wait_line(procs[name], 'recording to ').split(' ', 2)[2])
    _wait_line(procs['bare'], 'ready')
    publisher = _spawn([__file__, 'publish', *topics, '--rate', str(args.rate)])
    time.sleep(3.0)  # discovery and subscription of every recorder
    cpu0 = {n: _cpu_s(p.pid) for n, p in procs.items()}
    t0 = time.monotonic()
    time.sleep(args.duration)
    cpu1 = {n: _cpu_s(p.pid) for n, p in procs.items()}
    window = time.monotonic() - t0
    kill_ns = time.time_ns()
    procs['killed'].send_signal(signal.SIGKILL)
    for name in ('bare', 'zstd', 'lz4', 'none'):
        procs[name].send_signal(signal.SIGINT)
    outputs = {name: proc.communicate(timeout=30)[0] for name, proc in procs.items()}
    bare_received = json.loads(outputs['bare'].strip().splitlines()[-1])['received']
    publisher.terminate()
    publisher.communicate(timeout=10)
    share = {n: (cpu1[n] - cpu0[n]) / window for n in procs}
    print(f'load: {args.topics} topic(s) x {args.rate:.0f} Hz JointState, window {window:.1f} s')
    print(f'CPU share (one core = 100 %): bare raw subscriber {100 * share["bare"]:.1f} % '
          f'({bare_received} messages)')
    for name in ('zstd', 'lz4', 'none'):
        summary = read_summary(paths[name])
        rate = paths[name].stat().st_size / max(summary.duration_s, 1e-9)
        print(f'  recorder {name:<5} CPU {100 * share[name]:5.1f} % '
              f'({share[name] / max(share["bare"], 1e-9):.2f} x bare), '
              f'{rate / 1e3:8.1f} kB/s of session, {summary.message_count} messages '
              f'in {summary.duration_s:.1f} s')
    report = recover(paths['killed'], work / 'recovered.mcap')
    lost = (kill_ns - report.last_log_time_ns) / 1e9
    print(f'SIGKILL: recovered {report.message_count} messages, data lost before the kill '
          f'{lost:.3f} s (max_loss_s 1.0)')
    print(f'files in {work}')


def main() -> None:
    """Parse the role and run it."""
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('role', nargs='?', default='run', choices=['run', 'publish', 'bare'])
    parser.add_argument('names', nargs='*', help=argparse.SUPPRESS)
    parser.add_argument('--duration', type=float, default=10.0, help='window [s]')
    parser.add_argument('--rate', type=float, default=1000.0, help='messages/s per topic')
    parser.add_argument('--topics', type=int, default=1, help='number of topics')
    args = parser.parse_args()
    {'run': _run, 'publish': _publisher, 'bare': _bare}[args.role](args)


if __name__ == '__main__':
    main()
