"""
rosbag2's own metadata for session files: the ``rosbag2`` MCAP record and metadata.yaml.

rosbag2's MCAP storage plugin writes a metadata record named ``rosbag2`` into each
file, with ``serialized_metadata`` (the bag's ``BagMetadata`` as YAML, version 9 in
Jazzy) and, in older releases, ``ROS_DISTRO``; a bag folder holds the files and a
``metadata.yaml`` with the same document under ``rosbag2_bagfile_information``
(what ``ros2 bag info``, ``ros2 bag play`` and rosbags' Reader open). Both are built
here from what the writer counted; the QoS and type hash come from each channel's
metadata.
"""

from dataclasses import dataclass, field
import os
from pathlib import Path
from typing import Any, Dict, List, Mapping, Sequence

from synchro_ros.errors import SessionFileError
import yaml

RECORD_NAME = 'rosbag2'
VERSION = 9                  # rosbag2 Jazzy's metadata version
ROS_DISTRO = 'jazzy'         # the distribution whose message definitions the files carry
STORAGE_IDENTIFIER = 'mcap'
METADATA_FILE = 'metadata.yaml'


@dataclass
class FileStats:
    """What one session file holds: its name, log-time span and messages per topic."""

    name: str
    start_ns: int = 0
    end_ns: int = 0
    counts: Dict[str, int] = field(default_factory=dict)

    def note(self, topic: str, log_time_ns: int) -> None:
        """Count one message."""
        if not self.counts:
            self.start_ns = self.end_ns = log_time_ns
        elif log_time_ns < self.start_ns:
            self.start_ns = log_time_ns
        elif log_time_ns > self.end_ns:
            self.end_ns = log_time_ns
        self.counts[topic] = self.counts.get(topic, 0) + 1

    @property
    def message_count(self) -> int:
        """Return the messages in the file."""
        return sum(self.counts.values())


def _topic(topic: str, type_name: str, channel_metadata: Mapping[str, str]) -> Dict[str, Any]:
    try:
        qos = yaml.safe_load(channel_metadata.get('offered_qos_profiles', '') or '[]') or []
    except yaml.YAMLError:
        qos = []
    return {'name': topic, 'type': type_name, 'serialization_format': 'cdr',
            'offered_qos_profiles': qos,
            'type_description_hash': channel_metadata.get('topic_type_hash', '')}


def bag_metadata(files: Sequence[FileStats], topics: Mapping[str, tuple]) -> Dict[str, Any]:
    """
    Return rosbag2's ``BagMetadata`` (version 9) of session files.

    :param files: the files, in order.
    :param topics: topic -> (type name, channel metadata), every registered topic.
    :return: the document (the value of ``rosbag2_bagfile_information``).
    """
    counted = [f for f in files if f.counts]
    start = min((f.start_ns for f in counted), default=0)
    end = max((f.end_ns for f in counted), default=0)
    totals = {t: sum(f.counts.get(t, 0) for f in files) for t in topics}
    return {
        'version': VERSION,
        'storage_identifier': STORAGE_IDENTIFIER,
        'relative_file_paths': [f.name for f in files],
        'duration': {'nanoseconds': end - start},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(totals.values()),
        'topics_with_message_count': [
            {'topic_metadata': _topic(t, *topics[t]), 'message_count': totals[t]}
            for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'files': [{'path': f.name,
                   'starting_time': {'nanoseconds_since_epoch': f.start_ns},
                   'duration': {'nanoseconds': f.end_ns - f.start_ns},
                   'message_count': f.message_count} for f in files],
        'custom_data': {},
        'ros_distro': ROS_DISTRO,
    }


def mcap_record(files: Sequence[FileStats], topics: Mapping[str, tuple]) -> Dict[str, str]:
    """Return the ``rosbag2`` MCAP metadata record of the last file of ``files``."""
    doc = bag_metadata(files[-1:], topics)
    return {'ROS_DISTRO': ROS_DISTRO,
            'serialized_metadata': yaml.safe_dump(doc, sort_keys=False)}


def write_metadata_yaml(folder: Path, files: List[FileStats],
                        topics: Mapping[str, tuple]) -> Path:
    """
    Write ``metadata.yaml`` of a bag folder (atomically: a temporary file renamed).

    :raises SessionFileError: if it cannot be written.
    """
    path = folder / METADATA_FILE
    text = yaml.safe_dump({'rosbag2_bagfile_information': bag_metadata(files, topics)},
                          sort_keys=False)
    tmp = folder / (METADATA_FILE + '.tmp')
    try:
        tmp.write_text(text, encoding='utf-8')
        os.replace(tmp, path)
    except OSError as exc:
        raise SessionFileError(f'cannot write {path}: {exc.strerror or exc}') from exc
    return path


def create_bag_folder(directory: Path, base: str) -> Path:
    """
    Create a new bag folder ``<directory>/<base>`` (``_1``, ``_2`` ... if it exists).

    :param directory: the recording directory (created if missing).
    :param base: a validated base name.
    :raises SessionFileError: if it cannot be created.
    """
    try:
        directory.mkdir(parents=True, exist_ok=True)
        real_dir = directory.resolve(strict=True)
        for index in range(10000):
            folder = real_dir / (base + (f'_{index}' if index else ''))
            try:
                folder.mkdir(mode=0o755)
            except FileExistsError:
                continue
            return folder
    except OSError as exc:
        raise SessionFileError(f'cannot create bag folder in {directory}: '
                               f'{exc.strerror or exc}') from exc
    raise SessionFileError(f'no free bag folder name {base}_N in {directory}')
