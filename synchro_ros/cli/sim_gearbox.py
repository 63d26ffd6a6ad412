"""
``synchro_sim gearbox``: a shift sequence on a whole gearbox, offline.

``synchro_sim gearbox --preset passenger_car_6speed --shifts 1-2,2-3 --output-speed 40``
prints one report per shift (``--json``: ``{"shifts": [report, ...]}`` and nothing
else), and optionally writes the sampled series (``--csv``), a figure (``--plot``) and
a session file (``--mcap``).  Bad input: one line on stderr, exit 2; a model failure
exit 3.  A shift that fails as in a real gearbox (pull-out blocked, clash,
synchronization not done) is a result, reported with its outcome (exit 0).
"""

import argparse
import csv
import json
import math
import sys
from typing import Any, Dict, List

from synchro_ros.cli.args import parse_overrides
from synchro_ros.errors import ConfigError, OutputError, SynchroError
from synchro_ros.io.gearbox_config import GEARBOX_PRESETS, load_gearbox_preset
from synchro_ros.model.gearbox_runner import (check_plan, GearboxRun, parse_shifts, run_shifts,
                                              SERIES, ShiftPlan)

TABLE_KEYS = ('outcome', 'synchronizer', 'side', 'delta_omega_at_sync_start_rad_s',
              'pull_out_force_n', 'pull_out_time_s', 'neutral_crossing_time_s',
              'select_time_s', 'sync_time_s', 'shift_time_s', 'total_shift_time_s',
              'cone_friction_work_j')
PROG = 'synchro_sim gearbox'


def add_parser(subparsers: Any) -> None:
    """Add the ``gearbox`` subcommand to ``synchro_sim``'s parser."""
    ap = subparsers.add_parser(
        'gearbox', help='a shift sequence on a whole gearbox',
        description='Simulate a sequence of shifts (e.g. 1-2,2-3) on a layshaft gearbox '
        'with clutch, engine and H-pattern selector; print one report per shift.')
    ap.add_argument('--preset', default='passenger_car_6speed',
                    help=f'{" or ".join(GEARBOX_PRESETS)} (default the first), or a YAML file')
    ap.add_argument('--shifts', required=True, metavar='A-B,B-C,...',
                    help='the shifts, each starting in the gear the one before ended in')
    ap.add_argument('--output-speed', type=float, metavar='RAD_S',
                    help="output shaft speed at the start [rad/s] (default: the preset's)")
    ap.add_argument('--clutch-drag', type=float, metavar='NM',
                    help='residual drag of the open clutch (model.clutch.drag_torque_nm)')
    ap.add_argument('--clutch-closed', action='store_true',
                    help='leave the clutch closed during the shifts')
    ap.add_argument('--throttle', type=float, default=0.0, metavar='NM',
                    help='engine torque demand during the shifts [N m] (default 0)')
    ap.add_argument('--force', type=float, metavar='N',
                    help="knob force of pull and push [N] (default: the preset's)")
    ap.add_argument('--set', metavar='KEY=VALUE', action='append', default=[],
                    help='override a parameter, e.g. model.gear_1.cone.count=2 (repeatable)')
    ap.add_argument('--seed', type=int, default=0, help='seed of the mesh angles')
    ap.add_argument('--mesh-angle', type=float, metavar='RAD',
                    help='one mesh angle for every engagement (default: drawn)')
    ap.add_argument('--json', action='store_true',
                    help='print only {"shifts": [report, ...]} as JSON')
    ap.add_argument('--csv', metavar='FILE', help='write the sampled series to FILE')
    ap.add_argument('--plot', metavar='FILE', help='draw the sequence to FILE (PNG)')
    ap.add_argument('--mcap', metavar='FILE', help='write the run as a session file (new FILE)')


def setup(args: argparse.Namespace) -> tuple:
    """
    Return (preset, shifts, output speed, plan) from the options.

    :raises ConfigError: for bad options or parameters
    """
    overrides = parse_overrides(args.set)
    if args.clutch_drag is not None:
        _finite('--clutch-drag', args.clutch_drag)
        overrides['model.clutch.drag_torque_nm'] = args.clutch_drag
    preset = load_gearbox_preset(args.preset, overrides)
    shifts = parse_shifts(args.shifts, preset.params.n_gears)
    speed = preset.output_speed_rad_s if args.output_speed is None else args.output_speed
    _finite('--output-speed', speed)
    plan = dict(preset.plan)
    _finite('--throttle', args.throttle)
    plan['throttle_nm'] = args.throttle
    plan['clutch_level'] = 1.0 if args.clutch_closed else plan.get('clutch_level', 0.0)
    if args.force is not None:
        _finite('--force', args.force)
        plan['knob_force_n'] = args.force
    if args.mesh_angle is not None:
        _finite('--mesh-angle', args.mesh_angle)
    plan = ShiftPlan(**plan)
    check_plan(preset.params, plan)
    return preset, shifts, speed, plan


def _finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise ConfigError(f'{name} = {value} is not finite')


def run(args: argparse.Namespace) -> int:
    """Run ``synchro_sim gearbox`` from parsed options; return the exit status."""
    try:
        preset, shifts, speed, plan = setup(args)
        record = bool(args.csv or args.plot or args.mcap)
        result = run_shifts(preset.params, shifts, speed, plan, args.seed, args.mesh_angle,
                            record=record)
        if args.csv:
            write_csv(args.csv, result)
        if args.plot:
            from synchro_ros.plotting import gearbox_plot
            gearbox_plot.save(result, args.plot, title=preset.name)
        if args.mcap:
            from synchro_ros.io.gearbox_session import write_gearbox_run
            write_gearbox_run(args.mcap, result, preset.params, speed, plan, args.seed,
                              args.mesh_angle)
    except SynchroError as err:
        print(f'{PROG}: error: {err}', file=sys.stderr)
        return 2
    if result.status == 'failed':
        print(f'{PROG}: error: the model failed: {result.message}', file=sys.stderr)
        return 3
    if args.json:
        print(json.dumps({'shifts': result.reports}, allow_nan=False, default=str))
    else:
        print(format_reports(result.reports))
    return 0


def write_csv(path: str, result: GearboxRun) -> None:
    """Write one row per sample of the sequence."""
    try:
        with open(path, 'w', newline='') as out:
            writer = csv.writer(out)
            writer.writerow(SERIES)
            columns = [result.series[name] for name in SERIES]
            for row in zip(*columns):
                writer.writerow([f'{v:.9g}' if isinstance(v, float) else v for v in row])
    except OSError as err:
        raise OutputError(f'cannot write --csv {path!r}: {err.strerror}') from None


def format_reports(reports: List[Dict[str, Any]]) -> str:
    """Return one block per shift: the main keys, aligned."""
    width = max(len(k) for k in TABLE_KEYS)
    lines = []
    for report in reports:
        lines.append(f'shift {report["from_gear"]} -> {report["to_gear"]}')
        for key in TABLE_KEYS:
            value = report.get(key)
            text = f'{value:.6g}' if isinstance(value, float) else value
            lines.append(f'  {key:<{width}}  {text}')
    return '\n'.join(lines)
