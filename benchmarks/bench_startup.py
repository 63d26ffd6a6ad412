"""
Start-up time of the installed package, warm (kernel cached): what a user waits for.

Prints the median over ``--runs`` of:

- ``python``: the bare interpreter (the floor);
- ``import cli``: importing ``synchro_sim``'s module (numpy, numba, the model);
- ``kernel load``: the first model built and one short shift (numba loading the cached
  kernel), beyond the import;
- ``synchro_sim``: one default shift, process start to exit (wall, and CPU time, which
  the machine's load moves less);
- ``twin publishing``: ``synchro_twin`` process start to its first ``joint_states``
  publish (wall, and the twin's CPU time by then), what the twin itself takes;
- ``twin ready``: process start to the first ``joint_states`` a probe receives, the
  probe started just before the twin (a viewer already open): the above plus DDS
  discovery, which is bimodal here. A running participant learns of a new one either
  at once or only at its own next announcement (Fast DDS: every 3 s), so some runs
  wait about 2.5 s more (counted as ``discovery waits``). ``--no-twin`` skips the twin;

and which heavy modules the kernel load pulled in (``numba.np.arraymath``: numba's
registries, which the kernel's cache loads skip, see ``model/jit.py``; scipy: numba's
BLAS check, run by those registries), each against its goal (synchro_sim <= 0.8 s,
twin <= 2 s) as a ratio. Run from any
directory: every child runs with ``-P`` from ``/``, so the installed copy is measured.
Twice: as installed here, and with scipy and coverage hidden from the children (what a
venv from requirements.txt is: scipy is only for the benchmarks, coverage comes with
the dev tools; numba imports both at its own import when they are there).

``--python`` measures another venv's installed copy (before/after comparisons).
``--cold`` measures instead one first ``synchro_sim`` shift and one first twin start,
each on an empty kernel cache (a fresh ``NUMBA_CACHE_DIR``): what a first run after an
install costs, and what it says on stderr.

    python benchmarks/bench_startup.py [--runs 5] [--no-twin] [--python PYTHON] [--cold]
"""

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

GOALS_S = {'synchro_sim': 0.8, 'synchro_sim CPU': 0.8, 'twin publishing': 2.0,
           'twin ready': 2.0}
PY = [sys.executable, '-P']
# Prefixed to the twin's command: reports its first joint_states publish on stderr.
FIRST_PUBLISH = """import os, time, rclpy.publisher
_publish = rclpy.publisher.Publisher.publish
def _first(self, msg):
    if self.topic_name.endswith('/joint_states'):
        os.write(2, f'FIRST_PUBLISH {time.time()!r} {time.process_time()!r}\\n'.encode())
        rclpy.publisher.Publisher.publish = _publish
    _publish(self, msg)
rclpy.publisher.Publisher.publish = _first
"""
DISCOVERY_WAIT_S = 1.0   # twin ready - twin publishing above this: a missed announcement


def _timed(cmd) -> float:
    start = time.perf_counter()
    subprocess.run(cmd, cwd='/', stdout=subprocess.DEVNULL, check=True)
    return time.perf_counter() - start


def _cpu_s(cmd) -> float:
    """Return the CPU time (user + system) of running ``cmd``: what load does not move."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(cmd, cwd='/', stdout=subprocess.DEVNULL, check=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def _inner(code: str) -> str:
    return subprocess.run(PY + ['-c', code], cwd='/', check=True, capture_output=True,
                          text=True).stdout.strip()


def _main_of(module: str, prefix: str, *args: str) -> list:
    """Return the command running ``module``'s main() after ``prefix`` (a variant)."""
    return PY + ['-c', f'{prefix}import sys; from {module} import main; '
                 f'sys.exit(main({list(args)!r}))']


VARIANTS = (('as installed', ''),
            ('like a requirements.txt venv: no scipy, no coverage',
             "import sys; sys.modules['scipy'] = sys.modules['coverage'] = None; "))
KERNEL = ('import time, sys; t = time.perf_counter(); import synchro_ros.cli.sim; '
          'u = time.perf_counter(); from synchro_ros.model.simulate import warm_up; '
          'warm_up(); v = time.perf_counter(); '
          "print(u - t, v - u, ','.join(m for m in ('scipy', 'coverage', 'rclpy', "
          "'numba.np.arraymath') if sys.modules.get(m) is not None))")


def twin_ready_s(prefix: str) -> tuple:
    """
    Start synchro_twin; return when it first published and when a probe first received.

    :return: (process start to the first ``joint_states`` publish [s], the twin's CPU
        time by then [s], process start to the first one received [s]); NaN if none.
    """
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
    wall_start, start = time.time(), time.perf_counter()
    proc = subprocess.Popen(_main_of('synchro_ros.ros.twin_main', prefix + FIRST_PUBLISH,
                                     '--ros-args', '-r', '__ns:=/bench_startup'), cwd='/',
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        while not got and time.perf_counter() - start < 60.0:
            executor.spin_once(timeout_sec=0.005)
        ready = time.perf_counter() - start if got else float('nan')
    finally:
        proc.terminate()
        err = proc.communicate(timeout=20)[1]
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    first = [line.split()[1:] for line in err.splitlines() if line.startswith('FIRST_PUBLISH')]
    if not first:
        return float('nan'), float('nan'), ready
    return float(first[0][0]) - wall_start, float(first[0][1]), ready


def measure(prefix: str, runs: int, twin: bool) -> tuple:
    """Return the samples of every row and the heavy modules the kernel pulled in."""
    rows = {'python': [], 'import cli': [], 'kernel load': [], 'synchro_sim': [],
            'synchro_sim CPU': [], 'twin publishing': [], 'twin publishing CPU': [],
            'twin ready': []}
    pulled = ''
    for _ in range(runs):
        rows['python'].append(_timed(PY + ['-c', prefix + 'pass']))
        imp, load, pulled = (_inner(prefix + KERNEL).split(' ') + [''])[:3]
        rows['import cli'].append(float(imp))
        rows['kernel load'].append(float(load))
        rows['synchro_sim'].append(_timed(_main_of('synchro_ros.cli.sim', prefix)))
        rows['synchro_sim CPU'].append(_cpu_s(_main_of('synchro_ros.cli.sim', prefix)))
        if twin:
            published, cpu, ready = twin_ready_s(prefix)
            rows['twin publishing'].append(published)
            rows['twin publishing CPU'].append(cpu)
            rows['twin ready'].append(ready)
    return rows, pulled


def cold(prefix: str) -> None:
    """
    Print the first ``synchro_sim`` shift and the first twin start on an empty kernel cache.

    Each in a fresh ``NUMBA_CACHE_DIR`` (what a first run after an install meets): wall
    and CPU time, and what the executable said on stderr about the compile.
    """
    with tempfile.TemporaryDirectory() as cache:
        os.environ['NUMBA_CACHE_DIR'] = cache
        try:
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            start = time.perf_counter()
            done = subprocess.run(_main_of('synchro_ros.cli.sim', prefix), cwd='/',
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                  text=True, check=True)
            wall = time.perf_counter() - start
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
        finally:
            del os.environ['NUMBA_CACHE_DIR']
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    said = ' / '.join(line.strip() for line in done.stderr.splitlines())
    print(f'synchro_sim, cold   {wall:7.3f} s wall, {cpu:.3f} s CPU; stderr: {said}')
    with tempfile.TemporaryDirectory() as cache:
        os.environ['NUMBA_CACHE_DIR'] = cache
        try:
            published, cpu, ready = twin_ready_s(prefix)
        finally:
            del os.environ['NUMBA_CACHE_DIR']
    print(f'twin publishing, cold {published:7.3f} s wall, {cpu:.3f} s CPU (ready at the '
          f'probe {ready:.3f} s)')


def main() -> None:
    """Measure and print the medians."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--runs', type=int, default=5)
    parser.add_argument('--no-twin', action='store_true')
    parser.add_argument('--python', metavar='PYTHON', default=sys.executable,
                        help='the interpreter of the venv to measure (default this one)')
    parser.add_argument('--cold', action='store_true',
                        help='instead: one first run on an empty kernel cache (CLI, twin)')
    args = parser.parse_args()
    PY[0] = args.python
    if args.cold:
        print(f'{args.python}: load average {os.getloadavg()[0]:.2f}, cold kernel cache')
        cold('')
        return
    print(f'{args.python}: load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores, '
          f'{args.runs} runs, medians')
    for variant, prefix in VARIANTS:
        rows, pulled = measure(prefix, args.runs, not args.no_twin)
        print(f'-- {variant} (modules loaded with the kernel: '
              f'{pulled or "none of scipy, coverage, rclpy, numba.np.arraymath"})')
        for name, values in rows.items():
            if not values:
                continue
            med = statistics.median(values)
            goal = GOALS_S.get(name)
            extra = f'  goal {goal:g} s, ratio {med / goal:.2f}' if goal else ''
            print(f'{name:19s} {med:7.3f} s  (min {min(values):.3f}){extra}')
        waits = [r - p for p, r in zip(rows['twin publishing'], rows['twin ready'])]
        if waits:
            print(f'discovery waits     {sum(w > DISCOVERY_WAIT_S for w in waits)} of '
                  f'{len(waits)} runs (twin ready - twin publishing > {DISCOVERY_WAIT_S:g} s)')


if __name__ == '__main__':
    main()
