"""
Benchmark the twin's live view (Foxglove WebSocket server): CPU at 1 kHz, with and without.

Prints the CPU share of one core of ``synchro_twin`` at ``publish_rate_hz:=1000`` in three
variants, interleaved ``--rounds`` times (each run a fresh twin process, measured over
``--window`` s after ``--warmup`` s):

- ``off``: ``foxglove.enabled`` false (the default);
- ``idle``: the server running, no client;
- ``client``: the server and one client (another process speaking the Foxglove WebSocket
  protocol with ``websockets``) subscribed to every channel; the messages it received
  per second are printed too.

With ``--max-rate HZ`` a fourth variant, ``capped``, is the client with
``foxglove.max_rate_hz:=HZ``.

Ratios are against ``off`` (goal: ``client`` at most +30 %). By default no ROS subscriber
runs, which isolates the live view against the smallest base (publishing to nobody);
``--ros-probe`` adds, in every variant, a subscriber to ``joint_states`` in another
process (raw CDR, as ``bench_twin.py``'s probe), the usual situation of a twin with a
consumer on the graph. The machine load is printed with the figures.

Run: ``AMENT_PREFIX_PATH=.venv ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=86
.venv/bin/python benchmarks/bench_live_view.py [--rounds 3] [--window 15] [--ros-probe]``.
"""

import argparse
import asyncio
import json
import os
import socket
import statistics
import subprocess
import sys
import time
from typing import Dict, List

from bench_twin import cpu_s, stop   # the same process helpers (benchmarks/ is on sys.path)

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SUBPROTOCOLS = ['foxglove.sdk.v1', 'foxglove.websocket.v1']


def start(cmd: List[str], stdout: int = subprocess.DEVNULL) -> subprocess.Popen:
    """Start a child in its own process group (the package from this source tree)."""
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [REPO_ROOT, env.get('PYTHONPATH')]))
    return subprocess.Popen(cmd, env=env, start_new_session=True, cwd=REPO_ROOT,
                            stdout=stdout, stderr=subprocess.DEVNULL, text=True)


def free_port() -> int:
    """Return a TCP port free on 127.0.0.1 now."""
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


async def _client(port: int, seconds: float) -> Dict[str, int]:
    import websockets
    deadline = time.monotonic() + 60.0
    while True:
        try:
            ws = await websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=SUBPROTOCOLS)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.2)
    counts: Dict[str, int] = {'messages': 0}
    end = None
    async with ws:
        while end is None or time.monotonic() < end:
            try:
                frame = await asyncio.wait_for(ws.recv(), 1.0)
            except asyncio.TimeoutError:
                continue
            if isinstance(frame, str):
                op = json.loads(frame)
                if op['op'] == 'advertise':
                    subs = [{'id': c['id'], 'channelId': c['id']} for c in op['channels']]
                    await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))
                    end = time.monotonic() + seconds
            else:
                counts['messages'] += 1
    return counts


def client_main(port: int, seconds: float) -> int:
    """Run one client for ``seconds`` after subscribing; print its message count."""
    print(json.dumps(asyncio.run(_client(port, seconds))), flush=True)
    return 0


def probe_main(topic: str, seconds: float) -> int:
    """Subscribe to ``topic`` (raw CDR) for ``seconds``; print the message count."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    rclpy.init()
    node = rclpy.create_node('bench_live_probe')
    count = [0]
    node.create_subscription(JointState, topic, lambda _: count.__setitem__(0, count[0] + 1),
                             100, raw=True)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.1)
    print(json.dumps({'messages': count[0]}), flush=True)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def run(variant: str, warmup_s: float, window_s: float, ros_probe: bool,
        max_rate_hz: float = 0.0) -> Dict[str, float]:
    """Run one twin at 1 kHz in ``variant``; return its CPU share and the client's rate."""
    port = free_port()
    params = ['publish_rate_hz:=1000.0', f'foxglove.enabled:={str(variant != "off").lower()}',
              f'foxglove.port:={port}', f'foxglove.max_rate_hz:={max_rate_hz}']
    cmd = [sys.executable, '-m', 'synchro_ros.ros.twin_main', '--ros-args',
           '-r', f'__ns:=/bench_live_{variant}']
    for p in params:
        cmd += ['-p', p]
    twin = start(cmd)
    client = probe = None
    try:
        if ros_probe:
            probe = start([sys.executable, os.path.abspath(__file__), '--ros-probe-run',
                           f'/bench_live_{variant}/joint_states', str(warmup_s + window_s)],
                          stdout=subprocess.PIPE)
        if variant in ('client', 'capped'):
            client = start([sys.executable, os.path.abspath(__file__), '--client', str(port),
                            str(warmup_s + window_s + 2.0)], stdout=subprocess.PIPE)
        time.sleep(warmup_s)
        c0, w0 = cpu_s(twin.pid), time.perf_counter()
        time.sleep(window_s)
        c1, w1 = cpu_s(twin.pid), time.perf_counter()
        if twin.poll() is not None:
            raise RuntimeError(f'the twin ({variant}) exited with {twin.returncode}')
        rate = 0.0
        if client is not None:
            out, _ = client.communicate(timeout=window_s + 60.0)
            rate = json.loads(out)['messages'] / (warmup_s + window_s + 2.0)
        if probe is not None:
            probe.communicate(timeout=60.0)
    finally:
        for child in (client, probe):
            if child is not None:
                stop(child)
        stop(twin)
    return {'cpu': (c1 - c0) / (w1 - w0), 'rate': rate}


def main() -> int:
    """Run the interleaved rounds and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--window', type=float, default=15.0)
    parser.add_argument('--warmup', type=float, default=6.0)
    parser.add_argument('--max-rate', type=float, default=0.0, metavar='HZ',
                        help='add the variant capped: the client with foxglove.max_rate_hz')
    parser.add_argument('--ros-probe', action='store_true',
                        help='a ROS subscriber on joint_states in every variant')
    parser.add_argument('--client', nargs=2, metavar=('PORT', 'SECONDS'),
                        help=argparse.SUPPRESS)
    parser.add_argument('--ros-probe-run', nargs=2, metavar=('TOPIC', 'SECONDS'),
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.client:
        return client_main(int(args.client[0]), float(args.client[1]))
    if args.ros_probe_run:
        return probe_main(args.ros_probe_run[0], float(args.ros_probe_run[1]))
    print(f'load before: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} '
          f'{os.getloadavg()[2]:.2f} ({os.cpu_count()} cores)')
    results: Dict[str, List[Dict[str, float]]] = {'off': [], 'idle': [], 'client': []}
    if args.max_rate > 0:
        results['capped'] = []
    for k in range(args.rounds):
        for variant in results:
            r = run(variant, args.warmup, args.window, args.ros_probe,
                    args.max_rate if variant == 'capped' else 0.0)
            results[variant].append(r)
            print(f'round {k + 1} {variant:6s}: CPU {r["cpu"] * 100:5.1f} % of a core'
                  + (f', client received {r["rate"]:.0f} msg/s' if r['rate'] else ''),
                  flush=True)
    base = statistics.mean(r['cpu'] for r in results['off'])
    print(f'\n1 kHz twin, {args.rounds} interleaved rounds x {args.window:g} s, '
          + ('a ROS subscriber on joint_states:' if args.ros_probe else 'no ROS subscriber:'))
    for variant, runs in results.items():
        cpu = statistics.mean(r['cpu'] for r in runs)
        print(f'  {variant:6s}: CPU {cpu * 100:5.1f} % (runs: '
              + ', '.join(f'{r["cpu"] * 100:.1f}' for r in runs)
              + f'), ratio to off {cpu / base:.3f} ({(cpu / base - 1) * 100:+.1f} %)')
    print(f'load after: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} '
          f'{os.getloadavg()[2]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
