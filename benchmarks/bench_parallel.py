"""
Batches on several processes: shifts per second, start-up, overhead per chunk, RSS.

On this process, on 2 local workers and on a Dask LocalCluster of 2 workers.

    python benchmarks/bench_parallel.py [--runs 20000] [--repeats 3] [--vary KEY=REL ...]
                                        [--rss-runs 100000] [--no-dask]

Each engine is started (and its workers warmed) before any batch is timed; the start-up
is printed on its own. The batches are the Monte Carlo batch of ``synchro_sim
montecarlo`` (passenger car, default shift, a uniform mesh angle per run, ``--vary``
scatters, default force=0.05; try model.cone.friction_coefficient=0.1: each run's
parameters are then drawn and validated where it runs) into the incremental outputs
(Collector), as the command line does. The three engines run one after the other in
each of ``--repeats`` rounds, each round printed with the load average before it (the
machine may be shared: compare ratios within a round, quote their range). The overhead
per chunk is the time of one-run chunks beyond the runs themselves. The CPU time this
process spends per run (drawing, sending, collecting; with the LocalCluster also its
scheduler) and the workers' CPU per run depend less on the load: 2 x (CPU per run
alone) / (CPU per run of all processes) bounds the ratio on 2 free cores (it ignores
the idle tail of a batch and waits). Peak RSS is that of each worker process and of
this process, before and after ``--rss-runs`` runs.
"""

import argparse
import os
import resource
import time

from synchro_ros.io.config import load_preset
from synchro_ros.studies import batch_runs, parallel
from synchro_ros.studies.batch_output import Collector


def _specs(runs, vary):
    pr = load_preset('passenger_car')
    base = batch_runs.BaseRun(pr.params, pr.initial, pr.knob_force_n)
    return batch_runs.MonteCarloDraws(base, runs, 7, vary)


def _cpu_s():
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _rate(engine, runs, vary, size=None, cpu=None):
    """
    Return shifts/s and seconds of one batch.

    ``cpu``: a list to append the CPU time per run [us] of this process and of the
    workers (a pair) to.
    """
    collector = Collector()
    specs = _specs(runs, vary)
    workers_cpu = _workers_cpu_s(engine) if cpu is not None and engine else 0.0
    start, cpu_start = time.perf_counter(), _cpu_s()
    parallel.run_batch(specs, batch_runs.RunOptions(),
                       lambda chunk: collector.add_block(chunk.records), engine, size=size,
                       want='records')
    elapsed, cpu_s = time.perf_counter() - start, _cpu_s() - cpu_start
    if cpu is not None:
        workers_cpu = (_workers_cpu_s(engine) - workers_cpu) if engine else 0.0
        cpu.append((cpu_s / runs * 1e6, workers_cpu / runs * 1e6))
    assert collector.summary()['runs'] == runs
    collector.close()
    return runs / elapsed, elapsed


def _own_cpu():
    time.sleep(0.05)
    return os.getpid(), _cpu_s()


def _workers_cpu_s(engine):
    """Return the CPU time [s] the workers (pool or Dask) used so far, summed."""
    if isinstance(engine, parallel.LocalPool):
        for _ in range(5):
            futs = [engine._pool.submit(_own_cpu) for _ in range(8 * engine.workers)]
            per_pid = dict(f.result() for f in futs)
            if len(per_pid) == engine.workers:
                return sum(per_pid.values())
        raise RuntimeError('could not reach every worker')
    return sum(c for _, c in engine.client.run(_own_cpu).values())


def _started(make, vary):
    start = time.perf_counter()
    engine = make()
    _rate(engine, 4 * getattr(engine, 'workers', 1), vary)      # every worker warm
    return engine, time.perf_counter() - start


def _load():
    return f'load {os.getloadavg()[0]:.2f}'


def _timed(specs):
    start = time.perf_counter()
    batch_runs.run_many(specs)
    return time.perf_counter() - start


def _free_cores(pool, vary, runs=500):
    """Print one chunk's time alone and on both workers at once (2 free cores: equal)."""
    specs = list(_specs(runs, vary))
    alone = pool._pool.submit(_timed, specs).result()
    both = [f.result() for f in [pool._pool.submit(_timed, specs) for _ in range(2)]]
    print(f'cores check ({_load()}): {runs} runs take {alone:.2f} s on one worker alone, '
          + ' and '.join(f'{t:.2f}' for t in both) + ' s on both at once '
          f'({2 * alone / max(both):.2f} of 2 cores free for us)')


def _own_rss():
    time.sleep(0.05)
    return os.getpid(), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _worker_rss(engine):
    """Return the peak RSS [MiB] of each worker (pool or Dask), sorted."""
    if isinstance(engine, parallel.LocalPool):
        futs = [engine._pool.submit(_own_rss) for _ in range(8 * engine.workers)]
        return sorted(dict(f.result() for f in futs).values())
    return sorted(rss for _, rss in engine.client.run(_own_rss).values())


def _mib(values):
    return ', '.join(f'{v:.0f}' for v in values) + ' MiB'


def _overhead(name, engine, rate, vary, runs=400):
    _, elapsed = _rate(engine, runs, vary, size=1)
    per_chunk = elapsed / runs * engine.workers - engine.workers / rate
    print(f'overhead per chunk, {name} ({_load()}): {per_chunk * 1e3:.2f} ms '
          f'({runs} one-run chunks: {elapsed:.2f} s)')


def _rounds(args, vary, engines):
    ratios = {name: [] for name in engines}
    cpu = {name: [] for name in engines}
    here_cpu = []
    rates = {}
    for rnd in range(args.repeats):
        line = f'round {rnd + 1} ({_load()}): '
        one, _ = _rate(None, args.runs, vary, cpu=here_cpu)
        line += f'this process {one:.0f}'
        for name, engine in engines.items():
            rates[name], _ = _rate(engine, args.runs, vary, cpu=cpu[name])
            ratios[name].append(rates[name] / one)
            line += f', {name} {rates[name]:.0f} ({rates[name] / one:.2f}x)'
        print(line + ' shifts/s')
    here = [c for c, _ in here_cpu]
    print(f'CPU per run in this process alone: {min(here):.0f} to {max(here):.0f} us')
    for name, values in ratios.items():
        total = [p + w for p, w in cpu[name]]
        bound = [2 * h / t for h, t in zip(here, total)]
        print(f'{name}: {min(values):.2f}x to {max(values):.2f}x this process over '
              f'{len(values)} rounds; CPU per run: this process '
              f'{min(p for p, _ in cpu[name]):.0f} to {max(p for p, _ in cpu[name]):.0f} us, '
              f'all processes {min(total):.0f} to {max(total):.0f} us, so at most '
              f'{min(bound):.2f}x to {max(bound):.2f}x on 2 free cores')
    return rates


def _long_batch(pool, runs, vary):
    print(f'peak RSS per worker before the long batch: {_mib(_worker_rss(pool))}, '
          f'this process {_mib([resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024])}')
    load = _load()
    rate, elapsed = _rate(pool, runs, vary)
    me = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f'{runs} runs on 2 workers ({load} before): {elapsed:.1f} s ({rate:.0f} shifts/s); '
          f'peak RSS per worker {_mib(_worker_rss(pool))}, this process {me:.0f} MiB')


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    ap.add_argument('--runs', type=int, default=20000)
    ap.add_argument('--repeats', type=int, default=3)
    ap.add_argument('--vary', action='append', default=[], metavar='KEY=REL')
    ap.add_argument('--rss-runs', type=int, default=100000)
    ap.add_argument('--no-dask', action='store_true')
    args = ap.parse_args()
    vary = {k: float(v) for k, v in (item.split('=') for item in args.vary or ['force=0.05'])}
    print(f'{_load()} (cores: {os.cpu_count()}); vary {vary}; {args.runs} runs per batch')
    _rate(None, 50, vary)
    engines = {}
    pool, start_s = _started(lambda: parallel.LocalPool(2), vary)
    print(f'start-up: 2 local workers {start_s:.2f} s', end='')
    engines['2 workers'] = pool
    if not args.no_dask:
        from synchro_ros.studies.dask_engine import DaskEngine
        engines['LocalCluster of 2'], start_s = _started(lambda: DaskEngine('local', 2), vary)
        print(f', LocalCluster of 2 {start_s:.2f} s', end='')
    print(' (processes and the numba cache in each worker)')
    rates = _rounds(args, vary, engines)
    for name, engine in engines.items():
        _overhead(name, engine, rates[name], vary)
    _free_cores(pool, vary)
    if 'LocalCluster of 2' in engines:
        print(f'peak RSS per Dask worker: {_mib(_worker_rss(engines["LocalCluster of 2"]))}')
        engines.pop('LocalCluster of 2').close()
    if args.rss_runs:
        _long_batch(pool, args.rss_runs, vary)
    pool.close()
    print(f'{_load()} after')


if __name__ == '__main__':
    main()
