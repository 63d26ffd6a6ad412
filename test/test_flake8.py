"""Lint the package with flake8 and the ament configuration (as ament_python does)."""

import configparser
import pathlib

import pytest

ament_flake8 = pytest.importorskip('ament_flake8', reason='ament_flake8 (requirements-dev.txt, '
                                   'or ros-jazzy-ament-flake8) runs the lint')
main_with_errors = pytest.importorskip('ament_flake8.main').main_with_errors
REPO_ROOT = pathlib.Path(__file__).resolve().parent.parent

# Explicit paths, so virtual environments and colcon's build/install/log directories
# in the tree are never linted. Missing entries (benchmarks/ before it has code) are
# skipped.
LINT_PATHS = ('synchro_ros', 'test', 'benchmarks', 'launch', 'setup.py')

# Additions to the ament configuration for checks of flake8-builtins releases newer
# than that configuration, and why:
# - A005: `synchro_ros.io` is a subpackage; with absolute imports it cannot shadow the
#   standard library's `io`, and docs/interfaces.md fixes the name.
# - A003: class attributes (dataclass fields such as `input`, `min`, `max`) are always
#   accessed qualified (`params.input`), so they never shadow a builtin; the model
#   parameter groups are public names (`model.input.*`).
EXTRA_OPTIONS = {'builtins-allowed-modules': 'io'}
EXTRA_IGNORES = ('A003',)


def lint_paths() -> list:
    """Return the existing lint targets, relative to the repository root."""
    return [path for path in LINT_PATHS if (REPO_ROOT / path).exists()]


def ament_config_with_extras(directory: pathlib.Path) -> pathlib.Path:
    """
    Write the ament flake8 configuration plus our additions into ``directory``.

    :param directory: where to write ``flake8.ini``.
    :return: the path of the written file.
    """
    ament_ini = pathlib.Path(ament_flake8.__file__).parent / 'configuration' / 'ament_flake8.ini'
    config = configparser.ConfigParser()
    config.read(ament_ini, encoding='utf-8')
    section = config['flake8']
    section.update(EXTRA_OPTIONS)
    section['extend-ignore'] = ','.join([section.get('extend-ignore', '')] + list(EXTRA_IGNORES))
    path = directory / 'flake8.ini'
    with path.open('w', encoding='utf-8') as stream:
        config.write(stream)
    return path


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(monkeypatch: pytest.MonkeyPatch, tmp_path: pathlib.Path) -> None:
    """Check the code with flake8 (99 columns, single quotes, google import order)."""
    # ament_flake8 scans the working directory for AMENT_IGNORE markers: use the root.
    monkeypatch.chdir(REPO_ROOT)
    config = ament_config_with_extras(tmp_path)
    rc, errors = main_with_errors(argv=['--config', str(config)] + lint_paths())
    assert rc == 0, \
        'Found %d code style errors / warnings:\n' % len(errors) + \
        '\n'.join(errors)
