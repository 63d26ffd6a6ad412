"""
Start-up time of the installed package, warm (kernel cached): what a user waits for.

Prints the median over ``--runs`` of:

- ``python``: the bare interpreter (the floor);
- ``import cli``: importing ``synchro_sim``'s module (numpy, numba, the model);
- ``kernel load``: the first model built and one short shift (numba loading the cached
  kernel), beyond the import;
- ``synchro_sim``: one default shift, process start to exit;
- ``twin ready``: ``synchro_twin`` process start to the first ``joint_states`` a probe
  receives (``--no-twin`` skips it);

and which heavy modules the kernel load pulled in (scipy: numba's BLAS check), each
against its goal (synchro_sim <= 0.8 s, twin <= 2 s) as a ratio. Run from any
directory: every child runs with ``-P`` from ``/``, so the installed copy is measured.

    python benchmarks/bench_startup.py [--runs 5] [--no-twin]
"""

import argparse
import os
import statistics
import subprocess
import sys
import time

GOALS_S = {'synchro_sim': 0.8, 'twin ready': 2.0}
PY = [sys.executable, '-P']


def _timed(cmd, env=None) -> float:
    start = time.perf_counter()
    subprocess.run(cmd, cwd='/', env=env, stdout=subprocess.DEVNULL, check=True)
    return time.perf_counter() - start


def _inner(code: str) -> str:
    return subprocess.run(PY + ['-c', code], cwd='/', check=True, capture_output=True,
                          text=True).stdout.strip()


KERNEL = ('import time, sys; t = time.perf_counter(); import synchro_ros.cli.sim; '
          'u = time.perf_counter(); from synchro_ros.model.simulate import warm_up; '
          'warm_up(); v = time.perf_counter(); '
          "print(u - t, v - u, ','.join(m for m in ('scipy', 'coverage', 'rclpy') "
          'if m in sys.modules))')


def twin_ready_s() -> float:
    """Return the time from starting synchro_twin to the first joint_states received."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('startup_probe', context=ctx)
    got = []
    node.create_subscription(JointState, '/bench_startup/joint_states', got.append, 10)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    start = time.perf_counter()
    proc = subprocess.Popen(PY + ['-m', 'synchro_ros.ros.twin_main', '--ros-args', '-r',
                                  '__ns:=/bench_startup'], cwd='/',
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        while not got and time.perf_counter() - start < 60.0:
            executor.spin_once(timeout_sec=0.005)
        return time.perf_counter() - start if got else float('nan')
    finally:
        proc.terminate()
        proc.wait(timeout=20)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def main() -> None:
    """Measure and print the medians."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--runs', type=int, default=5)
    parser.add_argument('--no-twin', action='store_true')
    args = parser.parse_args()
    env = dict(os.environ)
    rows = {'python': [], 'import cli': [], 'kernel load': [], 'synchro_sim': [],
            'twin ready': []}
    pulled = ''
    sim = os.path.join(os.path.dirname(sys.executable), 'synchro_sim')
    for _ in range(args.runs):
        rows['python'].append(_timed(PY + ['-c', 'pass']))
        imp, load, pulled = (_inner(KERNEL).split(' ') + [''])[:3]
        rows['import cli'].append(float(imp))
        rows['kernel load'].append(float(load))
        rows['synchro_sim'].append(_timed([sim], env))
        if not args.no_twin:
            rows['twin ready'].append(twin_ready_s())
    print(f'load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores, '
          f'{args.runs} runs, medians')
    for name, values in rows.items():
        if not values:
            continue
        med = statistics.median(values)
        goal = GOALS_S.get(name)
        extra = f'  goal {goal:g} s, ratio {med / goal:.2f}' if goal else ''
        print(f'{name:12s} {med:7.3f} s  (min {min(values):.3f}){extra}')
    print(f'modules loaded with the kernel: {pulled or "none of scipy, coverage, rclpy"}')


if __name__ == '__main__':
    main()
