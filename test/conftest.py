"""Shared pytest setup: make the tests run the same from make and from plain pytest."""

import importlib.util
import os
import pathlib
import sys

import pytest

REPO_ROOT = pathlib.Path(__file__).resolve().parent.parent

# The ROS wheels from PyPI do not set AMENT_PREFIX_PATH; ament_index_python (message
# type support, our share directory) needs it. `make test` sets it to the venv.
os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)

# Tests use the installed package (`make` installs it); fall back to the source tree
# only when it is not installed at all.
if importlib.util.find_spec('synchro_ros') is None:
    sys.path.insert(0, str(REPO_ROOT))


@pytest.fixture
def ctx():
    """Yield a private, initialised rclpy Context (shut down afterwards)."""
    import rclpy
    context = rclpy.Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)
