"""
``synchro_sim``: simulate one shift offline, without a ROS graph; sweeps; Monte Carlo.

Prints the shift report (``--json``: one JSON object and nothing else on stdout) and
optionally writes the time series to CSV and the shift diagram to PNG.  Bad keys or
values end the program with one line on stderr and exit code 2.

``synchro_sim sweep ...`` and ``synchro_sim montecarlo ...`` (argparse subcommands)
run batches of shifts (:mod:`synchro_ros.cli.sim_batch`). A failed ``--csv`` write is
an :class:`~synchro_ros.errors.OutputError`, exit status 2 as well.
"""

import argparse
import csv
import json
import sys
from typing import Any, Dict, List, Optional, Sequence

from synchro_ros.cli import sim_batch, sim_gearbox
from synchro_ros.cli.args import add_shift_options, Parser, shift_setup
from synchro_ros.console import pipe_safe
from synchro_ros.errors import OutputError, SynchroError
from synchro_ros.io.config import Preset
from synchro_ros.model import InitialState, make_profile, Scenario, simulate, SimulationResult


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser: one shift, or the ``sweep`` and ``montecarlo`` batches."""
    ap = Parser(prog='synchro_sim', description='Simulate one synchronizer shift offline '
                'and print its shift report. Batches: "synchro_sim sweep --help", '
                '"synchro_sim montecarlo --help"; a whole gearbox: '
                '"synchro_sim gearbox --help".')
    add_shift_options(ap)
    ap.add_argument('--json', action='store_true', help='print only the report as JSON')
    ap.add_argument('--csv', metavar='FILE', help='write the time series to FILE')
    ap.add_argument('--plot', metavar='FILE',
                    help='draw the shift diagram to FILE (PNG; needs matplotlib)')
    ap.add_argument('--mcap', metavar='FILE',
                    help='write the run as a session file (new FILE; re-simulates with '
                         'synchro_replay --resimulate, plots with synchro_plot)')
    sub = ap.add_subparsers(dest='command', metavar='{sweep,montecarlo,gearbox}')
    sim_batch.add_parsers(sub)
    sim_gearbox.add_parser(sub)
    return ap


def run_shift(args: argparse.Namespace) -> SimulationResult:
    """
    Simulate the shift the options describe (and write ``--mcap`` if given).

    :raises ConfigError: for bad parameters or options
    :raises SessionFileError: if the ``--mcap`` file cannot be written
    """
    preset, initial, force = shift_setup(args)
    result = _simulate(args, preset, initial, force)
    if getattr(args, 'mcap', None):
        from synchro_ros.io.offline_session import write_simulation
        write_simulation(args.mcap, result, preset.params, initial, args.mesh_angle,
                         args.seed, args.actuation)
    return result


def _simulate(args: argparse.Namespace, preset: Preset, initial: InitialState,
              force: float) -> SimulationResult:
    profile = make_profile(args.profile, force, args.ramp_rate, args.actuation,
                           args.sleeve_velocity)
    scenario = Scenario(initial, args.mesh_angle, args.seed, args.actuation)
    return simulate(preset.params, profile, duration_s=args.duration, sample_s=args.sample,
                    scenario=scenario)


def write_csv(path: str, result: SimulationResult) -> None:
    """Write one row per sample: time, phase, every state and force."""
    from synchro_ros.model import PHASE_NAMES
    names = list(result.states) + list(result.forces)
    columns = list(result.states.values()) + list(result.forces.values())
    try:
        with open(path, 'w', newline='') as out:
            writer = csv.writer(out)
            writer.writerow(['time_s', 'phase'] + names)
            for i, t in enumerate(result.time_s):
                writer.writerow([f'{t:.9g}', PHASE_NAMES[result.phase[i]]]
                                + [f'{c[i]:.9g}' for c in columns])
    except OSError as err:
        raise OutputError(f'cannot write --csv {path!r}: {err.strerror}') from None


def format_report(report: Dict[str, Any], events: List[Any]) -> str:
    """
    Return the report as aligned ``key  value`` lines, then the phase timeline.

    Spelled as on the graph (``shift_report``) and in CSV: booleans ``true``/``false``,
    missing values empty; floats to 6 significant digits.
    """
    lines = []
    width = max(len(k) for k in report)
    for key, value in report.items():
        if isinstance(value, float):
            value = f'{value:.6g}'
        elif isinstance(value, bool):
            value = 'true' if value else 'false'
        elif value is None:
            value = ''
        lines.append(f'{key:<{width}}  {value}'.rstrip())
    lines.append('')
    lines.append('phase timeline:')
    for ev in events:
        lines.append(f'  {ev.time_s:10.6f} s  {ev.to_phase.public_name:<18} {ev.reason}')
    return '\n'.join(lines)


@pipe_safe
def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``synchro_sim`` (one shift, or ``sweep`` / ``montecarlo``); return the status."""
    args = build_parser().parse_args(argv)
    if args.command == 'gearbox':
        return sim_gearbox.run(args)
    if args.command:
        return sim_batch.run(args.command, args)
    try:
        result = run_shift(args)
        if args.csv:
            write_csv(args.csv, result)
        if args.plot:
            from synchro_ros.plotting import diagram
            diagram.save(diagram.from_result(result, title_prefix=args.model or args.preset),
                         args.plot)
    except SynchroError as err:
        print(f'synchro_sim: error: {err}', file=sys.stderr)
        return 2
    if result.status != 'running':
        print(f'synchro_sim: error: the model failed: {result.message}', file=sys.stderr)
        return 3
    if result.report is None:
        print(f'synchro_sim: error: the shift did not end within --duration {args.duration} s '
              f'(phase {result.events[-1].to_phase.public_name if result.events else "neutral"})',
              file=sys.stderr)
        return 4
    if args.json:
        print(json.dumps(result.report, allow_nan=False, default=str))
    else:
        print(format_report(result.report, result.events))
    return 0


if __name__ == '__main__':
    sys.exit(main())
