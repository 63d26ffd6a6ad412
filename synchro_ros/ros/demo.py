"""
``make demo``: the twin in its own process, one shift commanded from another.

Starts ``synchro_twin`` (own process group, recording the session), runs
``synchro_shift`` against it, prints the shift report and the session file, and stops
the twin cleanly: SIGINT, then SIGTERM and SIGKILL after timeouts, also on Ctrl-C.
Without ``ROS_DOMAIN_ID`` it picks a private domain and keeps discovery on localhost.
"""

import argparse
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import List, Optional, Sequence

NAMESPACE = '/demo'


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of the demo."""
    parser = argparse.ArgumentParser(
        prog='python -m synchro_ros.ros.demo',
        description='Start synchro_twin, send one driver-like shift with synchro_shift, '
                    'print the report, stop the twin.')
    parser.add_argument('--output-dir', default='synchro_sessions',
                        help='session recording directory (default: synchro_sessions)')
    parser.add_argument('--no-record', action='store_true', help='do not record the session')
    parser.add_argument('--force', type=float, default=70.0, help='knob force [N] (default: 70)')
    parser.add_argument('--preset', default='passenger_car', help='model preset')
    return parser


def demo_env() -> dict:
    """Return the environment for the children: a private domain on localhost by default."""
    env = dict(os.environ)
    env.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 90 + 10))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    env['PYTHONUNBUFFERED'] = '1'
    return env


def stop_process(proc: subprocess.Popen, grace_s: float = 5.0) -> int:
    """
    Stop a child started in its own process group: SIGINT, SIGTERM, SIGKILL.

    :param proc: the child.
    :param grace_s: wait after each signal [s].
    :return: its exit code.
    """
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        if proc.poll() is not None:
            break
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            return proc.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            continue
    return proc.wait()


def newest_session(directory: Path, since: float) -> Optional[Path]:
    """Return the newest ``*.mcap`` in ``directory`` modified after ``since``, or None."""
    files = [f for f in directory.glob('*.mcap') if f.stat().st_mtime >= since - 1.0]
    return max(files, key=lambda f: f.stat().st_mtime) if files else None


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the demo; return the exit code of ``synchro_shift``."""
    args = build_parser().parse_args(argv)
    # Also when started with SIGINT ignored (a background job of a script), and on SIGTERM.
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
    env = demo_env()
    out_dir = Path(args.output_dir).resolve()
    twin_cmd: List[str] = [sys.executable, '-m', 'synchro_ros.ros.twin_main', '--ros-args',
                           '-r', f'__ns:={NAMESPACE}', '-p', f'preset:={args.preset}']
    if not args.no_record:
        twin_cmd += ['-p', 'recording.enabled:=true', '-p', f'recording.directory:={out_dir}']
    shift_cmd = [sys.executable, '-m', 'synchro_ros.ros.shift_node', '--namespace', NAMESPACE,
                 '--profile', 'driver', '--force', str(args.force), '--reset']
    print(f'demo: ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]}, twin at {NAMESPACE}', flush=True)
    started = time.time()
    twin = subprocess.Popen(twin_cmd, env=env, start_new_session=True)
    code = 2
    try:
        shift = subprocess.Popen(shift_cmd, env=env, start_new_session=True)
        try:
            code = shift.wait(timeout=60.0)
        except subprocess.TimeoutExpired:
            code = 2
        finally:
            stop_process(shift)
        if not args.no_record:
            time.sleep(1.2)   # the session then holds a /diagnostics message (1 Hz) too
    except KeyboardInterrupt:
        print('demo: interrupted, stopping the twin', file=sys.stderr)
        code = 130
    finally:
        twin_code = stop_process(twin)
    if twin_code not in (0, -signal.SIGINT):
        print(f'demo: synchro_twin exited with {twin_code}', file=sys.stderr)
    if not args.no_record and out_dir.is_dir():
        session = newest_session(out_dir, started)
        if session is not None:
            print(f'demo: session recorded to {session}')
    outcome = {0: 'engaged', 1: 'clash', 2: 'timeout or no twin'}.get(code, 'interrupted')
    print(f'demo: synchro_shift exit code {code} ({outcome})')
    return code


if __name__ == '__main__':
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        sys.exit(130)
