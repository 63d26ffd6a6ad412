"""
The command-line argument module of the offline tools: the parser, shared options.

:class:`Parser` (from :mod:`synchro_ros.console`, where the ROS executables take it
too) is the ``argparse.ArgumentParser`` of every ``synchro_*`` command: its errors are
one line on stderr and exit status 2. :func:`add_shift_options` and
:func:`shift_setup` describe one shift, for ``synchro_sim`` and its ``sweep`` and
``montecarlo`` subcommands alike, with the bounds on what a request may ask for
(duration, samples of one run, samples of a batch).
"""

import argparse
import math
from typing import Dict, Sequence, Tuple

from synchro_ros.console import Parser  # noqa: F401 - the one parser class
from synchro_ros.errors import ConfigError
from synchro_ros.io.config import load_preset, Preset
from synchro_ros.model import InitialState
from synchro_ros.model.state import MAX_SPEED_RAD_S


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


def add_engine_options(ap: argparse.ArgumentParser) -> None:
    """Add ``--workers`` and ``--dask`` (where the runs of a batch or study go)."""
    ap.add_argument('--workers', metavar='N', default=None,
                    help='run on N local processes (default 1: this one; auto: the cores)')
    ap.add_argument('--dask', metavar='ADDRESS', default=None,
                    help='run on a dask.distributed scheduler tcp://HOST:PORT, or local '
                    "(a LocalCluster); needs pip install 'synchro_ros[cluster]'")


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


MAX_DURATION_S = 100.0
MAX_SAMPLES = 1_000_000
MAX_BATCH_SAMPLES = 1_000_000_000   # e.g. 500 000 runs at the default sampling
BYTES_PER_SAMPLE = 250   # the time series of one sample: states, forces, phase


def sample_count(duration_s: float, sample_s: float) -> int:
    """Return the number of output samples of one run (both ends included)."""
    return int(duration_s / sample_s) + 1


def check_budget(duration_s: float, sample_s: float, runs: int = 1) -> None:
    """
    Refuse a run (or batch of ``runs``) whose time series would not fit in memory.

    :raises ConfigError: if one run asks for more than MAX_SAMPLES samples or a batch
        for more than MAX_BATCH_SAMPLES in all
    """
    samples = sample_count(duration_s, sample_s)
    if samples > MAX_SAMPLES:
        raise ConfigError(
            f'--duration {duration_s:g} s at --sample {sample_s:g} s asks for {samples} '
            f'samples (about {samples * BYTES_PER_SAMPLE / 2**30:.1f} GiB); at most '
            f'{MAX_SAMPLES}: raise --sample or shorten --duration')
    if runs * samples > MAX_BATCH_SAMPLES:
        raise ConfigError(
            f'{runs} runs of {samples} samples each are {runs * samples} samples; at most '
            f'{MAX_BATCH_SAMPLES} in one batch: fewer runs or a coarser --sample')


def shift_setup(args: argparse.Namespace) -> Tuple[Preset, InitialState, float]:
    """
    Return the preset (with ``--set``), the initial speeds and the knob force.

    :raises ConfigError: for bad parameters or options
    """
    preset = load_preset(args.model or args.preset, parse_overrides(args.set))
    initial = _initial(preset, args)
    force = preset.knob_force_n if args.force is None else args.force
    for name, value in (('--force', force), ('--ramp-rate', args.ramp_rate),
                        ('--duration', args.duration), ('--sample', args.sample),
                        ('--mesh-angle', 0.0 if args.mesh_angle is None else args.mesh_angle),
                        ('--sleeve-velocity', args.sleeve_velocity)):
        if not math.isfinite(value):
            raise ConfigError(f'{name} = {value} is not finite')
    if args.duration <= 0 or not 0 < args.sample <= args.duration:
        raise ConfigError(f'--duration = {args.duration} s and --sample = {args.sample} s '
                          'must satisfy 0 < sample <= duration')
    if args.duration > MAX_DURATION_S:
        raise ConfigError(f'--duration = {args.duration:g} s is longer than '
                          f'{MAX_DURATION_S:g} s (a shift takes well under a second)')
    check_budget(args.duration, args.sample)
    return preset, initial, force


def _initial(preset: Preset, args: argparse.Namespace) -> InitialState:
    ini = preset.initial
    w_in = ini.input_speed_rad_s if args.input_speed is None else args.input_speed
    w_out = ini.output_speed_rad_s if args.output_speed is None else args.output_speed
    for name, value in (('--input-speed', w_in), ('--output-speed', w_out)):
        if not math.isfinite(value) or abs(value) > MAX_SPEED_RAD_S:
            raise ConfigError(f'{name} = {value} rad/s is out of range '
                              f'[-{MAX_SPEED_RAD_S:g}, {MAX_SPEED_RAD_S:g}]')
    return InitialState(w_in, w_out)
