"""
What a session file is before anything is written to it: name, place, metadata.

Files are created only inside the configured directory, never overwritten
(``O_CREAT | O_EXCL``, mode ``0o644``), named ``synchro_<YYYYmmdd-HHMMSS>.mcap`` with
``_1``, ``_2`` ... when the name exists (:func:`create_session_file`).
:class:`WriterConfig` says where and how the session writer
(:mod:`synchro_ros.io.session_writer`) writes; :func:`session_metadata` is the
``synchro_ros`` metadata record.
"""

from dataclasses import dataclass
import json
import os
from pathlib import Path
import re
from typing import Dict, List, Mapping, Optional

from mcap.writer import CompressionType

from synchro_ros.errors import ConfigError, SessionFileError

PROFILE = 'ros2'
MESSAGE_ENCODING = 'cdr'
METADATA_NAME = 'synchro_ros'
COMPRESSIONS = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE}
_NAME_RE = re.compile(r'[A-Za-z0-9][A-Za-z0-9_.-]{0,200}')
_OPEN_FLAGS = (os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, 'O_NOFOLLOW', 0)
               | getattr(os, 'O_CLOEXEC', 0))
_FILE_MODE = 0o644


def software_version() -> str:
    """Return the synchro_ros version string, or ``unknown``."""
    try:
        from synchro_ros import __version__
        return str(__version__)
    except ImportError:
        return 'unknown'


def session_metadata(model_parameters: Mapping[str, object],
                     initial_state: Mapping[str, object],
                     mesh_angle_seed: object = None,
                     extra: Optional[Mapping[str, object]] = None) -> Dict[str, str]:
    """
    Return the ``synchro_ros`` metadata record of a session (string values).

    :param model_parameters: flat ``model.<group>.<name>`` -> value (SI units).
    :param initial_state: e.g. ``initial.input_speed_rad_s`` -> value.
    :param mesh_angle_seed: the mesh angle [rad] or the seed that draws it.
    :param extra: more keys; values that are not strings are JSON-encoded.
    :return: the record's key-value map.
    """
    data = {
        'format': 'synchro_ros.session/1',
        'software_version': software_version(),
        'model_parameters': json.dumps(dict(model_parameters), sort_keys=True),
        'initial_state': json.dumps(dict(initial_state), sort_keys=True),
        'mesh_angle_seed': json.dumps(mesh_angle_seed),
    }
    for key, value in (extra or {}).items():
        data[str(key)] = value if isinstance(value, str) else json.dumps(value)
    return data


@dataclass(frozen=True)
class WriterConfig:
    """
    Where and how a session is written.

    :param directory: the only directory files are created in (created if missing).
    :param compression: ``zstd``, ``lz4`` or ``none``.
    :param max_loss_s: most data [s] a crash may lose; chunks close at half of it.
    :param chunk_size_bytes: a chunk also closes when it grows past this size.
    :param split_size_bytes: start a new file past this size; 0 = never.
    :param split_duration_s: start a new file past this log-time span; 0 = never.
    :param fsync: ``os.fsync`` after each flush (survives a machine crash too).
    :param prefix: file name prefix.
    :param bag_folder: write the session as a rosbag2 bag folder (``<directory>/<name>/``
        with ``<name>_0.mcap``, ``<name>_1.mcap`` ... and ``metadata.yaml``); always so
        when the session may split.
    """

    directory: Path
    compression: str = 'zstd'
    max_loss_s: float = 1.0
    chunk_size_bytes: int = 4 * 1024 * 1024
    split_size_bytes: int = 0
    split_duration_s: float = 0.0
    fsync: bool = True
    prefix: str = 'synchro'
    bag_folder: bool = False

    def __post_init__(self) -> None:
        """Validate the fields; raise ConfigError naming the bad one."""
        object.__setattr__(self, 'directory', Path(self.directory))
        if self.compression not in COMPRESSIONS:
            raise ConfigError(f'recording.compression must be one of '
                              f'{", ".join(COMPRESSIONS)}, got {self.compression!r}')
        if not 0.01 <= self.max_loss_s <= 3600.0:
            raise ConfigError(f'recording.max_loss_s must be in [0.01, 3600] s, '
                              f'got {self.max_loss_s!r}')
        if self.chunk_size_bytes < 1024:
            raise ConfigError(f'chunk_size_bytes must be >= 1024, got {self.chunk_size_bytes}')
        if self.split_size_bytes < 0 or self.split_duration_s < 0:
            raise ConfigError('split size and duration must be >= 0, got '
                              f'{self.split_size_bytes} B, {self.split_duration_s} s')
        if not _NAME_RE.fullmatch(self.prefix):
            raise ConfigError(f'file prefix must be a plain name, got {self.prefix!r}')

    @property
    def folder(self) -> bool:
        """Return True when sessions are written as bag folders (asked, or splitting)."""
        return self.bag_folder or self.split_size_bytes > 0 or self.split_duration_s > 0


def validate_file_name(name: str) -> str:
    """
    Return a session base name without ``.mcap``; reject paths and traversal.

    :param name: a plain file name such as ``run1`` or ``run1.mcap``.
    :return: the base name.
    :raises SessionFileError: if it holds a separator, ``..`` or odd characters.
    """
    base = name[:-5] if name.endswith('.mcap') else name
    if not _NAME_RE.fullmatch(base) or '..' in base:
        raise SessionFileError(f'session file name must be a plain name inside the '
                               f'recording directory, got {name!r}')
    return base


def create_session_file(directory: Path, base: str, taken: List[Path],
                        allow_suffix: bool = True) -> tuple:
    """
    Create a new, empty session file inside ``directory`` and open it for writing.

    :param directory: the recording directory (created if missing).
    :param base: validated base name; ``_1``, ``_2`` ... are appended if it exists.
    :param taken: paths already used by this session (never reused).
    :param allow_suffix: if False, an existing file is an error instead.
    :return: (path, binary stream).
    :raises SessionFileError: if the directory or file cannot be created.
    """
    base = validate_file_name(base)
    try:
        directory.mkdir(parents=True, exist_ok=True)
        real_dir = directory.resolve(strict=True)
    except OSError as exc:
        raise SessionFileError(f'cannot create recording directory {directory}: '
                               f'{exc.strerror or exc}') from exc
    if not real_dir.is_dir():
        raise SessionFileError(f'recording directory {directory} is not a directory')
    for index in range(10000):
        candidate = real_dir / (base + (f'_{index}' if index else '') + '.mcap')
        if candidate in taken or candidate.parent != real_dir:
            continue
        try:
            fd = os.open(candidate, _OPEN_FLAGS, _FILE_MODE)
        except FileExistsError:
            if not allow_suffix:
                raise SessionFileError(f'{candidate} exists; session files are never '
                                       'overwritten') from None
            continue
        except OSError as exc:
            raise SessionFileError(f'cannot create session file {candidate}: '
                                   f'{exc.strerror or exc}') from exc
        return candidate, os.fdopen(fd, 'wb', buffering=1 << 16)
    raise SessionFileError(f'no free session file name {base}_N.mcap in {real_dir}')
