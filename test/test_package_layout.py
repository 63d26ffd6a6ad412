"""
Check the packaging contract: metadata, console scripts, installed layout, paths.

The colcon layout is checked by test_colcon_build.py; this file checks the
``pip install .`` layout (console scripts in the environment's bin/).
"""

import ast
import importlib.metadata
import importlib.util
import json
import os
import pathlib
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

import pytest
import synchro_ros
from synchro_ros import console, paths

REPO_ROOT = pathlib.Path(__file__).resolve().parent.parent
ROS_REQUIREMENT_PREFIXES = ('ros-', 'rclpy', 'rosidl', 'ament', 'std-msgs', 'std_msgs')


def _setup_keywords() -> dict:
    """Return the literal keyword arguments and CONSOLE_SCRIPTS of setup.py."""
    tree = ast.parse((REPO_ROOT / 'setup.py').read_text(encoding='utf-8'))
    found = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and getattr(node.targets[0], 'id', '') == \
                'CONSOLE_SCRIPTS':
            found['CONSOLE_SCRIPTS'] = ast.literal_eval(node.value)
        if isinstance(node, ast.Call) and getattr(node.func, 'id', '') == 'setup':
            for keyword in node.keywords:
                try:
                    found[keyword.arg] = ast.literal_eval(keyword.value)
                except ValueError:
                    pass
    return found


def _console_scripts() -> dict:
    """Return {script name: 'module:function'} from setup.py's CONSOLE_SCRIPTS."""
    entries = (line.split('=', 1) for line in _setup_keywords()['CONSOLE_SCRIPTS'])
    return {name.strip(): target.strip() for name, target in entries}


def test_package_xml() -> None:
    """Check package.xml: format 3, name, version, ament_python build type."""
    root = ElementTree.parse(REPO_ROOT / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'synchro_ros'
    assert root.findtext('version') == synchro_ros.__version__
    assert root.findtext('license') == 'Apache-2.0'
    assert root.findtext('export/build_type') == 'ament_python'
    exec_depends = {element.text for element in root.findall('exec_depend')}
    assert {'rclpy', 'std_msgs', 'sensor_msgs', 'diagnostic_msgs'} <= exec_depends


def test_install_requires_has_no_ros_package() -> None:
    """Check that ROS packages stay out of install_requires (they come from ROS)."""
    requires = _setup_keywords()['install_requires']
    assert set(requires) >= {'numpy', 'numba', 'mcap', 'pyyaml'}
    assert 'scipy' not in requires      # synchro_fit's extra 'fit' (and the benchmarks)
    assert _setup_keywords()['extras_require']['fit'] == ['scipy']
    assert not [r for r in requires if r.lower().startswith(ROS_REQUIREMENT_PREFIXES)]


@pytest.mark.parametrize('name', sorted(_console_scripts()))
def test_console_script_target_exists(name: str) -> None:
    """Check that every CONSOLE_SCRIPTS line points at an existing main function."""
    module_name, function = _console_scripts()[name].split(':')
    spec = importlib.util.find_spec(module_name)
    assert spec is not None, f'{name}: module {module_name} does not exist'
    source = pathlib.Path(spec.origin).read_text(encoding='utf-8')
    assert f'def {function}(' in source, f'{name}: {module_name} has no {function}()'


@pytest.mark.parametrize('chosen', [None, 'OMP_NUM_THREADS'])
def test_executables_start_openblas_with_one_thread_unless_told(chosen: str) -> None:
    """Check the executables' packages ask for one BLAS thread before numpy loads."""
    packages = {target.split(':')[0].rsplit('.', 1)[0] for target in
                _console_scripts().values()}
    assert packages == {'synchro_ros.cli', 'synchro_ros.ros'}
    env = {k: v for k, v in os.environ.items() if k not in console.BLAS_THREAD_VARIABLES}
    if chosen:
        env[chosen] = '2'
    code = ('import os, sys, synchro_ros.cli, synchro_ros.ros; '
            "print(os.environ.get('OPENBLAS_NUM_THREADS'), 'numpy' in sys.modules)")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         env=env, cwd=REPO_ROOT, timeout=60, check=True)
    assert out.stdout.split() == [str(None if chosen else 1), 'False']


def _installed_distribution() -> importlib.metadata.Distribution:
    """Return the non-editable pip-installed distribution, or skip the test."""
    # pip's .dist-info (INSTALLER = pip), not the .egg-info colcon's build leaves beside
    # the sources (found first when the tests run from there, as `colcon test` does).
    dists = [d for d in importlib.metadata.distributions(name='synchro_ros')
             if (d.read_text('INSTALLER') or '').strip() == 'pip']
    if not dists:
        pytest.skip('synchro_ros is not pip-installed (run `make install`)')
    dist = dists[0]
    direct_url = dist.read_text('direct_url.json')
    if direct_url and json.loads(direct_url).get('dir_info', {}).get('editable'):
        pytest.skip('synchro_ros is installed editable: no data files to check')
    return dist


def test_pip_install_layout() -> None:
    """Check that `pip install .` put scripts in bin/ and data files in share/."""
    dist = _installed_distribution()
    root = pathlib.Path(sys.prefix).resolve()
    installed = {pathlib.Path(dist.locate_file(f)).resolve() for f in dist.files}
    for name in _console_scripts():
        assert root / 'bin' / name in installed, f'{name} not installed to bin/'
        assert not (root / 'lib' / 'synchro_ros' / name).exists()
    assert root / 'share' / 'synchro_ros' / 'package.xml' in installed
    assert root / 'share/ament_index/resource_index/packages/synchro_ros' in installed
    for preset in sorted((REPO_ROOT / 'config').glob('*.yaml')):
        assert root / 'share' / 'synchro_ros' / 'config' / preset.name in installed
    assert root / 'share/synchro_ros/launch/synchro_twin.launch.py' in installed


def test_share_dir_holds_package_xml() -> None:
    """Check that share_dir() finds a directory with package.xml in it."""
    assert (paths.share_dir() / 'package.xml').is_file()
    assert paths.config_dir() == paths.share_dir() / 'config'


def test_share_dir_falls_back_to_source_tree(monkeypatch: pytest.MonkeyPatch,
                                             tmp_path: pathlib.Path) -> None:
    """Check the fallback without ament index and without an installed share dir."""
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    monkeypatch.setattr(sys, 'prefix', str(tmp_path))
    root = pathlib.Path(paths.__file__).resolve().parent.parent
    assert paths.share_dir() == root
    (tmp_path / 'share' / 'synchro_ros').mkdir(parents=True)
    assert paths.share_dir() == tmp_path / 'share' / 'synchro_ros'


@pytest.mark.parametrize('name', ['passenger_car', 'passenger_car.yaml'])
def test_config_file_names(name: str) -> None:
    """Check that config_file() accepts a preset name with or without suffix."""
    assert paths.config_file(name) == paths.config_dir() / 'passenger_car.yaml'


@pytest.mark.parametrize('name', ['', '.', '..', '../setup.py', 'config/x.yaml', '/etc/x'])
def test_config_file_rejects_paths(name: str) -> None:
    """Check that config_file() refuses anything but a plain file name."""
    with pytest.raises(ValueError, match='plain file name'):
        paths.config_file(name)


MAX_MODULE_LINES = 400   # the style's small modules (issue 12)


def test_every_module_is_small() -> None:
    sizes = {str(path.relative_to(REPO_ROOT)): len(path.read_text(encoding='utf-8').splitlines())
             for path in (REPO_ROOT / 'synchro_ros').rglob('*.py')}
    assert not {name: n for name, n in sizes.items() if n > MAX_MODULE_LINES}
