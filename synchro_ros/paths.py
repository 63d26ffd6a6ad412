"""
Locate the package's installed data (``share/synchro_ros``) and its presets.

Pure standard library, safe to import from every layer. The lookup order is:

1. the ament index (``ament_index_python``), when it is importable and
   ``AMENT_PREFIX_PATH`` is set: a colcon install or a venv with the ROS wheels;
2. ``sys.prefix/share/synchro_ros``: ``pip install .`` into a virtual environment
   (the PyPI ROS wheels do not set ``AMENT_PREFIX_PATH``);
3. the source tree root: running from a checkout or after ``pip install -e .``,
   which installs no data files.
"""

import os
import pathlib
import sys

from synchro_ros.errors import ConfigError

PACKAGE_NAME = 'synchro_ros'


def _source_root() -> pathlib.Path:
    """Return the root of the source tree this module was loaded from."""
    return pathlib.Path(__file__).resolve().parent.parent


def _from_ament_index() -> pathlib.Path | None:
    """Return the share directory known to the ament index, or None."""
    if not os.environ.get('AMENT_PREFIX_PATH'):
        return None
    try:
        from ament_index_python.packages import get_package_share_directory
        from ament_index_python.packages import PackageNotFoundError
    except ImportError:
        return None
    try:
        path = pathlib.Path(get_package_share_directory(PACKAGE_NAME))
    except (PackageNotFoundError, LookupError, ValueError):
        return None
    return path if path.is_dir() else None


def share_dir() -> pathlib.Path:
    """
    Return the directory holding package.xml and config/ for this package.

    :return: the installed ``share/synchro_ros`` if there is one, else the source
        tree root (which has the same layout: ``package.xml``, ``config/``).
    """
    found = _from_ament_index()
    if found is not None:
        return found
    prefix_share = pathlib.Path(sys.prefix) / 'share' / PACKAGE_NAME
    if prefix_share.is_dir():
        return prefix_share
    return _source_root()


def config_dir() -> pathlib.Path:
    """Return the directory holding the YAML presets (``config/``)."""
    return share_dir() / 'config'


def config_file(name: str) -> pathlib.Path:
    """
    Return the path of preset or config file ``name`` in :func:`config_dir`.

    :param name: a file name such as ``'passenger_car.yaml'``, or a preset name
        without the ``.yaml`` suffix such as ``'passenger_car'``.
    :return: the installed file, else the source tree's if only that exists (a
        checkout run before reinstalling); callers report a missing file themselves.
    :raises ConfigError: if ``name`` is empty or is not a plain file name.
    """
    if not name or pathlib.PurePath(name).name != name or name in ('.', '..'):
        raise ConfigError(f'config file name must be a plain file name, got {name!r}')
    if not pathlib.PurePath(name).suffix:
        name += '.yaml'
    path = config_dir() / name
    source = _source_root() / 'config' / name
    return source if not path.is_file() and source.is_file() else path
