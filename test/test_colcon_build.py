"""
Build the package with colcon in a scratch workspace and check the ROS layout.

``ros2 run synchro_ros <exe>`` looks for executables in ``lib/synchro_ros``; the
presets must be installed to ``share/synchro_ros/config``.
"""

import os
import pathlib
import shutil
import subprocess
import sys

import pytest

REPO_ROOT = pathlib.Path(__file__).resolve().parent.parent
COLCON = pathlib.Path(sys.executable).parent / 'colcon'
# Never copied into the scratch workspace: environments, build products, caches.
SKIP_TOP_LEVEL = {'.venv', 'venv', '.git', 'build', 'install', 'log', '.pytest_cache'}
EXPECTED = (
    'lib/synchro_ros/synchro_sim',
    'share/synchro_ros/package.xml',
    'share/ament_index/resource_index/packages/synchro_ros',
    'share/synchro_ros/config/passenger_car.yaml',
    'share/synchro_ros/config/heavy_truck.yaml',
)


def _ignore(directory: str, names: list) -> set:
    """Return the names shutil.copytree must skip in ``directory``."""
    skipped = {name for name in names if name == '__pycache__' or name.endswith('.egg-info')}
    if pathlib.Path(directory).resolve() == REPO_ROOT:
        skipped |= SKIP_TOP_LEVEL.intersection(names)
    return skipped


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    """Build a copy of the source tree with colcon; return ``install/synchro_ros``."""
    if not COLCON.exists() and shutil.which('colcon') is None:
        pytest.skip('colcon is not installed (pip install colcon-core colcon-ros '
                    'colcon-python-setup-py)')
    colcon = str(COLCON) if COLCON.exists() else shutil.which('colcon')
    workspace = tmp_path_factory.mktemp('colcon_ws')
    shutil.copytree(REPO_ROOT, workspace / 'src' / 'synchro_ros', ignore=_ignore)
    env = dict(os.environ)
    env['AMENT_PREFIX_PATH'] = sys.prefix
    env.pop('COLCON_PREFIX_PATH', None)
    env['PYTHONDONTWRITEBYTECODE'] = '1'
    result = subprocess.run(
        [colcon, '--log-base', 'log', 'build', '--base-paths', 'src',
         '--event-handlers', 'console_direct+'],
        cwd=workspace, env=env, stdin=subprocess.DEVNULL, capture_output=True,
        text=True, timeout=120, check=False)
    assert result.returncode == 0, (
        f'colcon build failed ({result.returncode}):\n{result.stdout}\n{result.stderr}')
    return workspace / 'install' / 'synchro_ros'


@pytest.mark.parametrize('relative', EXPECTED)
def test_colcon_installs(colcon_install: pathlib.Path, relative: str) -> None:
    """Check that colcon installed ``relative`` under install/synchro_ros."""
    path = colcon_install / relative
    parent = path.parent
    listing = sorted(p.name for p in parent.iterdir()) if parent.is_dir() else 'missing'
    assert path.exists(), f'{relative} not installed; {parent.name}/ holds: {listing}'


def test_colcon_executable_is_runnable_script(colcon_install: pathlib.Path) -> None:
    """Check that lib/synchro_ros/synchro_sim is an executable, not in bin/."""
    script = colcon_install / 'lib' / 'synchro_ros' / 'synchro_sim'
    assert os.access(script, os.X_OK)
    assert not (colcon_install / 'bin' / 'synchro_sim').exists()
