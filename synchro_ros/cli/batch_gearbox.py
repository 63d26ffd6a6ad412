"""
``--gearbox`` of ``synchro_sim sweep`` and ``montecarlo``: each run a gearbox shift sequence.

With ``--gearbox`` a run is ``synchro_sim gearbox`` without its time series: the shifts
of ``--shifts`` on a gearbox preset (``--preset`` takes the gearbox presets, and the
synchronizer presets name their vehicle's box: ``passenger_car`` is
``passenger_car_6speed``; ``--model FILE`` a gearbox YAML file), with ``--set``,
``--force``, ``--output-speed``, ``--mesh-angle``, ``--seed``, ``--clutch-drag``,
``--clutch-closed`` and ``--throttle`` as there. The single-shift options that a
gearbox run does not take (``--profile``, ``--input-speed``, ...) are refused.
"""

import argparse
from typing import Any, Dict, List

from synchro_ros.cli import sim_gearbox
from synchro_ros.cli.args import add_shift_options
from synchro_ros.errors import ConfigError
from synchro_ros.studies import gearbox_batch
from synchro_ros.studies.gearbox_common import GEARBOX_OF

TABLE_KEYS = ('outcome', 'sync_time_s', 'total_shift_time_s', 'cone_friction_work_j')
SUMMARY_KEYS = ('delta_omega_at_sync_start_rad_s', 'sync_time_s', 'shift_time_s',
                'total_shift_time_s', 'pull_out_force_n', 'peak_sleeve_force_n',
                'second_bump_peak_n', 'cone_friction_work_j')
PLOT_KEYS = ('sync_time_s', 'total_shift_time_s')
GEARBOX_ONLY = ('shifts', 'clutch_drag', 'clutch_closed', 'throttle')
SINGLE_ONLY = ('profile', 'ramp_rate', 'actuation', 'sleeve_velocity', 'input_speed',
               'duration', 'sample')


def add_options(ap: argparse.ArgumentParser) -> None:
    """Add ``--gearbox`` and the options of a gearbox run."""
    group = ap.add_argument_group('gearbox runs (--gearbox)')
    group.add_argument('--gearbox', action='store_true',
                       help='each run is a shift sequence (--shifts) on a gearbox preset')
    group.add_argument('--shifts', metavar='A-B,B-C,...',
                       help='the shifts of each gearbox run (needs --gearbox)')
    group.add_argument('--clutch-drag', type=float, metavar='NM',
                       help='residual drag of the open clutch (model.clutch.drag_torque_nm)')
    group.add_argument('--clutch-closed', action='store_true',
                       help='leave the clutch closed during the shifts')
    group.add_argument('--throttle', type=float, default=0.0, metavar='NM',
                       help='engine torque demand during the shifts [N m] (default 0)')


def _single_defaults() -> Dict[str, Any]:
    ap = argparse.ArgumentParser(add_help=False)
    add_shift_options(ap)
    return {name: ap.get_default(name) for name in SINGLE_ONLY}


def _option(name: str) -> str:
    return '--' + name.replace('_', '-')


def check_mode(args: argparse.Namespace) -> None:
    """
    Refuse options of the other kind of run (gearbox options without ``--gearbox``).

    :raises ConfigError: naming the first such option
    """
    if args.gearbox:
        if not args.shifts:
            raise ConfigError('--gearbox needs --shifts A-B,B-C,...')
        for name, default in _single_defaults().items():
            if getattr(args, name) != default:
                raise ConfigError(f'{_option(name)} does not apply to gearbox runs '
                                  "(the preset's shift: section drives them)")
        return
    given = {'shifts': args.shifts is not None, 'clutch_drag': args.clutch_drag is not None,
             'clutch_closed': args.clutch_closed, 'throttle': args.throttle != 0.0}
    used = [name for name in GEARBOX_ONLY if given[name]]
    if used:
        raise ConfigError(f'{_option(used[0])} needs --gearbox')


def base_run(args: argparse.Namespace) -> gearbox_batch.GearboxBase:
    """
    Return the sequence every run of the batch varies, from the options.

    :raises ConfigError: for bad options or parameters
    """
    options = argparse.Namespace(**vars(args))
    options.preset = args.model or GEARBOX_OF.get(args.preset, args.preset)
    preset, shifts, speed, plan = sim_gearbox.setup(options)
    return gearbox_batch.check_run(gearbox_batch.GearboxBase(
        preset.params, tuple(shifts), speed, plan, args.mesh_angle, args.seed))


def table_keys(base: gearbox_batch.GearboxBase) -> List[str]:
    """Return the columns of the sweep table after the run and the swept value."""
    if len(base.shifts) == 1:
        return ['status', 'mesh_situation', 'delta_omega_at_sync_start_rad_s',
                *TABLE_KEYS[1:]]
    return ['status'] + gearbox_batch.keys_of(base, TABLE_KEYS[:3])


def summary_keys(base: gearbox_batch.GearboxBase) -> List[str]:
    """Return the keys of the Monte Carlo statistics table."""
    return gearbox_batch.keys_of(base, SUMMARY_KEYS)


def plot_keys(base: gearbox_batch.GearboxBase) -> List[str]:
    """Return the default metrics of a gearbox sweep figure."""
    return gearbox_batch.keys_of(base, PLOT_KEYS)
