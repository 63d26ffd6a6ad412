"""
Write rosbag2-compatible MCAP session files, crash-safe on a time budget.

The python ``mcap`` writer keeps the open chunk in memory. :class:`SessionWriter`
closes the chunk and flushes the file (``Writer.flush()``, then ``os.fsync``) as soon
as its oldest unwritten message is ``max_loss_s / 2`` old, checked on every message
and by :meth:`SessionWriter.poll` (call it from a timer at about ``max_loss_s / 4``).
A killed process therefore leaves a file whose complete chunks hold everything up to
at most ``max_loss_s`` before the kill; :func:`synchro_ros.io.session_recovery.recover`
turns it into a complete file.

Files are named and created by :mod:`synchro_ros.io.session_files` (re-exported
here). Every OS error becomes :class:`~synchro_ros.errors.SessionFileError`; the
writer is then failed and inert.
"""

from dataclasses import dataclass, field
import os
from pathlib import Path
import time
from typing import Callable, Dict, List, Mapping, Optional

from mcap.writer import LIBRARY_IDENTIFIER, Writer

from synchro_ros.errors import SessionFileError
from synchro_ros.io import msg_schema
from synchro_ros.io import rosbag2_metadata as rosbag2
from synchro_ros.io.msg_schema import SCHEMA_ENCODING
from synchro_ros.io.session_files import (COMPRESSIONS, create_session_file,  # noqa: F401
                                          MESSAGE_ENCODING, METADATA_NAME, PROFILE,
                                          session_metadata, software_version,
                                          validate_file_name, WriterConfig)


@dataclass
class TopicInfo:
    """What a channel needs: type, schema text, QoS and hash metadata."""

    topic: str
    type_name: str
    definition: str
    channel_metadata: Dict[str, str] = field(default_factory=dict)


class SessionWriter:
    """Context-managed MCAP session writer (profile ``ros2``, one channel per topic)."""

    def __init__(self, config: WriterConfig,
                 metadata: Optional[Mapping[str, Mapping[str, str]]] = None,
                 name: Optional[str] = None,
                 clock: Callable[[], float] = time.monotonic,
                 allow_suffix: bool = True) -> None:
        """
        Prepare a writer; nothing is created before :meth:`open`.

        :param config: directory, compression, flush and split policy.
        :param metadata: MCAP metadata records (name -> string map) for every file.
        :param name: base file name; default ``<prefix>_<YYYYmmdd-HHMMSS>``.
        :param clock: monotonic clock [s] of the flush policy (injectable for tests).
        :param allow_suffix: add ``_1``, ``_2`` ... when the name exists; else fail.
        """
        self._config = config
        self._metadata = {k: dict(v) for k, v in (metadata or {}).items()}
        self._name = validate_file_name(name) if name is not None else None
        self._clock = clock
        self._allow_suffix = allow_suffix
        self._topics: Dict[str, TopicInfo] = {}
        self._channel_ids: Dict[str, int] = {}
        self._files: List[Path] = []
        self._writer: Optional[Writer] = None
        self._stream = None
        self._state = 'new'
        self._error = ''
        self._unflushed_since: Optional[float] = None
        self._flush_after_s = config.max_loss_s * 0.5
        self._file_start_ns: Optional[int] = None
        self._folder: Optional[Path] = None     # the bag folder, None: plain files
        self._stats: List[rosbag2.FileStats] = []
        self.message_count = 0

    # -- lifecycle ---------------------------------------------------------------
    def __enter__(self) -> 'SessionWriter':
        """Open the first file."""
        self.open()
        return self

    def __exit__(self, *exc_info: object) -> None:
        """Finish the file, also when the block raised."""
        self.finish()

    @property
    def state(self) -> str:
        """Return ``new``, ``open``, ``finished`` or ``failed``."""
        return self._state

    @property
    def error(self) -> str:
        """Return the failure message, empty unless failed."""
        return self._error

    @property
    def path(self) -> Optional[Path]:
        """Return the file being written (or last written)."""
        return self._files[-1] if self._files else None

    @property
    def bag_folder(self) -> Optional[Path]:
        """Return the session's bag folder (with metadata.yaml), None for plain files."""
        return self._folder

    @property
    def files(self) -> List[Path]:
        """Return every file of the session, in order."""
        return list(self._files)

    def open(self) -> Path:
        """
        Create the first file and write its header and metadata.

        :return: the path of the new file.
        :raises SessionFileError: if the directory or file cannot be created.
        """
        if self._state != 'new':
            raise SessionFileError(f'session writer already {self._state}')
        try:
            if self._config.folder:
                self._folder = rosbag2.create_bag_folder(self._config.directory,
                                                         self._base_name())
            self._open_file()
        except SessionFileError as exc:
            self._fail(str(exc))
            raise
        self._state = 'open'
        return self._files[-1]

    def finish(self) -> List[Path]:
        """
        Close the open chunk, write the summary and close the file (idempotent).

        :return: every file of the session.
        :raises SessionFileError: if the final write fails (the file stays recoverable).
        """
        if self._state == 'open':
            try:
                self._close_file()
            finally:
                if self._state == 'open':
                    self._state = 'finished'
        elif self._state == 'new':
            self._state = 'finished'
        return self.files

    # -- content -----------------------------------------------------------------
    def add_topic(self, topic: str, type_name: str, offered_qos_yaml: str = '[]',
                  type_hash: Optional[str] = None, definition: Optional[str] = None,
                  channel_metadata: Optional[Mapping[str, str]] = None) -> None:
        """
        Register a topic (schema once per type, one channel per topic).

        :param topic: absolute topic name.
        :param type_name: ``pkg/msg/Type``.
        :param offered_qos_yaml: ``offered_qos_profiles`` text (see qos_yaml.to_yaml).
        :param type_hash: ``RIHS01_...``; looked up from the installed .json if None.
        :param definition: schema text; built from the installed .msg files if None.
        :param channel_metadata: exact channel metadata; overrides the two above.
        :raises InterfaceNotFoundError: if the type's files are not installed.
        :raises SessionFileError: if writing fails.
        """
        if topic in self._topics:
            return
        if definition is None:
            definition = msg_schema.message_definition(type_name)
        if channel_metadata is None:
            if type_hash is None:
                type_hash = msg_schema.type_hash(type_name)
            channel_metadata = {'offered_qos_profiles': offered_qos_yaml,
                                'topic_type_hash': type_hash}
        info = TopicInfo(topic, type_name, definition, dict(channel_metadata))
        self._topics[topic] = info
        if self._state == 'open':
            with self._guard():
                self._register(info)

    def has_topic(self, topic: str) -> bool:
        """Return whether a topic is registered."""
        return topic in self._topics

    def add_message(self, topic: str, data: bytes, log_time_ns: int,
                    publish_time_ns: Optional[int] = None, sequence: int = 0) -> None:
        """
        Append one message (CDR bytes as received) to the session.

        :param topic: a registered topic.
        :param data: the serialized message, unchanged.
        :param log_time_ns: ROS time of reception [ns].
        :param publish_time_ns: time the publisher sent it [ns]; log time if None.
        :param sequence: publisher sequence number (uint32, wraps).
        :raises SessionFileError: if the writer is not open or writing fails.
        :raises KeyError: if the topic was not registered.
        """
        if self._state != 'open':
            raise SessionFileError(self._error or f'session writer is {self._state}')
        try:   # _Guard's rule, inline: this runs for every message (a kHz stream)
            if self._file_start_ns is None:
                self._file_start_ns = log_time_ns
            elif self._split_due(log_time_ns):
                self._close_file()
                self._open_file()
                self._file_start_ns = log_time_ns
            self._stats[-1].note(topic, log_time_ns)
            self._writer.add_message(
                self._channel_ids[topic], log_time_ns, data,
                log_time_ns if publish_time_ns is None else publish_time_ns,
                sequence & 0xFFFFFFFF)
            self.message_count += 1
            now = self._clock()
            if self._unflushed_since is None:
                self._unflushed_since = now
            elif now - self._unflushed_since >= self._flush_after_s:
                self._flush()
        except (OSError, ValueError) as exc:
            self._raise_failure(exc)
            raise

    def poll(self) -> None:
        """
        Flush if the oldest unwritten message is due; call periodically.

        :raises SessionFileError: if writing fails.
        """
        if self._state == 'open' and self._unflushed_since is not None:
            if self._clock() - self._unflushed_since >= self._flush_after_s:
                with self._guard():
                    self._flush()

    def flush(self) -> None:
        """
        Close the open chunk and put everything on disk now.

        :raises SessionFileError: if writing fails.
        """
        if self._state == 'open':
            with self._guard():
                self._flush()

    # -- internals ---------------------------------------------------------------
    def _guard(self) -> '_Guard':
        return _Guard(self)

    def _raise_failure(self, exc: BaseException) -> None:
        """Fail the writer and raise SessionFileError for an OS or value error; else return."""
        if not isinstance(exc, (OSError, ValueError)) or isinstance(exc, SessionFileError):
            return
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        message = f'recording stopped: cannot write {self.path}: {reason}'
        self._fail(message)
        raise SessionFileError(message) from exc

    def _fail(self, message: str) -> None:
        self._state = 'failed'
        self._error = message
        stream, self._stream, self._writer = self._stream, None, None
        if stream is not None:
            try:
                stream.close()
            except OSError:
                pass  # The file is already broken; the first error is the one to report.

    def _flush(self) -> None:
        self._writer.flush()
        if self._config.fsync:
            os.fsync(self._stream.fileno())
        self._unflushed_since = None

    def _split_due(self, log_time_ns: int) -> bool:
        cfg = self._config
        if cfg.split_duration_s > 0 and (
                log_time_ns - self._file_start_ns >= cfg.split_duration_s * 1e9):
            return True
        return cfg.split_size_bytes > 0 and self._stream.tell() >= cfg.split_size_bytes

    def _register(self, info: TopicInfo) -> None:
        schema_id = self._schema_ids.get(info.type_name)
        if schema_id is None:
            schema_id = self._writer.register_schema(
                info.type_name, SCHEMA_ENCODING, info.definition.encode('utf-8'))
            self._schema_ids[info.type_name] = schema_id
        self._channel_ids[info.topic] = self._writer.register_channel(
            info.topic, MESSAGE_ENCODING, schema_id, info.channel_metadata)

    def _open_file(self) -> None:
        if self._folder is not None:     # rosbag2's names: <bag>_0.mcap, <bag>_1.mcap ...
            path, stream = create_session_file(
                self._folder, f'{self._folder.name}_{len(self._files)}', self._files, False)
        else:
            path, stream = create_session_file(self._config.directory, self._base_name(),
                                               self._files,
                                               self._allow_suffix or bool(self._files))
        self._files.append(path)
        self._stats.append(rosbag2.FileStats(path.name))
        self._stream = stream
        with self._guard():
            self._writer = Writer(stream, chunk_size=self._config.chunk_size_bytes,
                                  compression=COMPRESSIONS[self._config.compression])
            self._writer.start(PROFILE, f'synchro_ros/{software_version()} '
                                        f'{LIBRARY_IDENTIFIER}')
            for name, data in self._metadata.items():
                self._writer.add_metadata(name, data)
            self._schema_ids: Dict[str, int] = {}
            self._channel_ids = {}
            for info in self._topics.values():
                self._register(info)
            self._flush()
        self._file_start_ns = None

    def _close_file(self) -> None:
        topics = {t: (i.type_name, i.channel_metadata) for t, i in self._topics.items()}
        with self._guard():
            self._writer.add_metadata(rosbag2.RECORD_NAME, rosbag2.mcap_record(self._stats,
                                                                               topics))
            self._writer.finish()
            self._stream.flush()
            if self._config.fsync:
                os.fsync(self._stream.fileno())
            self._stream.close()
        self._writer = None
        self._stream = None
        self._unflushed_since = None
        if self._folder is not None:     # after every file: up to date if a later one dies
            rosbag2.write_metadata_yaml(self._folder, self._stats, topics)

    def _base_name(self) -> str:
        if self._name is not None:
            return self._name
        return f'{self._config.prefix}_{time.strftime("%Y%m%d-%H%M%S")}'


class _Guard:
    """Turn OS errors inside a writer operation into a failed writer + SessionFileError."""

    def __init__(self, writer: SessionWriter) -> None:
        self._writer = writer

    def __enter__(self) -> None:
        return None

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc is not None:
            self._writer._raise_failure(exc)
        return False
