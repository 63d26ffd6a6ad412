"""
Build script of the synchro_ros ament_python package.

Works both ways the project is installed:

- ``pip install .`` into a virtual environment: console scripts land in the
  environment's ``bin/`` (pip builds a wheel and writes the entry-point scripts
  itself; ``setup.cfg``'s ``install_scripts`` does not apply to wheels).
- ``colcon build``: ``setup.cfg`` sends the scripts to ``lib/synchro_ros`` so that
  ``ros2 run synchro_ros <executable>`` finds them.

ROS 2 packages (rclpy, message packages) are deliberately not in
``install_requires``: in a ROS workspace they come from the distribution, in a
virtual environment from ``requirements.txt``.
"""

from glob import glob
import os

from setuptools import find_packages
from setuptools import setup

PACKAGE_NAME = 'synchro_ros'
HERE = os.path.dirname(os.path.abspath(__file__))

# One line per executable that exists; add yours when your code lands.
CONSOLE_SCRIPTS = [
    'synchro_sim = synchro_ros.cli.sim:main',
    'synchro_record = synchro_ros.ros.record_node:main',
    'synchro_replay = synchro_ros.ros.replay_node:main',
    'synchro_info = synchro_ros.cli.info:main',
    'synchro_twin = synchro_ros.ros.twin_main:main',
    'synchro_shift = synchro_ros.ros.shift_node:main',
    'synchro_plot = synchro_ros.cli.plot:main',
    'synchro_study = synchro_ros.cli.study:main',
    'synchro_fit = synchro_ros.cli.fit:main',
    'synchro_gearbox = synchro_ros.ros.gearbox_main:main',
]


def _read_version() -> str:
    """Return ``__version__`` from synchro_ros/__init__.py without importing it."""
    with open(os.path.join(HERE, PACKAGE_NAME, '__init__.py'), encoding='utf-8') as init:
        for line in init:
            if line.startswith('__version__'):
                return line.split('=', 1)[1].strip().strip('\'"')
    raise RuntimeError('__version__ not found in synchro_ros/__init__.py')


def _data_files() -> list:
    """Return the data_files list: ament index marker, package.xml, presets, launch."""
    # Paths are relative to the source tree: pip and colcon run setup.py from there.
    files = [
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE_NAME]),
        ('share/' + PACKAGE_NAME, ['package.xml']),
        ('share/' + PACKAGE_NAME + '/config', sorted(glob('config/*.yaml'))),
    ]
    files.append(('share/' + PACKAGE_NAME + '/launch', sorted(glob('launch/*.launch.py'))))
    foxglove = sorted(glob('foxglove/*.json'))
    if foxglove:
        files.append(('share/' + PACKAGE_NAME + '/foxglove', foxglove))
    return files


setup(
    name=PACKAGE_NAME,
    version=_read_version(),
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=_data_files(),
    python_requires='>=3.10',
    install_requires=['numpy', 'numba', 'mcap', 'pyyaml'],
    # cluster: --dask for batches; live: the Foxglove live view of synchro_twin.
    extras_require={'plot': ['matplotlib'], 'cluster': ['dask', 'distributed'],
                    'live': ['foxglove-sdk'], 'fit': ['scipy']},
    zip_safe=True,
    maintainer='synchro_ros maintainers',
    maintainer_email='synchro_ros@example.com',
    description='Digital twin of a gearbox synchronizer for ROS 2 Jazzy.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': CONSOLE_SCRIPTS,
    },
)
