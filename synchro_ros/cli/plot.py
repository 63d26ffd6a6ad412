"""
``synchro_plot``: draw the shift diagram of an MCAP session or a ``synchro_sim`` run.

Input: an MCAP session of the twin (``.mcap``) or a ``synchro_sim --csv`` file
(``.csv``); a gearbox session (``synchro_gearbox``, ``synchro_sim gearbox --mcap``)
gives the gearbox sequence figure instead (speeds, rail and selector, knob forces,
clutch, shaded in gear / neutral / shifting). Output: a PNG with sleeve position,
sleeve and knob force, clutch-gear and output speeds with their difference, cone
torque and ring temperature, the phases shaded and numbered, and the main report
figures in the title. Needs matplotlib (the
``plot`` extra); without it, one line on stderr and exit status 2.
"""

import argparse
import os
import sys
from typing import Optional, Sequence

from synchro_ros.cli.args import Parser
from synchro_ros.console import pipe_safe
from synchro_ros.errors import SynchroError
from synchro_ros.io.gearbox_resimulate import is_gearbox_session


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    ap = Parser(prog='synchro_plot', description='Draw the shift diagram of an MCAP '
                'session or a synchro_sim --csv file to PNG.')
    ap.add_argument('file', metavar='FILE', help='FILE.mcap (a twin session) or FILE.csv '
                    '(from synchro_sim --csv)')
    ap.add_argument('--out', metavar='PNG', help='output file (default: FILE with .png)')
    ap.add_argument('--namespace', metavar='NS',
                    help="the twin's namespace in a session with several twins")
    ap.add_argument('--shift', type=int, default=1, metavar='K',
                    help='which shift of a session to draw, 1 = the first (default)')
    return ap


def _gearbox(path: str, namespace: Optional[str], out: str) -> None:
    """Draw a gearbox session's sequence: speeds, rail and selector, knob forces, clutch."""
    from synchro_ros.plotting import gearbox_plot, gearbox_session_series, save_figure
    series = gearbox_session_series.from_session(path, namespace)
    shifts = sum(1 for a, b in zip(series['gear'], series['gear'][1:])
                 if a == 'shifting' and b != 'shifting')
    title = f'{os.path.basename(path)}: {shifts} shift(s), gears ' + \
        ' '.join(g for k, g in enumerate(series['gear'])
                 if g != 'shifting' and (k == 0 or g != series['gear'][k - 1]))
    save_figure(gearbox_plot.draw_sequence(series, title), out)


@pipe_safe
def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``synchro_plot``; return the exit status."""
    args = build_parser().parse_args(argv)
    out = args.out or os.path.splitext(args.file)[0] + '.png'
    try:
        from synchro_ros.plotting import diagram, pyplot
        pyplot()
        if not os.path.isfile(args.file):
            raise SynchroError(f'{args.file!r} is not a readable file')
        if args.file.lower().endswith('.csv'):
            diagram.save(diagram.from_csv(args.file), out)
        elif is_gearbox_session(args.file):
            _gearbox(args.file, args.namespace, out)
        else:
            from synchro_ros.plotting import session_series
            data = session_series.from_session(args.file, args.namespace, args.shift)
            diagram.save(data, out)
    except SynchroError as err:
        print(f'synchro_plot: error: {err}', file=sys.stderr)
        return 2
    print(out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
