"""
``synchro_sim sweep`` and ``synchro_sim montecarlo``: batches of shifts.

Both take the single-shift options of ``synchro_sim``, print a table (``--json``: one
object ``{"runs": [...], "summary": {...}}`` and nothing else on stdout), and write
``--csv`` (one row per run). A progress bar goes to stderr when it is a terminal.
Ctrl-C stops the batch, writes what finished and exits with status 130. ``--workers N``
and ``--dask ADDRESS`` run the batch on local processes or a Dask cluster
(:mod:`synchro_ros.studies.parallel`), with the same results. ``--gearbox`` makes each
run a gearbox shift sequence (:mod:`synchro_ros.cli.batch_gearbox`).
"""

import argparse
import sys
from typing import Any, Dict, Optional, Sequence

from synchro_ros.cli import batch_gearbox
from synchro_ros.cli.args import add_engine_options, add_shift_options, check_budget, \
    shift_setup
from synchro_ros.errors import ConfigError, SynchroError
from synchro_ros.studies import batch_runs, gearbox_batch, parallel
from synchro_ros.studies.batch_chunks import Chunk
from synchro_ros.studies.batch_output import Collector
from synchro_ros.studies.batch_runs import BaseRun, BatchInterrupted, RunOptions

TABLE_KEYS = ('status', 'mesh_situation', 'sync_time_s', 'shift_time_s',
              'second_bump_peak_n', 'cone_friction_work_j')
SUMMARY_KEYS = ('sync_time_s', 'shift_time_s', 'delta_omega_at_sync_start_rad_s',
                'peak_sleeve_force_n', 'second_bump_peak_n', 'second_bump_ratio',
                'cone_friction_work_j', 'specific_friction_work_j_mm2',
                'ring_temperature_rise_k', 'energy_balance_error')


def add_parsers(subparsers: Any) -> None:
    """Add the ``sweep`` and ``montecarlo`` subcommands to ``synchro_sim``'s parser."""
    ap = subparsers.add_parser(
        'sweep', help='one shift per value of a parameter', description='Simulate one '
        'shift per value of a model parameter or run option and tabulate the reports.')
    ap.add_argument('--param', required=True, metavar='KEY',
                    help='model.<group>.<name>, or one of '
                    + ', '.join(batch_runs.RUN_OPTIONS)
                    + ' (delta_omega: input speed = output speed + value)')
    ap.add_argument('--values', required=True, metavar='V1,V2,...',
                    help='comma-separated values, or START:STOP:COUNT')
    ap.add_argument('--plot', metavar='FILE',
                    help='draw report figures against the values to FILE (PNG)')
    ap.add_argument('--metric', action='append', default=[], metavar='KEY',
                    help='report key to plot (repeatable; default four main figures)')
    _add_common(ap)
    ap = subparsers.add_parser(
        'montecarlo', help='N shifts with random mesh angles', description='Simulate N '
        'shifts with a random mesh angle each (and scattered parameters) and summarise.')
    ap.add_argument('--runs', type=int, required=True, metavar='N')
    ap.add_argument('--vary', action='append', default=[], metavar='KEY=REL',
                    help='scatter a parameter or run option by a relative normal '
                    'sigma, e.g. model.cone.friction_coefficient=0.1 (repeatable)')
    _add_common(ap)


def _add_common(ap: argparse.ArgumentParser) -> None:
    add_shift_options(ap)
    batch_gearbox.add_options(ap)
    add_engine_options(ap)
    ap.add_argument('--json', action='store_true',
                    help='print only {"runs": [...], "summary": {...}} as JSON')
    ap.add_argument('--csv', metavar='FILE', help='write one row per run to FILE')


def _options(args: argparse.Namespace) -> RunOptions:
    return RunOptions(profile=args.profile, ramp_rate_n_per_s=args.ramp_rate,
                      duration_s=args.duration, sample_s=args.sample,
                      actuation_mode=args.actuation,
                      sleeve_velocity_m_s=args.sleeve_velocity)


def _parse_vary(items: Sequence[str]) -> Dict[str, float]:
    out = {}
    for item in items:
        key, sep, rel = item.partition('=')
        try:
            out[key.strip()] = float(rel)
        except ValueError:
            raise ConfigError(f'--vary {item!r} is not KEY=REL') from None
        if not sep:
            raise ConfigError(f'--vary {item!r} is not KEY=REL')
    return out


def build_specs(command: str, args: argparse.Namespace) -> Sequence[batch_runs.RunSpec]:
    """
    Return the runs the options describe (Monte Carlo: drawn lazily, MonteCarloDraws).

    :raises ConfigError: for bad parameters, keys or values
    """
    batch_gearbox.check_mode(args)
    if args.gearbox:
        return _gearbox_specs(command, args)
    preset, initial, force = shift_setup(args)
    base = BaseRun(preset.params, initial, force, args.mesh_angle, args.seed)
    if command == 'sweep':
        batch_runs.check_key(args.param)
        values = batch_runs.parse_values(args.values)
        check_budget(args.duration, args.sample, len(values))
        return batch_runs.sweep_specs(base, args.param, values)
    if args.runs > 1_000_000:
        raise ConfigError(f'--runs = {args.runs} is more than 1000000')
    check_budget(args.duration, args.sample, args.runs)
    return batch_runs.MonteCarloDraws(base, args.runs, args.seed, _parse_vary(args.vary))


def _gearbox_specs(command: str, args: argparse.Namespace) -> Sequence[Any]:
    base = args.gearbox_base = batch_gearbox.base_run(args)
    if command == 'sweep':
        gearbox_batch.check_key(base, args.param)
        return gearbox_batch.sweep_specs(base, args.param, batch_runs.parse_values(args.values))
    if args.runs > 1_000_000:
        raise ConfigError(f'--runs = {args.runs} is more than 1000000')
    return gearbox_batch.GearboxDraws(base, args.runs, args.seed, _parse_vary(args.vary))


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f'{value:.6g}'
    return '-' if value is None else str(value)


def format_table(recs: Sequence[Dict[str, Any]], key: Optional[str],
                 keys: Sequence[str] = TABLE_KEYS) -> str:
    """Return one aligned line per run: its swept value and the main figures (``keys``)."""
    columns = ['run'] + ([key] if key else []) + list(keys)
    rows = [columns] + [[_fmt(rec.get(c)) for c in columns] for rec in recs]
    widths = [max(len(r[i]) for r in rows) for i in range(len(columns))]
    return '\n'.join('  '.join(cell.rjust(w) for cell, w in zip(row, widths)) for row in rows)


def format_summary(summary: Dict[str, Any], keys: Sequence[str] = SUMMARY_KEYS) -> str:
    """
    Return the Monte Carlo statistics of the main figures (``keys``) as aligned lines.

    The mesh situations are counted for runs of one shift (not for gearbox sequences).
    """
    stats = summary['statistics']
    lines = [f'runs {summary["runs"]}: '
             + ', '.join(f'{k} {v}' for k, v in sorted(summary['status'].items()))]
    if keys is SUMMARY_KEYS or summary['mesh_situation']:
        lines.append('mesh situations: ' + ', '.join(
            f'{k} {v}' for k, v in sorted(summary['mesh_situation'].items())))
    for name in ('redrawn', 'clipped'):
        if summary.get(name):
            lines.append(f'{name} draws (refused by the model): ' + ', '.join(
                f'{k} {v}' for k, v in summary[name].items()))
    width = max(len(k) for k in keys)
    lines.append(f'{"key":<{width}}  ' + '  '.join(f'{s:>11}' for s in batch_runs.STAT_NAMES))
    for key in keys:
        if key in stats:
            lines.append(f'{key:<{width}}  ' + '  '.join(
                f'{stats[key][s]:>11.5g}' for s in batch_runs.STAT_NAMES))
    return '\n'.join(lines)


def _sink(specs: Any, collector: Collector) -> Any:
    """Return the sink of the chunks: the records, and the refused draws (Monte Carlo)."""
    counted = isinstance(specs, batch_runs.MonteCarloDraws) and bool(specs.vary)
    if counted:
        collector.extra.update(redrawn={}, clipped={})

    def sink(chunk: Chunk) -> None:
        collector.add_block(chunk.records)
        for name in ('redrawn', 'clipped') if counted else ():
            totals = dict(collector.extra[name])
            for key, n in getattr(chunk, name).items():
                totals[key] = totals.get(key, 0) + n
            collector.extra[name] = dict(sorted(totals.items()))
    return sink


def _emit(command: str, args: argparse.Namespace, total: int, collector: Collector,
          interrupted: bool) -> None:
    if args.csv:
        collector.write_csv(args.csv)
    base = getattr(args, 'gearbox_base', None)
    if command == 'sweep' and args.plot and collector.runs:
        from synchro_ros.plotting import sweep_plot
        metrics = args.metric or (batch_gearbox.plot_keys(base) if base else None)
        sweep_plot.save(list(collector.records()), args.param, metrics, args.plot)
    if args.json:
        collector.write_json(sys.stdout, requested_runs=total, interrupted=interrupted)
    elif command == 'sweep':
        print(format_table(list(collector.records()), args.param,
                           batch_gearbox.table_keys(base) if base else TABLE_KEYS))
    else:
        print(format_summary(collector.summary(),
                             batch_gearbox.summary_keys(base) if base else SUMMARY_KEYS))


def _execute(prog: str, args: argparse.Namespace, specs: Sequence[batch_runs.RunSpec],
             collector: Collector) -> int:
    """Run the batch into ``collector``; return 0 or 130 (Ctrl-C)."""
    bar = batch_runs.ProgressBar(sys.stderr)
    engine = None

    def notice(text: str) -> None:
        bar.close()
        print(f'{prog}: {text}', file=sys.stderr)
    try:
        engine = parallel.make_engine(args.workers, args.dask)
        stats = parallel.run_batch(specs, _options(args), _sink(specs, collector), engine,
                                   progress=bar, notice=notice, want='records')
    except BatchInterrupted:
        bar.close()
        return 130
    finally:
        parallel.close_engine(engine)
    if stats.lost:
        notice(f'{sum(n for _, n in stats.lost)} run(s) lost with their workers')
    return 0


def run(command: str, args: argparse.Namespace) -> int:
    """Run a sweep or a Monte Carlo batch from parsed options; return the exit status."""
    prog = f'synchro_sim {command}'
    collector = Collector()
    try:
        specs = args.specs = build_specs(command, args)
        _options(args)
        status = _execute(prog, args, specs, collector)
        _emit(command, args, len(specs), collector, status == 130)
    except SynchroError as err:
        print(f'{prog}: error: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if not hasattr(args, 'specs'):
            print(f'{prog}: interrupted before any run', file=sys.stderr)
            return 130
        status = 130
    finally:
        collector.close()
    if status == 130:
        saved = f'; {collector.runs} written to {args.csv}' if args.csv else ''
        print(f'{prog}: interrupted after {collector.runs} of {len(specs)} runs{saved}',
              file=sys.stderr)
    return status
