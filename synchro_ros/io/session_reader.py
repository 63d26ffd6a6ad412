"""
Read MCAP session files (ours and rosbag2's): summary, messages, integrity.

Every way a file can be damaged - a bad magic, a truncated record, a flipped bit in a
compressed chunk (its CRC), a summary whose text is not UTF-8 - is raised as one
:class:`~synchro_ros.errors.SessionFileError` naming the file, never as the decoding
library's own exception. :func:`verify` reads every record and chunk once (CRC and
decompression); :func:`recover` (in :mod:`synchro_ros.io.session_recovery`) salvages
the intact chunks of a damaged or truncated file.
"""

from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
import struct
from typing import Dict, Iterable, Iterator, List, Optional

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import breakup_chunk, StreamReader
from synchro_ros.errors import SessionFileError
from synchro_ros.io.cdr import decode_diagnostic_status, DiagnosticStatusData  # noqa: F401
from synchro_ros.io.session_recovery import recover, RecoveryReport  # noqa: F401
import zstandard

# Everything the mcap, zstandard and lz4 decoders raise on damaged input (UnicodeError
# and JSONDecodeError are ValueErrors, lz4's errors RuntimeErrors).
DECODE_ERRORS = (McapError, struct.error, ValueError, OSError, KeyError, IndexError,
                 TypeError, AttributeError, EOFError, RuntimeError, OverflowError,
                 MemoryError, RecursionError, zstandard.ZstdError)
MAGIC = b'\x89MCAP0\r\n'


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


def short_reason(exc: BaseException, limit: int = 160) -> str:
    """Return ``Type: message`` of an exception on one line, at most ``limit`` chars."""
    text = ' '.join(str(exc).split())
    if not text or text == type(exc).__name__:
        text = type(exc).__name__
    elif not isinstance(exc, SessionFileError):
        text = f'{type(exc).__name__}: {text}'
    return text if len(text) <= limit else text[:limit - 3] + '...'


@contextmanager
def damaged(path: Path, what: str) -> Iterator[None]:
    """Turn any decoding error inside the block into SessionFileError (one line)."""
    try:
        yield
    except SessionFileError:
        raise
    except DECODE_ERRORS as exc:
        raise SessionFileError(f'{path}: {what}: damaged file ({short_reason(exc)})') from None


def _open(path: Path):
    try:
        return open(path, 'rb')
    except OSError as exc:
        raise SessionFileError(f'cannot open {path}: {exc.strerror or exc}') from None


def _reader(stream, path: Path):
    with damaged(path, 'not an MCAP file'):
        if stream.read(8) != MAGIC:
            raise SessionFileError(f'{path} is not an MCAP file (bad magic)')
        size = stream.seek(0, 2)
        if size < 2 * len(MAGIC) + 9:
            raise SessionFileError(f'{path} is cut short: {size} bytes, no complete record '
                                   'after the magic')
        stream.seek(0)
        return make_reader(stream, validate_crcs=True)


def read_summary(path: Path) -> SessionSummary:
    """
    Summarise a session file: topics, types, counts, times, compression, metadata.

    :param path: an MCAP file.
    :return: the summary.
    :raises SessionFileError: if the file cannot be read or is damaged.
    """
    path = Path(path)
    with _open(path) as stream:
        reader = _reader(stream, path)
        try:
            header = reader.get_header()
            summary = reader.get_summary()
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            if summary is None or summary.statistics is None:
                return _scan_summary(path, header, metadata)
            return _indexed_summary(path, header, summary, metadata)
        except DECODE_ERRORS as exc:
            raise SessionFileError(
                f'{path} is incomplete or damaged ({short_reason(exc)}); if its recorder '
                f'was killed, salvage it with: synchro_info --recover {path} OUT.mcap'
            ) from None


def _indexed_summary(path: Path, header, summary, metadata) -> SessionSummary:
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


def _records(stream) -> Iterator[object]:
    """Yield every record of a file, chunks broken up (CRCs checked)."""
    for record in StreamReader(stream, emit_chunks=True, validate_crcs=True).records:
        if isinstance(record, Chunk):
            yield record
            yield from breakup_chunk(record, validate_crc=True)
        else:
            yield record


def _scan_summary(path: Path, header, metadata: Dict[str, Dict[str, str]]) -> SessionSummary:
    """Summarise by reading every record (a file written without statistics)."""
    counts: Dict[int, int] = {}
    channels: Dict[int, Channel] = {}
    schemas: Dict[int, Schema] = {}
    compressions = set()
    chunks = 0
    start, end = None, 0
    with _open(path) as stream:
        for rec in _records(stream):
            if isinstance(rec, Chunk):
                chunks += 1
                compressions.add(rec.compression or 'none')
            elif isinstance(rec, Schema):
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


def verify(path: Path) -> int:
    """
    Read every record and chunk of a file once: CRCs, decompression, framing.

    :param path: an MCAP file.
    :return: the number of messages read.
    :raises SessionFileError: naming the first damage (``synchro_info --recover``
        salvages the intact chunks).
    """
    path = Path(path)
    count = 0
    with _open(path) as stream:
        _reader(stream, path)
        stream.seek(0)
        try:
            for rec in _records(stream):
                count += isinstance(rec, Message)
        except DECODE_ERRORS as exc:
            raise SessionFileError(
                f'{path} is damaged near byte {stream.tell()} ({short_reason(exc)}); '
                f'salvage the intact chunks with: synchro_info --recover {path} OUT.mcap'
            ) from None
    return count


def iter_messages(path: Path, topics: Optional[Iterable[str]] = None,
                  start_ns: Optional[int] = None) -> Iterator[RecordedMessage]:
    """
    Yield the messages of a session in log-time order.

    :param path: an MCAP file.
    :param topics: only these topics; all if None.
    :param start_ns: skip messages logged before this log time [ns].
    :return: an iterator of :class:`RecordedMessage`.
    :raises SessionFileError: if the file cannot be read or is damaged.
    """
    path = Path(path)
    with _open(path) as stream:
        reader = _reader(stream, path)
        with damaged(path, 'cannot read its messages'):
            for schema, channel, message in reader.iter_messages(
                    topics=list(topics) if topics is not None else None,
                    starting_at=start_ns, log_time_order=True):
                yield RecordedMessage(
                    topic=channel.topic, type_name=schema.name if schema else '',
                    data=message.data, log_time_ns=message.log_time,
                    publish_time_ns=message.publish_time,
                    channel_metadata=dict(channel.metadata))
