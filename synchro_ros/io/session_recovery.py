"""
Salvage a damaged or truncated session file (``synchro_info FILE --recover OUT``).

The file is walked record by record. A record whose framing is sound but whose content
is damaged (a chunk with a bad CRC or an undecodable compression) is skipped by its
length; where the framing itself is damaged, the walk resynchronises on the next
chunk that decodes. Every intact chunk is kept, also after damage, with the schemas
and channels found anywhere in the file (the summary repeats them, so a first chunk
lost does not lose its channels).
"""

from dataclasses import dataclass
import io
import mmap
from pathlib import Path
import struct
from typing import Dict, List, Tuple

from mcap.records import Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk, StreamReader

from synchro_ros.errors import SessionFileError
from synchro_ros.io.session_writer import SessionWriter, WriterConfig

MAGIC = b'\x89MCAP0\r\n'
_OPCODES = frozenset(range(0x01, 0x10))
_CHUNK_OPCODE = 0x06
_FOOTER_OPCODE = 0x02


@dataclass(frozen=True)
class RecoveryReport:
    """
    Result of :func:`recover`.

    :param message_count: messages kept.
    :param last_log_time_ns: the latest log time kept [ns].
    :param dropped_bytes: bytes of the file that were damaged or cut off.
    :param path: the new file.
    :param chunks_kept: intact chunks kept.
    :param damaged_regions: damaged records or runs of bytes skipped.
    """

    message_count: int
    last_log_time_ns: int
    dropped_bytes: int
    path: Path
    chunks_kept: int = 0
    damaged_regions: int = 0


@dataclass
class _Scan:
    records: List[object]
    chunks_kept: int = 0
    damaged_regions: int = 0
    dropped_bytes: int = 0


def _parse(blob: bytes):
    """Return the records of one record's bytes (a chunk broken up), None if damaged."""
    from synchro_ros.io.session_reader import DECODE_ERRORS
    try:
        # One next(): the reader must not look past this record (it would want a footer).
        record = next(StreamReader(io.BytesIO(blob), skip_magic=True, emit_chunks=True,
                                   validate_crcs=True).records)
        if isinstance(record, Chunk):
            return [record] + breakup_chunk(record, validate_crc=True)
        return [record]
    except (StopIteration, *DECODE_ERRORS):
        return None


def _frame(buf, pos: int) -> Tuple[int, int]:
    """Return (opcode, end) of the record at ``pos``; end is -1 if it cannot fit."""
    size = len(buf)
    if pos + 9 > size:
        return -1, -1
    opcode = buf[pos]
    end = pos + 9 + struct.unpack_from('<Q', buf, pos + 1)[0]
    if opcode not in _OPCODES or end > size:
        return opcode, -1
    return opcode, end


def _plausible_next(buf, end: int) -> bool:
    """Return whether a record (or the end of the file) may start at ``end``."""
    return end >= len(buf) - 8 or buf[end] in _OPCODES


def _next_chunk(buf, start: int) -> int:
    """Return the offset of the next plausible chunk record after ``start``, or the end."""
    pos = start
    while True:
        pos = buf.find(bytes([_CHUNK_OPCODE]), pos)
        if pos < 0:
            return len(buf)
        opcode, end = _frame(buf, pos)
        if end > 0 and _plausible_next(buf, end):
            return pos
        pos += 1


def _scan(buf) -> _Scan:
    scan = _Scan([])
    pos, size = len(MAGIC), len(buf)
    while pos < size:
        opcode, end = _frame(buf, pos)
        if end > 0:
            records = _parse(buf[pos:end])
            if records is not None:
                scan.records.extend(records)
                scan.chunks_kept += opcode == _CHUNK_OPCODE
                if any(isinstance(r, Footer) for r in records):
                    return scan
                pos = end
                continue
            if _plausible_next(buf, end):   # framing sound, content damaged: skip it
                scan.damaged_regions += 1
                scan.dropped_bytes += end - pos
                pos = end
                continue
        nxt = _next_chunk(buf, pos + 1)
        scan.damaged_regions += 1
        scan.dropped_bytes += nxt - pos
        pos = nxt
    return scan


def _read(src: Path) -> _Scan:
    try:
        with open(src, 'rb') as stream:
            if stream.read(len(MAGIC)) != MAGIC:
                raise SessionFileError(f'{src} is not an MCAP file (bad magic)')
            stream.seek(0, 2)
            if stream.tell() <= len(MAGIC):
                raise SessionFileError(f'{src} holds nothing after its magic: nothing '
                                       'to recover')
            with mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ) as buf:
                return _scan(buf)
    except OSError as exc:
        raise SessionFileError(f'cannot read {src}: {exc.strerror or exc}') from None


def recover(src: Path, dst: Path) -> RecoveryReport:
    """
    Write a complete session file from the intact parts of a damaged or cut file.

    Keeps schemas, channels (with their metadata), metadata records and the messages
    of every intact chunk. ``dst`` is never overwritten.

    :param src: the damaged or truncated file.
    :param dst: the new file (its directory must exist or be creatable).
    :return: what was kept and lost.
    :raises SessionFileError: if ``src`` is not MCAP, holds no intact message, or
        ``dst`` cannot be written.
    """
    src, dst = Path(src), Path(dst)
    scan = _read(src)
    schemas = {r.id: r for r in reversed(scan.records) if isinstance(r, Schema)}
    channels: Dict[int, Channel] = {}
    for record in scan.records:
        if isinstance(record, Channel):
            channels.setdefault(record.id, record)
    messages = [r for r in scan.records
                if isinstance(r, Message) and r.channel_id in channels]
    if not messages:
        raise SessionFileError(
            f'{src}: nothing recovered: no intact message ({scan.dropped_bytes} damaged '
            f'bytes in {scan.damaged_regions} region(s), {scan.chunks_kept} intact chunk(s))')
    metadata = {r.name: dict(r.metadata) for r in scan.records if isinstance(r, Metadata)}
    config = WriterConfig(directory=dst.parent, compression='zstd', max_loss_s=3600.0,
                          fsync=False)
    with SessionWriter(config, metadata=metadata, name=dst.name, allow_suffix=False) as out:
        for channel in channels.values():
            schema = schemas.get(channel.schema_id)
            out.add_topic(channel.topic, schema.name if schema else '',
                          definition=_text(schema.data) if schema else '',
                          channel_metadata=dict(channel.metadata))
        for record in messages:
            out.add_message(channels[record.channel_id].topic, record.data,
                            record.log_time, record.publish_time, record.sequence)
    return RecoveryReport(
        message_count=len(messages), last_log_time_ns=max(m.log_time for m in messages),
        dropped_bytes=scan.dropped_bytes, path=out.path, chunks_kept=scan.chunks_kept,
        damaged_regions=scan.damaged_regions)


def _text(data: bytes) -> str:
    return data.decode('utf-8', errors='replace')
