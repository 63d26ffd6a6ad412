"""
``synchro_study``: run one engineering study; write NAME.png and NAME.csv.

Studies: ``timing`` (shift and synchronization time against Δω0, J1 and force, with
the closed form), ``second_bump`` (peak and ratio over the mesh angle, the four mesh
situations, a Monte Carlo distribution), ``design_map`` (blocking margin and clash
over cone friction and chamfer angle), ``friction_work`` (friction work, specific
work and ring temperature rise against force and speed difference); on the gearbox
(the gearbox preset of the vehicle ``--preset`` names, or a gearbox preset): ``shift_map``
(sync and shift time of every up- and downshift against vehicle speed) and
``shift_feel`` (knob force against knob travel through a 1 -> 2 shift, Kim et al.).
"""

import argparse
import importlib
import os
import sys
import time
from typing import Optional, Sequence

from synchro_ros.cli.args import add_engine_options, Parser
from synchro_ros.console import pipe_safe
from synchro_ros.errors import SynchroError
from synchro_ros.studies import parallel

STUDIES = ('timing', 'second_bump', 'design_map', 'friction_work', 'shift_map', 'shift_feel')


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    ap = Parser(prog='synchro_study', description='Run an engineering study of the '
                'synchronizer model and write NAME.png and NAME.csv.')
    ap.add_argument('name', choices=STUDIES, metavar='NAME',
                    help='one of: ' + ', '.join(STUDIES))
    ap.add_argument('--out', default='.', metavar='DIR',
                    help='output directory (created if missing; default: .)')
    ap.add_argument('--preset', default='passenger_car',
                    help='passenger_car (default), heavy_truck or a model YAML')
    ap.add_argument('--quick', action='store_true', help='few points (a quick check)')
    ap.add_argument('--dpi', type=int, default=90, help='PNG resolution (default 90)')
    add_engine_options(ap)
    return ap


def run_study(name: str, out_dir: str, preset: str = 'passenger_car', quick: bool = False,
              dpi: int = 90, workers: Optional[str] = None,
              dask: Optional[str] = None) -> Sequence[str]:
    """
    Run study ``name``; write its PNG and CSV into ``out_dir``; return both paths.

    ``workers`` and ``dask`` are those of ``--workers`` and ``--dask`` (the same results).

    :raises SynchroError: for a bad preset, a missing matplotlib or an unwritable path, a
        bad engine option or an unreachable scheduler
    """
    module = importlib.import_module(f'synchro_ros.studies.{name}')
    from synchro_ros.plotting import pyplot, save_figure
    from synchro_ros.studies import common
    pyplot()
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as err:
        raise SynchroError(f'cannot create --out {out_dir!r}: {err.strerror}') from None
    engine = parallel.make_engine(workers, dask)
    try:
        with parallel.using(engine):
            result = module.run(preset, quick)
    finally:
        parallel.close_engine(engine)
    png = os.path.join(out_dir, f'{name}.png')
    csv_path = os.path.join(out_dir, f'{name}.csv')
    common.write_csv(result, csv_path)
    save_figure(module.draw(result), png, dpi=dpi)
    return png, csv_path


@pipe_safe
def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``synchro_study``; return the exit status."""
    args = build_parser().parse_args(argv)
    if not 20 <= args.dpi <= 600:
        print(f'synchro_study: error: --dpi {args.dpi} is out of range [20, 600]',
              file=sys.stderr)
        return 2
    start = time.monotonic()
    try:
        paths = run_study(args.name, args.out, args.preset, args.quick, args.dpi,
                          args.workers, args.dask)
    except SynchroError as err:
        print(f'synchro_study: error: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('synchro_study: interrupted; nothing written', file=sys.stderr)
        return 130
    for path in paths:
        print(path)
    print(f'{args.name}: {time.monotonic() - start:.1f} s', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
