"""
launch/synchro_twin.launch.py: what it starts, with and without the ROS launch packages.

``launch`` and ``launch_ros`` come with a ROS 2 distribution and are not on PyPI: without
them the description is built against recording stand-ins, which checks what it asks
for (the executable, its arguments, the launch arguments); with them it is built for
real.
"""

import importlib.util
import pathlib
import runpy
import sys
import types

import pytest
from synchro_ros.ros import twin_core
from test_package_layout import _console_scripts

LAUNCH_FILE = pathlib.Path(__file__).resolve().parent.parent / 'launch' / 'synchro_twin.launch.py'


class _Recorder:
    """A stand-in launch action or substitution: keeps its arguments."""

    def __init__(self, *args, **kwargs) -> None:
        self.args, self.kwargs = args, kwargs


def _stand_ins(monkeypatch) -> None:
    names = {'launch': ['LaunchDescription'],
             'launch.actions': ['DeclareLaunchArgument'],
             'launch.conditions': ['IfCondition', 'UnlessCondition'],
             'launch.substitutions': ['LaunchConfiguration', 'PythonExpression'],
             'launch_ros': [], 'launch_ros.actions': ['LifecycleNode', 'Node']}
    for module, classes in names.items():
        stub = types.ModuleType(module)
        for name in classes:
            setattr(stub, name, type(name, (_Recorder,), {}))
        monkeypatch.setitem(sys.modules, module, stub)


def test_launch_description_starts_the_installed_twin(monkeypatch) -> None:
    _stand_ins(monkeypatch)
    description = runpy.run_path(str(LAUNCH_FILE))['generate_launch_description']()
    actions = description.args[0]
    declared = {a.args[0] if a.args else a.kwargs.get('name')
                for a in actions if type(a).__name__ == 'DeclareLaunchArgument'}
    assert declared == {'namespace', 'params_file', 'use_sim_time', 'lifecycle'}
    nodes = {type(a).__name__: a.kwargs for a in actions if 'Node' in type(a).__name__}
    assert set(nodes) == {'Node', 'LifecycleNode'}
    for kwargs in nodes.values():
        assert kwargs['package'] == 'synchro_ros' and kwargs['name'] == 'synchro_twin'
        assert kwargs['executable'] in _console_scripts()
    # The managed variant's extra argument is one synchro_twin accepts.
    assert twin_core.parse_args(nodes['LifecycleNode']['arguments']) == (None, False, True)


@pytest.mark.skipif(importlib.util.find_spec('launch_ros') is None,
                    reason='launch_ros is not installed (a ROS 2 distribution package, '
                    'not on PyPI)')
def test_launch_description_builds_with_launch_ros() -> None:
    description = runpy.run_path(str(LAUNCH_FILE))['generate_launch_description']()
    assert len(description.entities) == 6
