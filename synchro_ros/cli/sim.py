"""
``synchro_sim``: simulate one shift offline, without a ROS graph; sweeps; Monte Carlo.

Prints the shift report (``--json``: one JSON object and nothing else on stdout) and
optionally writes the time series to CSV and the shift diagram to PNG.  Bad keys or
values end the program with one line on stderr and exit code 2.

``synchro_sim sweep ...`` and ``synchro_sim montecarlo ...`` run batches of shifts
(:mod:`synchro_ros.cli.sim_batch`).
"""

import argparse
import csv
import json
import math
import sys
from typing import Any, Dict, List, Optional, Sequence, Tuple

from synchro_ros.errors import ConfigError, SynchroError
from synchro_ros.io.config import load_preset, Preset
from synchro_ros.model import InitialState, make_profile, Scenario, simulate, SimulationResult


class _Parser(argparse.ArgumentParser):
    """Argument parser whose errors are one line on stderr."""

    def error(self, message: str) -> None:
        """Print one line and exit with status 2."""
        self.exit(2, f'{self.prog}: error: {message}\n')


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of one shift."""
    ap = _Parser(prog='synchro_sim', description='Simulate one synchronizer shift offline '
                 'and print its shift report. Batches: "synchro_sim sweep --help", '
                 '"synchro_sim montecarlo --help".')
    add_shift_options(ap)
    ap.add_argument('--json', action='store_true', help='print only the report as JSON')
    ap.add_argument('--csv', metavar='FILE', help='write the time series to FILE')
    ap.add_argument('--plot', metavar='FILE',
                    help='draw the shift diagram to FILE (PNG; needs matplotlib)')
    ap.add_argument('--mcap', metavar='FILE',
                    help='write the run as a session file (new FILE; re-simulates with '
                         'synchro_replay --resimulate, plots with synchro_plot)')
    return ap


def add_shift_options(ap: argparse.ArgumentParser) -> None:
    """Add the options that describe one shift (shared with sweeps and Monte Carlo)."""
    src = ap.add_mutually_exclusive_group()
    src.add_argument('--preset', default='passenger_car',
                     help='passenger_car (default) or heavy_truck')
    src.add_argument('--model', metavar='FILE', help='a model YAML file instead of a preset')
    ap.add_argument('--set', metavar='KEY=VALUE', action='append', default=[],
                    help='override a model parameter, e.g. model.cone.count=2 (repeatable)')
    ap.add_argument('--profile', choices=('step', 'ramp', 'driver'), default='step')
    ap.add_argument('--force', type=float, metavar='N',
                    help="knob force [N] (default: the preset's)")
    ap.add_argument('--ramp-rate', type=float, default=2000.0, metavar='N_PER_S',
                    help='knob force rise rate of the ramp profile [N/s]')
    ap.add_argument('--actuation', choices=('force', 'velocity'), default='force',
                    help='force-driven (knob) or velocity-driven (actuator) sleeve')
    ap.add_argument('--sleeve-velocity', type=float, default=0.1, metavar='M_S',
                    help='commanded sleeve velocity in velocity mode [m/s]')
    ap.add_argument('--input-speed', type=float, metavar='RAD_S')
    ap.add_argument('--output-speed', type=float, metavar='RAD_S')
    ap.add_argument('--mesh-angle', type=float, metavar='RAD',
                    help='sleeve-to-gap angle at phase 6 in [0, 2*pi/N); default random')
    ap.add_argument('--seed', type=int, default=0, help='seed of the mesh-angle generator')
    ap.add_argument('--duration', type=float, default=2.0, metavar='S',
                    help='longest simulated time [s]')
    ap.add_argument('--sample', type=float, default=1e-3, metavar='S',
                    help='output sample period [s]')


def parse_overrides(items: Sequence[str]) -> Dict[str, str]:
    """
    Turn ``KEY=VALUE`` strings into a mapping.

    :raises ConfigError: for an item without ``=``
    """
    out = {}
    for item in items:
        key, sep, value = item.partition('=')
        if not sep or not key.strip():
            raise ConfigError(f'--set {item!r} is not KEY=VALUE')
        out[key.strip()] = value.strip()
    return out


def shift_setup(args: argparse.Namespace) -> Tuple[Preset, InitialState, float]:
    """
    Return the preset (with ``--set``), the initial speeds and the knob force.

    :raises ConfigError: for bad parameters or options
    """
    preset = load_preset(args.model or args.preset, parse_overrides(args.set))
    initial = _initial(preset, args)
    force = preset.knob_force_n if args.force is None else args.force
    for name, value in (('--force', force), ('--ramp-rate', args.ramp_rate),
                        ('--duration', args.duration), ('--sample', args.sample)):
        if not math.isfinite(value):
            raise ConfigError(f'{name} = {value} is not finite')
    if args.duration <= 0 or not 0 < args.sample <= args.duration:
        raise ConfigError(f'--duration = {args.duration} s and --sample = {args.sample} s '
                          'must satisfy 0 < sample <= duration')
    return preset, initial, force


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


def _initial(preset: Preset, args: argparse.Namespace) -> InitialState:
    ini = preset.initial
    w_in = ini.input_speed_rad_s if args.input_speed is None else args.input_speed
    w_out = ini.output_speed_rad_s if args.output_speed is None else args.output_speed
    for name, value in (('--input-speed', w_in), ('--output-speed', w_out)):
        if not math.isfinite(value) or abs(value) > 5000.0:
            raise ConfigError(f'{name} = {value} rad/s is out of range [-5000, 5000]')
    return InitialState(w_in, w_out)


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
        raise ConfigError(f'cannot write --csv {path!r}: {err.strerror}') from None


def format_report(report: Dict[str, Any], events: List[Any]) -> str:
    """Return the report as aligned ``key  value`` lines, then the phase timeline."""
    lines = []
    width = max(len(k) for k in report)
    for key, value in report.items():
        if isinstance(value, float):
            value = f'{value:.6g}'
        lines.append(f'{key:<{width}}  {value}')
    lines.append('')
    lines.append('phase timeline:')
    for ev in events:
        lines.append(f'  {ev.time_s:10.6f} s  {ev.to_phase.public_name:<18} {ev.reason}')
    return '\n'.join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``synchro_sim`` (one shift, or ``sweep`` / ``montecarlo``); return the status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in ('sweep', 'montecarlo'):
        from synchro_ros.cli import sim_batch
        return sim_batch.main(argv[0], argv[1:])
    args = build_parser().parse_args(argv)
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
    try:
        if args.json:
            print(json.dumps(result.report, allow_nan=False, default=str))
        else:
            print(format_report(result.report, result.events))
        sys.stdout.flush()
    except BrokenPipeError:       # e.g. piped into head: not an error of ours
        sys.stdout = None
    return 0


if __name__ == '__main__':
    sys.exit(main())
