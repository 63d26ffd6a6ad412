"""
``synchro_twin``'s entry point: build the twins, start them, spin until a signal.

One twin, or one per namespace of ``--namespaces`` in this process (one executor); a
second node of a twin's own name on the graph ends the start (``--allow-duplicate``).
"""

import signal
import sys
import threading
from typing import List, Optional, Sequence

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from synchro_ros.errors import SynchroError
from synchro_ros.ros import twin_core as core
from synchro_ros.ros import twin_guard
from synchro_ros.ros.twin_node import TwinNode

USAGE = ('usage: synchro_twin [--help] [--namespaces /NS1,/NS2,...] [--allow-duplicate] '
         '[--lifecycle] '
         '[--ros-args '
         '-p NAME:=VALUE ... -r __ns:=/NAMESPACE --params-file FILE]\n'
         '--namespaces runs one twin per namespace in this process (one executor).\n'
         '--allow-duplicate runs even if a node of the same name is on the graph.\n'
         '--lifecycle makes each twin a managed node: it steps and publishes once '
         'configured and activated (lifecycle_msgs services).\n'
         'The synchronizer digital twin. Parameters and topics: README.md, '
         'docs/interfaces.md.')


def make_twins(namespaces: Optional[List[str]], lifecycle: bool = False) -> List[TwinNode]:
    """
    Construct one twin per namespace (one twin without namespaces); none started.

    :param namespaces: the namespaces of ``--namespaces``, or None.
    :param lifecycle: managed nodes (:class:`~synchro_ros.ros.twin_lifecycle.LifecycleTwin`).
    :return: the nodes.
    :raises SynchroError: for an invalid parameter (the nodes built so far destroyed).
    """
    nodes: List[TwinNode] = []
    kind = TwinNode
    if lifecycle:
        from synchro_ros.ros.twin_lifecycle import LifecycleTwin
        kind = LifecycleTwin
    try:
        for namespace in namespaces or [None]:
            nodes.append(kind() if namespace is None else kind(namespace=namespace))
    except (SynchroError, _rclpy.RCLError):
        for node in nodes:
            node.close()
            node.destroy_node()
        raise
    return nodes


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``synchro_twin`` until SIGINT or SIGTERM; exit 2 for an invalid parameter."""
    argv = list(sys.argv if argv is None else ['synchro_twin', *argv])
    extra = remove_ros_args(argv)[1:]
    if extra in (['-h'], ['--help']):
        print(USAGE)
        return 0
    try:
        namespaces, allow_duplicate, lifecycle = core.parse_args(extra)
    except ValueError as err:
        print(f'synchro_twin: {err}', file=sys.stderr)
        return 2
    stop = threading.Event()
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as err:  # noqa: B902 - rcl reports bad --ros-args as RCLError
        print(f'synchro_twin: bad ROS arguments: {str(err).splitlines()[0]}', file=sys.stderr)
        return 2
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        nodes = make_twins(namespaces, lifecycle)
    except (SynchroError, _rclpy.RCLError) as err:
        # RCLError: rcl cannot make the node (e.g. security asked of a DDS without it).
        print(f'synchro_twin: {" ".join(str(err).split())}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    for node in nodes:
        if lifecycle:     # started by its activation; the last shutdown ends the process
            node.when_finalized(lambda: all(n.finalized for n in nodes) and stop.set())
        else:
            node.start()
    executor = SingleThreadedExecutor()
    for node in nodes:
        executor.add_node(node)
    core.settle_gc()
    # A 5 Hz timer doing nothing wakes the loop: a signal or a failed stepping thread is
    # seen within 0.2 s.
    nodes[0].create_timer(0.2, lambda: None, clock=Clock(clock_type=ClockType.STEADY_TIME))
    duplicates = None if allow_duplicate else twin_guard.DuplicateCheck(
        [node.get_fully_qualified_name() for node in nodes])
    try:
        refusal = twin_guard.spin(executor, nodes, stop, duplicates)
        if refusal:
            print(f'synchro_twin: {refusal}', file=sys.stderr)
            return 2
    finally:
        for node in nodes:
            node.close()
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 1 if any(node.failure for node in nodes) else 0


if __name__ == '__main__':
    sys.exit(main())
