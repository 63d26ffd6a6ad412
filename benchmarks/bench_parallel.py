"""
Batches on several processes: shifts per second, start-up, overhead per chunk, RSS.

On this process, on 2 local workers and on a Dask LocalCluster of 2 workers.

    python benchmarks/bench_parallel.py [--runs 4000] [--rss-runs 100000] [--no-dask]

Each engine is started (and its workers warmed) before its batch is timed; the start-up
is printed on its own. Ratios are against this process running the same Monte Carlo
batch (passenger car, default shift, a uniform mesh angle per run). The overhead per
chunk is the time of one-run chunks beyond the runs themselves. Peak RSS is that of
each worker process and of this process after ``--rss-runs`` runs through the
incremental outputs (Collector). Prints the load average: the machine may be shared.
"""

import argparse
import os
import resource
import time

from synchro_ros.io.config import load_preset
from synchro_ros.studies import batch_runs, parallel
from synchro_ros.studies.batch_output import Collector


def _specs(runs):
    pr = load_preset('passenger_car')
    base = batch_runs.BaseRun(pr.params, pr.initial, pr.knob_force_n)
    return batch_runs.MonteCarloDraws(base, runs, 7, {'force': 0.05})


def _rate(engine, runs, size=None):
    done = []
    start = time.perf_counter()
    parallel.run_batch(_specs(runs), runs, batch_runs.RunOptions(),
                       lambda s, c, r: done.append(len(r)), engine, size=size)
    elapsed = time.perf_counter() - start
    assert sum(done) == runs
    return runs / elapsed, elapsed


def _started(make):
    start = time.perf_counter()
    engine = make()
    _rate(engine, 4 * getattr(engine, 'workers', 1))      # every worker warm
    return engine, time.perf_counter() - start


def _timed(specs):
    start = time.perf_counter()
    batch_runs.run_many(specs)
    return time.perf_counter() - start


def _free_cores(pool, runs=500):
    """Print one chunk's time alone and on both workers at once (2 free cores: equal)."""
    specs = list(_specs(runs))
    alone = pool._pool.submit(_timed, specs).result()
    both = [f.result() for f in [pool._pool.submit(_timed, specs) for _ in range(2)]]
    print(f'cores check       : {runs} runs take {alone:.2f} s on one worker alone, '
          + ' and '.join(f'{t:.2f}' for t in both) + ' s on both at once '
          f'({2 * alone / max(both):.2f} of 2 cores free for us)')


def _worker_rss(engine):
    """Return {pid: peak RSS [MiB]} of the workers of a LocalPool."""
    futs = [engine._pool.submit(_own_rss) for _ in range(8 * engine.workers)]
    return dict(f.result() for f in futs)


def _own_rss():
    time.sleep(0.05)
    return os.getpid(), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    ap.add_argument('--runs', type=int, default=4000)
    ap.add_argument('--rss-runs', type=int, default=100000)
    ap.add_argument('--no-dask', action='store_true')
    args = ap.parse_args()
    print(f'load average before: {os.getloadavg()[0]:.2f} (cores: {os.cpu_count()})')
    _rate(None, 50)
    one, t_one = _rate(None, args.runs)
    print(f'this process      : {one:8.0f} shifts/s ({args.runs} runs, {t_one:.2f} s)')
    pool, start_s = _started(lambda: parallel.LocalPool(2))
    two, t_two = _rate(pool, args.runs)
    print(f'2 local workers   : {two:8.0f} shifts/s ({t_two:.2f} s)  {two / one:.2f}x  '
          f'(start-up {start_s:.2f} s: pool and numba cache in each worker)')
    _free_cores(pool)
    small, t_small = _rate(pool, 400, size=1)
    per_run = 2.0 / two
    print(f'overhead per chunk: {(t_small / 400 * 2 - per_run) * 1e3:.2f} ms '
          f'(400 one-run chunks on 2 workers: {t_small:.2f} s)')
    if not args.no_dask:
        from synchro_ros.studies.dask_engine import DaskEngine
        cluster, start_s = _started(lambda: DaskEngine('local', 2))
        rate, t_d = _rate(cluster, args.runs)
        print(f'LocalCluster of 2 : {rate:8.0f} shifts/s ({t_d:.2f} s)  {rate / one:.2f}x  '
              f'(start-up {start_s:.2f} s)')
        small, t_small = _rate(cluster, 400, size=1)
        print(f'overhead per chunk: {(t_small / 400 * 2 - 2.0 / rate) * 1e3:.2f} ms '
              f'(Dask, 400 one-run chunks: {t_small:.2f} s)')
        cluster.close()
    before = _worker_rss(pool)
    print('peak RSS per worker before the long batch: '
          + ', '.join(f'{v:.0f}' for v in sorted(before.values())) + ' MiB, this process '
          f'{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0:.0f} MiB')
    collector = Collector()
    start = time.perf_counter()
    parallel.run_batch(_specs(args.rss_runs), args.rss_runs, batch_runs.RunOptions(),
                       collector.add, pool)
    elapsed = time.perf_counter() - start
    summary = collector.summary()
    rss = _worker_rss(pool)
    pool.close()
    me = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f'{args.rss_runs} runs on 2 workers: {elapsed:.1f} s '
          f'({args.rss_runs / elapsed:.0f} shifts/s), summary of {summary["runs"]} runs; '
          'peak RSS per worker ' + ', '.join(f'{v:.0f}' for v in sorted(rss.values()))
          + f' MiB, this process {me:.0f} MiB')
    collector.close()
    print(f'load average after: {os.getloadavg()[0]:.2f}')


if __name__ == '__main__':
    main()
