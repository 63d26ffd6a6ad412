"""
``synchro_replay --resimulate``: re-run a session's commands and print the comparison.

The re-simulation itself is :mod:`synchro_ros.io.resimulate`; this module turns its
result into the per-signal table and an exit status (no ROS needed).
"""

from pathlib import Path
import sys

from synchro_ros.errors import SynchroError
from synchro_ros.io.gearbox_resimulate import is_gearbox_session, resimulate_gearbox
from synchro_ros.io.resimulate import MAX_STEPS, resimulate, ResimulationResult


def format_result(result: ResimulationResult, rtol: float, atol: float) -> str:
    """Return the per-signal table and the verdict."""
    lines = [f'{"signal":<24} {"max deviation":>14} {"allowed":>11} {"samples":>8}']
    for s in sorted(result.signals.values(), key=lambda s: s.name):
        lines.append(f'{s.name:<24} {s.max_abs:14.3e} {s.limit(rtol, atol):11.3e} '
                     f'{s.samples:8d}')
    bad = result.failures(rtol, atol)
    lines.append(f'{result.steps} model steps in {result.segments} segment(s), '
                 f'{result.reports_compared} shift report(s) compared')
    lines.append('FAIL: ' + ', '.join(bad) if bad else 'PASS: the session re-simulates')
    return '\n'.join(lines)


def run(path: Path, args: object) -> int:
    """
    Re-simulate for ``synchro_replay --resimulate``; print the table.

    :param path: the session file.
    :param args: the parsed options (``rtol``, ``atol``, ``set``, ``max_steps``).
    :return: 0 within tolerance, 1 beyond it, 2 if the file cannot be re-simulated
    """
    rtol = getattr(args, 'rtol', 1e-6)
    atol = getattr(args, 'atol', 1e-9)
    overrides = {}
    for item in getattr(args, 'set', None) or []:
        key, sep, value = item.partition('=')
        if not sep:
            print(f'synchro_replay: error: --set {item!r} is not KEY=VALUE', file=sys.stderr)
            return 2
        overrides[key.strip()] = value.strip()
    try:
        run_session = resimulate_gearbox if is_gearbox_session(path) else resimulate
        result = run_session(path, overrides, getattr(args, 'max_steps', None) or MAX_STEPS)
    except SynchroError as err:
        print(f'synchro_replay: error: {err}', file=sys.stderr)
        return 2
    print(format_result(result, rtol, atol))
    return 1 if result.failures(rtol, atol) else 0
