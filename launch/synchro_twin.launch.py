"""
Launch the synchronizer digital twin: ``ros2 launch synchro_ros synchro_twin.launch.py``.

Arguments (``NAME:=VALUE``):

- ``namespace`` (default empty): the twin's namespace (``/NS/joint_states``, ...);
- ``params_file`` (default empty: the installed ``config/synchro_twin.yaml``): a
  parameter YAML in the ``synchro_twin: ros__parameters:`` layout;
- ``use_sim_time`` (default false): follow ``/clock``;
- ``lifecycle`` (default false): start the twin as a managed node (unconfigured;
  ``ros2 lifecycle set /synchro_twin configure``, then ``activate``).

Needs the ``launch`` and ``launch_ros`` packages of a ROS 2 distribution (they are not
on PyPI); the tests do not use it.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import LifecycleNode, Node

ARGUMENTS = (
    ('namespace', '', 'namespace of the twin'),
    ('params_file', '', 'parameter YAML (empty: the installed config/synchro_twin.yaml)'),
    ('use_sim_time', 'false', 'follow /clock'),
    ('lifecycle', 'false', 'start as a managed (lifecycle) node'),
)


def generate_launch_description() -> LaunchDescription:
    """Return the launch description of one twin."""
    namespace = LaunchConfiguration('namespace')
    lifecycle = LaunchConfiguration('lifecycle')
    params = [{'use_sim_time': PythonExpression(
                   ["'", LaunchConfiguration('use_sim_time'), "'.lower() == 'true'"]),
               'params_file': LaunchConfiguration('params_file')}]
    common = {'package': 'synchro_ros', 'executable': 'synchro_twin', 'name': 'synchro_twin',
              'namespace': namespace, 'parameters': params, 'output': 'screen'}
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, default, text in ARGUMENTS),
        Node(condition=UnlessCondition(lifecycle), **common),
        LifecycleNode(condition=IfCondition(lifecycle), arguments=['--lifecycle'], **common),
    ])
