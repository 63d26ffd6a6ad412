"""
Read MCAP session files (ours and rosbag2's): summary, messages, recovery.

:func:`recover` salvages every complete chunk (and loose record) of a file whose
writer was killed - no summary, no footer - and writes a complete file from them.
"""

from dataclasses import dataclass, field
from pathlib import Path
import struct
from typing import Dict, Iterable, Iterator, List, Optional, Tuple

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk, StreamReader

from synchro_ros.errors import SessionFileError
from synchro_ros.io import cdr
from synchro_ros.io.session_writer import SessionWriter, WriterConfig


@dataclass(frozen=True)
class TopicSummary:
    """One recorded topic."""

    topic: str
    type_name: str
    message_count: int
    offered_qos_profiles: str = ''
    type_hash: str = ''


@dataclass(frozen=True)
class SessionSummary:
    """What a session file holds; times are log times [ns]."""

    path: Path
    profile: str
    library: str
    topics: List[TopicSummary]
    message_count: int
    start_ns: int
    end_ns: int
    compression: str
    chunk_count: int
    metadata: Dict[str, Dict[str, str]] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        """Return the span between the first and last log time [s]."""
        return max(0, self.end_ns - self.start_ns) / 1e9


@dataclass(frozen=True)
class RecordedMessage:
    """One message as stored: CDR bytes and its times [ns]."""

    topic: str
    type_name: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int
    channel_metadata: Dict[str, str]


@dataclass(frozen=True)
class RecoveryReport:
    """Result of :func:`recover`."""

    message_count: int
    last_log_time_ns: int
    dropped_bytes: int
    path: Path


def _open(path: Path):
    try:
        return open(path, 'rb')
    except OSError as exc:
        raise SessionFileError(f'cannot open {path}: {exc.strerror or exc}') from exc


def _reader(stream, path: Path):
    try:
        return make_reader(stream)
    except (McapError, struct.error, ValueError, OSError) as exc:
        raise SessionFileError(f'{path} is not an MCAP file ({exc})') from exc


def read_summary(path: Path) -> SessionSummary:
    """
    Summarise a session file: topics, types, counts, times, compression, metadata.

    :param path: an MCAP file.
    :return: the summary.
    :raises SessionFileError: if the file cannot be read or has no footer.
    """
    path = Path(path)
    with _open(path) as stream:
        reader = _reader(stream, path)
        try:
            header = reader.get_header()
            summary = reader.get_summary()
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        except (McapError, struct.error, ValueError) as exc:
            raise SessionFileError(
                f'{path} is incomplete or damaged ({exc}); if its recorder was killed, '
                f'salvage it with: synchro_info --recover {path} OUT.mcap') from exc
        if summary is None or summary.statistics is None:
            return _scan_summary(path, header, metadata)
        stats = summary.statistics
        topics = [_topic_summary(ch, summary.schemas.get(ch.schema_id),
                                 stats.channel_message_counts.get(ch.id, 0))
                  for ch in summary.channels.values()]
        compressions = sorted({ci.compression or 'none' for ci in summary.chunk_indexes})
        return SessionSummary(
            path=path, profile=header.profile, library=header.library,
            topics=sorted(topics, key=lambda t: t.topic), message_count=stats.message_count,
            start_ns=stats.message_start_time, end_ns=stats.message_end_time,
            compression=','.join(compressions) or 'none', chunk_count=stats.chunk_count,
            metadata=metadata)


def _topic_summary(channel: Channel, schema: Optional[Schema], count: int) -> TopicSummary:
    return TopicSummary(
        topic=channel.topic, type_name=schema.name if schema else '', message_count=count,
        offered_qos_profiles=channel.metadata.get('offered_qos_profiles', ''),
        type_hash=channel.metadata.get('topic_type_hash', ''))


def _scan_summary(path: Path, header, metadata: Dict[str, Dict[str, str]]) -> SessionSummary:
    """Summarise by reading every record (a file written without statistics)."""
    counts: Dict[int, int] = {}
    channels: Dict[int, Channel] = {}
    schemas: Dict[int, Schema] = {}
    compressions = set()
    chunks = 0
    start, end = None, 0
    with _open(path) as stream:
        for record in StreamReader(stream, emit_chunks=True).records:
            records = [record]
            if isinstance(record, Chunk):
                chunks += 1
                compressions.add(record.compression or 'none')
                records = breakup_chunk(record)
            for rec in records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    counts[rec.channel_id] = counts.get(rec.channel_id, 0) + 1
                    start = rec.log_time if start is None else min(start, rec.log_time)
                    end = max(end, rec.log_time)
    topics = [_topic_summary(ch, schemas.get(ch.schema_id), counts.get(ch.id, 0))
              for ch in channels.values()]
    return SessionSummary(
        path=path, profile=header.profile, library=header.library,
        topics=sorted(topics, key=lambda t: t.topic), message_count=sum(counts.values()),
        start_ns=start or 0, end_ns=end, compression=','.join(sorted(compressions)) or 'none',
        chunk_count=chunks, metadata=metadata)


def iter_messages(path: Path, topics: Optional[Iterable[str]] = None,
                  start_ns: Optional[int] = None) -> Iterator[RecordedMessage]:
    """
    Yield the messages of a session in log-time order.

    :param path: an MCAP file.
    :param topics: only these topics; all if None.
    :param start_ns: skip messages logged before this log time [ns].
    :return: an iterator of :class:`RecordedMessage`.
    :raises SessionFileError: if the file cannot be read.
    """
    path = Path(path)
    with _open(path) as stream:
        reader = _reader(stream, path)
        try:
            for schema, channel, message in reader.iter_messages(
                    topics=list(topics) if topics is not None else None,
                    starting_at=start_ns, log_time_order=True):
                yield RecordedMessage(
                    topic=channel.topic, type_name=schema.name if schema else '',
                    data=message.data, log_time_ns=message.log_time,
                    publish_time_ns=message.publish_time,
                    channel_metadata=dict(channel.metadata))
        except (McapError, struct.error) as exc:
            raise SessionFileError(f'cannot read messages of {path}: {exc}') from exc


def _salvage(path: Path) -> Tuple[list, int]:
    """Return the readable records of a possibly truncated file and its good length."""
    records: list = []
    good_end = 0
    with _open(path) as stream:
        try:
            for record in StreamReader(stream, emit_chunks=True, validate_crcs=True).records:
                if isinstance(record, Chunk):
                    records.extend(breakup_chunk(record, validate_crc=True))
                else:
                    records.append(record)
                good_end = stream.tell()
        except Exception:  # noqa: B902 - any damage ends the readable prefix, by design
            pass
        stream.seek(0, 2)
        size = stream.tell()
    return records, max(0, size - good_end)


def recover(src: Path, dst: Path) -> RecoveryReport:
    """
    Write a complete session file from what a killed recorder left behind.

    Everything up to the last complete chunk is kept: schemas, channels (with their
    metadata), metadata records and messages. ``dst`` is never overwritten.

    :param src: the damaged or truncated file.
    :param dst: the new file (its directory must exist or be creatable).
    :return: counts of what was salvaged.
    :raises SessionFileError: if ``src`` is not MCAP or ``dst`` cannot be written.
    """
    src, dst = Path(src), Path(dst)
    with _open(src) as stream:
        if stream.read(8) != b'\x89MCAP0\r\n':
            raise SessionFileError(f'{src} is not an MCAP file (bad magic)')
    records, dropped = _salvage(src)
    schemas = {r.id: r for r in records if isinstance(r, Schema)}
    channels: Dict[int, Channel] = {}
    metadata = {r.name: dict(r.metadata) for r in records if isinstance(r, Metadata)}
    config = WriterConfig(directory=dst.parent, compression='zstd', max_loss_s=3600.0,
                          fsync=False)
    count, last = 0, 0
    with SessionWriter(config, metadata=metadata, name=dst.name, allow_suffix=False) as out:
        for record in records:
            if isinstance(record, Channel):
                channels[record.id] = record
                schema = schemas.get(record.schema_id)
                out.add_topic(record.topic, schema.name if schema else '',
                              definition=schema.data.decode('utf-8') if schema else '',
                              channel_metadata=dict(record.metadata))
            elif isinstance(record, Message) and record.channel_id in channels:
                out.add_message(channels[record.channel_id].topic, record.data,
                                record.log_time, record.publish_time, record.sequence)
                count += 1
                last = max(last, record.log_time)
    return RecoveryReport(message_count=count, last_log_time_ns=last, dropped_bytes=dropped,
                          path=out.path)


@dataclass(frozen=True)
class DiagnosticStatusData:
    """A decoded diagnostic_msgs/msg/DiagnosticStatus."""

    level: int
    name: str
    message: str
    hardware_id: str
    values: List[Tuple[str, str]]


def decode_diagnostic_status(data: bytes) -> DiagnosticStatusData:
    """
    Decode CDR bytes of diagnostic_msgs/msg/DiagnosticStatus without ROS.

    :param data: the serialized message (with its 4-byte encapsulation header).
    :return: level, name, message, hardware_id and the key-value list.
    :raises SessionFileError: if the bytes are too short.
    """
    level, name, message, hardware_id, values = cdr.decode_diagnostic_status(data)
    return DiagnosticStatusData(level, name, message, hardware_id, values)
