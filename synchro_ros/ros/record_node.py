"""
Record ROS 2 topics to a rosbag2-compatible MCAP session (``synchro_record``).

The recording itself is :class:`~synchro_ros.ros.session_recorder.SessionRecorder`
(re-exported here); this module is the command line around it.
"""

import argparse
import signal
import sys
import threading
from typing import Optional, Sequence

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from synchro_ros.console import Parser, pipe_safe
from synchro_ros.errors import ConfigError, SessionFileError, SynchroError
from synchro_ros.io.session_writer import COMPRESSIONS, WriterConfig
from synchro_ros.ros.session_recorder import (DRAIN_MAX, offered_profile,  # noqa: F401
                                              request_qos, SessionRecorder,
                                              SUBSCRIPTION_DEPTH)


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``synchro_record``."""
    parser = Parser(
        prog='synchro_record',
        description='Record ROS 2 topics to a rosbag2-compatible MCAP file '
                    '(synchro_<YYYYmmdd-HHMMSS>.mcap in the output directory).')
    parser.add_argument('topics', nargs='*', help='topics to record (default: all)')
    parser.add_argument('-a', '--all', action='store_true',
                        help='record every non-hidden topic, including ones appearing later')
    parser.add_argument('-o', '--output-dir', default='.',
                        help='directory for the session files (default: .)')
    parser.add_argument('--name', help='base file name instead of synchro_<time>')
    parser.add_argument('--compression', choices=sorted(COMPRESSIONS), default='zstd',
                        help='chunk compression (default: zstd)')
    parser.add_argument('--max-loss-s', type=float, default=1.0,
                        help='most data a crash may lose [s] (default: 1.0)')
    parser.add_argument('--split-size-mb', type=float, default=0.0,
                        help='start a new file past this size [MB]; 0 = never')
    parser.add_argument('--split-duration-s', type=float, default=0.0,
                        help='start a new file past this duration [s]; 0 = never')
    parser.add_argument('--bag-folder', action='store_true',
                        help='write a rosbag2 bag folder (NAME/NAME_0.mcap ... and '
                        'metadata.yaml); always so when splitting')
    parser.add_argument('--no-fsync', action='store_true',
                        help='do not fsync after each flush (page cache only)')
    return parser


@pipe_safe
def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``synchro_record`` until SIGINT or SIGTERM, then finish the file."""
    argv = list(sys.argv if argv is None else ['synchro_record', *argv])
    args = build_parser().parse_args(remove_ros_args(argv)[1:])
    try:
        if args.topics and args.all:
            raise ConfigError('give topics or --all, not both')
        config = WriterConfig(directory=args.output_dir, compression=args.compression,
                              max_loss_s=args.max_loss_s,
                              split_size_bytes=int(args.split_size_mb * 1e6),
                              split_duration_s=args.split_duration_s, fsync=not args.no_fsync,
                              bag_folder=args.bag_folder)
    except ConfigError as exc:
        print(f'synchro_record: {exc}', file=sys.stderr)
        return 2
    stop = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        stop.set()

    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node = rclpy.create_node('synchro_record')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    recorder = SessionRecorder(node, config, topics=args.topics or None, name=args.name)
    status = 0
    try:
        path = recorder.start()
        print(f'recording to {path}', flush=True)
        while not stop.is_set() and recorder.state == 'recording':
            executor.spin_once(timeout_sec=0.1)
        files = recorder.stop()
        if recorder.state == 'failed':
            raise SessionFileError(recorder.error)
        print(f'recorded {recorder.message_count} messages to '
              f'{" ".join(str(f) for f in files)}', flush=True)
    except SynchroError as exc:
        print(f'synchro_record: {exc}', file=sys.stderr)
        status = 1
    finally:
        recorder.stop()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
