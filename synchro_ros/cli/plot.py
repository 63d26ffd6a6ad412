"""
``synchro_plot``: draw the shift diagram of an MCAP session or a ``synchro_sim`` run.

Input: an MCAP session of the twin (``.mcap``) or a ``synchro_sim --csv`` file
(``.csv``). Output: a PNG with sleeve position, sleeve and knob force, clutch-gear and
output speeds with their difference, cone torque and ring temperature, the phases
shaded and numbered, and the main report figures in the title. Needs matplotlib (the
``plot`` extra); without it, one line on stderr and exit status 2.
"""

import argparse
import os
import sys
from typing import Optional, Sequence

from synchro_ros.cli.args import Parser
from synchro_ros.console import pipe_safe
from synchro_ros.errors import SynchroError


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
            data = diagram.from_csv(args.file)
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
