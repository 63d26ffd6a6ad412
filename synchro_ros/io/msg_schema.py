"""
Build MCAP schemas of ROS 2 message types exactly as rosbag2 builds them.

rosbag2 (``LocalMessageDefinitionSource``) stores the ``.msg`` text verbatim, then
for each dependency, depth first and each once, a line of 80 ``=``, a line
``MSG: pkg/Type`` spelled as in the field and that type's text. Dependencies of one
text are visited in sorted order (rosbag2 keeps them in a ``std::set``). The type
hash (``RIHS01_...``) comes from the ``.json`` type description next to the ``.msg``.

The interface files are looked up under ``<prefix>/share/<pkg>/msg/`` for every
prefix of ``AMENT_PREFIX_PATH``, then under ``sys.prefix/share`` (the PyPI wheels
install there and do not set ``AMENT_PREFIX_PATH``).
"""

import functools
import json
import os
from pathlib import Path
import re
import sys
from typing import List, Tuple

from synchro_ros.errors import InterfaceNotFoundError

SCHEMA_ENCODING = 'ros2msg'
DELIMITER = '=' * 80 + '\n'

# A field line's type: "pkg/Type", "pkg/msg/Type" or "Type", optionally an array.
_FIELD_TYPE_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_TYPE_NAME_RE = re.compile(r'^([a-zA-Z0-9_]+)/(?:(msg|srv|action)/)?([a-zA-Z0-9_]+)$')
_PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring', 'time', 'duration',
))


def split_type_name(type_name: str) -> Tuple[str, str, str]:
    """
    Split ``pkg/msg/Type`` or ``pkg/Type`` into (package, kind, name).

    :param type_name: a ROS 2 interface name.
    :return: (package, kind, name); kind defaults to ``msg``.
    :raises InterfaceNotFoundError: if the name is not of that form.
    """
    match = _TYPE_NAME_RE.match(type_name)
    if match is None:
        raise InterfaceNotFoundError(f'not a ROS 2 interface type name: {type_name!r}')
    return match.group(1), match.group(2) or 'msg', match.group(3)


def share_directories() -> List[Path]:
    """Return the ``share`` directories searched for interface files, in order."""
    dirs = []
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / 'share')
    dirs.append(Path(sys.prefix) / 'share')
    unique = []
    for directory in dirs:
        if directory not in unique:
            unique.append(directory)
    return unique


def find_interface_file(type_name: str, extension: str) -> Path:
    """
    Return the installed interface file of a type.

    :param type_name: ``pkg/msg/Type`` or ``pkg/Type``.
    :param extension: ``msg`` or ``json``.
    :return: the first existing ``share/<pkg>/<kind>/<Type>.<extension>``.
    :raises InterfaceNotFoundError: if no prefix holds it.
    """
    package, kind, name = split_type_name(type_name)
    relative = Path(package) / kind / f'{name}.{extension}'
    searched = share_directories()
    for share in searched:
        candidate = share / relative
        if candidate.is_file():
            return candidate
    raise InterfaceNotFoundError(
        f'{relative} not found in {", ".join(str(s) for s in searched)}')


@functools.lru_cache(maxsize=256)
def _msg_text(type_name: str) -> str:
    """Return the verbatim ``.msg`` text of a type."""
    return find_interface_file(type_name, 'msg').read_text(encoding='utf-8')


def msg_dependencies(text: str, package: str) -> List[str]:
    """
    Return the non-primitive field types of a ``.msg`` text, sorted, as spelled.

    A type without a package gets ``package`` (the package of the text).

    :param text: the ``.msg`` text.
    :param package: the package the text belongs to.
    :return: sorted unique names such as ``builtin_interfaces/Time``.
    """
    deps = set()
    for match in _FIELD_TYPE_RE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVES:
            continue
        deps.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(deps)


@functools.lru_cache(maxsize=256)
def message_definition(type_name: str) -> str:
    """
    Return the full ``ros2msg`` schema text of a message type, as rosbag2 writes it.

    :param type_name: ``pkg/msg/Type``.
    :return: the text (UTF-8 when stored in MCAP).
    :raises InterfaceNotFoundError: if the type or one of its dependencies is missing.
    """
    seen = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise InterfaceNotFoundError(f'dependency chain of {type_name} is too deep')
        package, _, _ = split_type_name(name)
        text = _msg_text(name)
        result = text
        for dep in msg_dependencies(text, package):
            if dep not in seen:
                seen.add(dep)
                result += '\n' + DELIMITER + f'MSG: {dep}\n' + append(dep, depth - 1)
        return result

    return append(type_name, 50)


@functools.lru_cache(maxsize=256)
def type_hash(type_name: str) -> str:
    """
    Return the RIHS01 type hash of a type from its installed ``.json`` description.

    :param type_name: ``pkg/msg/Type``.
    :return: ``RIHS01_<64 hex digits>``.
    :raises InterfaceNotFoundError: if the file is missing or holds no hash for the type.
    """
    package, kind, name = split_type_name(type_name)
    full_name = f'{package}/{kind}/{name}'
    path = find_interface_file(type_name, 'json')
    try:
        hashes = json.loads(path.read_text(encoding='utf-8'))['type_hashes']
    except (OSError, ValueError, KeyError) as exc:
        raise InterfaceNotFoundError(f'cannot read type hashes from {path}: {exc}') from exc
    for entry in hashes:
        if entry.get('type_name') == full_name:
            return str(entry['hash_string'])
    raise InterfaceNotFoundError(f'{path} holds no hash for {full_name}')


def normalize_type_name(type_name: str) -> str:
    """
    Return ``pkg/msg/Type`` for ``pkg/Type`` or ``pkg/msg/Type``.

    :param type_name: an interface name.
    :return: the three-part name.
    """
    package, kind, name = split_type_name(type_name)
    return f'{package}/{kind}/{name}'
