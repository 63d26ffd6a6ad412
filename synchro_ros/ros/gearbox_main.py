"""
``synchro_gearbox``'s entry point: build the live gearbox, start it, spin until a signal.

A second node of its own name on the graph ends the start (``--allow-duplicate``).
"""

import signal
import sys
import threading
from typing import Optional, Sequence

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from synchro_ros.errors import SynchroError
from synchro_ros.ros import twin_core as core
from synchro_ros.ros import twin_guard
from synchro_ros.ros.gearbox_node import GearboxNode

USAGE = ('usage: synchro_gearbox [--help] [--allow-duplicate] [--ros-args -p NAME:=VALUE ... '
         '-r __ns:=/NAMESPACE --params-file FILE]\n'
         'The layshaft gearbox digital twin (gear_request, lever_force, clutch in; '
         'joint_states, gear, shift_report, /diagnostics out).\n'
         '--allow-duplicate runs even if a node of the same name is on the graph.\n'
         'Parameters and topics: README.md, docs/interfaces.md.')


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``synchro_gearbox`` until SIGINT or SIGTERM; exit 2 for an invalid parameter."""
    argv = list(sys.argv if argv is None else ['synchro_gearbox', *argv])
    extra = remove_ros_args(argv)[1:]
    if extra in (['-h'], ['--help']):
        print(USAGE)
        return 0
    allow_duplicate = '--allow-duplicate' in extra
    unknown = [a for a in extra if a != '--allow-duplicate']
    if unknown:
        print(f'synchro_gearbox: unknown argument(s) {" ".join(unknown)} (parameters go '
              'after --ros-args: -p NAME:=VALUE)', file=sys.stderr)
        return 2
    stop = threading.Event()
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as err:  # noqa: B902 - rcl reports bad --ros-args as RCLError
        print(f'synchro_gearbox: bad ROS arguments: {str(err).splitlines()[0]}',
              file=sys.stderr)
        return 2
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        node = GearboxNode()
    except (SynchroError, _rclpy.RCLError) as err:
        print(f'synchro_gearbox: {" ".join(str(err).split())}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    node.start()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    core.settle_gc()
    # Wakes the loop: a signal or a failed stepping thread is seen within 0.2 s.
    node.create_timer(0.2, lambda: None, clock=Clock(clock_type=ClockType.STEADY_TIME))
    duplicates = None if allow_duplicate else twin_guard.DuplicateCheck(
        [node.get_fully_qualified_name()])
    try:
        refusal = twin_guard.spin(executor, [node], stop, duplicates)
        if refusal:
            print(f'synchro_gearbox: {refusal}', file=sys.stderr)
            return 2
    finally:
        node.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 1 if node.failure else 0


if __name__ == '__main__':
    sys.exit(main())
