"""
``synchro_fit``: calibrate model parameters to measured sessions.

Reads the shifts of one or more MCAP sessions (:mod:`synchro_ros.io.fit_data`; a map
file for foreign topic and joint names), fits the chosen ``model.*`` keys by least
squares (:mod:`synchro_ros.studies.calibration`) and prints each estimate with its
95 % confidence interval and the residual RMS before and after; ``--out`` writes a
calibrated model YAML that ``synchro_sim --model`` and the twin's ``preset`` accept,
``--plot`` a PNG of measured against fitted traces.
"""

import argparse
import json
import sys
from typing import List, Optional, Sequence

from synchro_ros.cli.args import Parser
from synchro_ros.console import pipe_safe
from synchro_ros.errors import OutputError, SynchroError
from synchro_ros.io import fit_data
from synchro_ros.io.config import load_preset, Preset
from synchro_ros.studies import calibration
from synchro_ros.studies.calibration import FitResult, UNITS

PROG = 'synchro_fit'


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    ap = Parser(prog=PROG, description='Fit model parameters to the shifts of measured '
                'sessions (least squares on speed, sleeve position and cone torque traces).')
    ap.add_argument('sessions', nargs='+', metavar='SESSION.mcap')
    ap.add_argument('--fit', required=True, metavar='KEY[,KEY...]',
                    help='model.<group>.<name> keys to estimate, e.g. '
                    'model.cone.friction_coefficient,model.input.inertia_kgm2')
    src = ap.add_mutually_exclusive_group()
    src.add_argument('--preset', default='passenger_car',
                     help='the model the fit starts from: passenger_car (default), '
                     'heavy_truck')
    src.add_argument('--model', metavar='FILE', help='a model YAML file to start from')
    ap.add_argument('--map', metavar='FILE',
                    help='YAML map of topic and joint names for foreign sessions')
    ap.add_argument('--out', metavar='FILE.yaml', help='write the calibrated model here')
    ap.add_argument('--plot', metavar='PNG', help='draw measured against fitted traces')
    ap.add_argument('--json', action='store_true',
                    help='print one JSON object: estimates, rms_before, rms_after, shifts')
    return ap


def read_all(paths: Sequence[str], map_file: Optional[str]) -> List[fit_data.MeasuredShift]:
    """
    Return the shifts of every session, in order.

    :raises SynchroError: for a bad map file, a damaged file or a session without shifts
    """
    fit_map = fit_data.load_map(map_file) if map_file else fit_data.FitMap()
    shifts = []
    for path in paths:
        found = fit_data.read_shifts(path, fit_map)
        if not found:
            raise SynchroError(f'{path}: no shifts found (no knob force above '
                               f'{fit_map.force_threshold_n:g} N followed by a '
                               'synchronization from a slip of at least '
                               f'{fit_data.MIN_SLIP_RAD_S:g} rad/s)')
        shifts.extend(found)
    return shifts


@pipe_safe
def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``synchro_fit``; return the exit status."""
    args = build_parser().parse_args(argv)
    try:
        keys = [k.strip() for k in args.fit.split(',') if k.strip()]
        calibration.check_keys(keys)
        preset = load_preset(args.model or args.preset)
        if args.plot:
            from synchro_ros.plotting import pyplot
            pyplot()            # a missing matplotlib before minutes of fitting
        shifts = read_all(args.sessions, args.map)
        result = calibration.fit(shifts, preset.params, keys)
        if args.out:
            write_model(args.out, preset, result)
        if args.plot:
            from synchro_ros.plotting import fit_plot
            fit_plot.save(result.traces, title(result), args.plot)
    except SynchroError as err:
        print(f'{PROG}: error: {err}', file=sys.stderr)
        return 2
    print(json.dumps(as_json(result)) if args.json else report(result, args))
    return 0


def as_json(result: FitResult) -> dict:
    """Return the ``--json`` object (RMS: clutch-gear speed residual [rad/s])."""
    return {'estimates': {e.key: {'value': e.value, 'ci95': list(e.ci95)}
                          for e in result.estimates},
            'rms_before': result.rms_before['gear_speed'],
            'rms_after': result.rms_after['gear_speed'], 'shifts': result.shifts}


def title(result: FitResult) -> str:
    """Return a one-line summary of the estimates."""
    return '; '.join(f'{e.key.split(".", 1)[1]} = {e.value:.5g} '
                     f'[{e.ci95[0]:.4g}, {e.ci95[1]:.4g}]' for e in result.estimates)


def report(result: FitResult, args: argparse.Namespace) -> str:
    """Return the text report."""
    lines = [f'{result.shifts} shifts, {result.samples} residuals, {result.evaluations} '
             'residual and Jacobian evaluations (lag-1 autocorrelation '
             f'{result.autocorrelation:.2f})', '']
    width = max(len(e.key) for e in result.estimates)
    lines.append(f'{"parameter":{width}}  {"start":>11}  {"estimate":>11}  95 % interval')
    for e in result.estimates:
        lines.append(f'{e.key:{width}}  {e.start:11.5g}  {e.value:11.5g}  '
                     f'[{e.ci95[0]:.6g}, {e.ci95[1]:.6g}]  '
                     f'(+-{100 * e.relative_half_width:.2f} %)')
    lines += ['', f'{"residual RMS":{width}}  {"before":>11}  {"after":>11}']
    for name, before in result.rms_before.items():
        lines.append(f'{name + " [" + UNITS[name] + "]":{width}}  {before:11.4g}  '
                     f'{result.rms_after[name]:11.4g}')
    if args.out:
        lines.append(f'\ncalibrated model: {args.out}')
    if args.plot:
        lines.append(f'plot: {args.plot}')
    return '\n'.join(lines)


def write_model(path: str, preset: Preset, result: FitResult) -> None:
    """
    Write the calibrated model as a preset YAML (``synchro_sim --model``, ``preset``).

    :raises OutputError: if the file cannot be written
    """
    import yaml
    model: dict = {}
    for key, value in result.params.to_mapping().items():
        _, group, name = key.split('.')
        model.setdefault(group, {})[name] = value
    doc = {'preset': f'{preset.name}_calibrated',
           'initial': {'input_speed_rad_s': preset.initial.input_speed_rad_s,
                       'output_speed_rad_s': preset.initial.output_speed_rad_s},
           'shift': {'knob_force_n': preset.knob_force_n}, 'model': model}
    header = ''.join(f'# {e.key} = {e.value!r}  (95 % interval [{e.ci95[0]!r}, '
                     f'{e.ci95[1]!r}], start {e.start!r})\n' for e in result.estimates)
    text = (f'# Calibrated by synchro_fit from {result.shifts} shifts, starting from '
            f'{preset.name}.\n' + header + yaml.safe_dump(doc, sort_keys=False))
    try:
        with open(path, 'w', encoding='utf-8') as out:
            out.write(text)
    except OSError as err:
        raise OutputError(f'cannot write {path!r}: {err.strerror or err}') from None


if __name__ == '__main__':
    sys.exit(main())
