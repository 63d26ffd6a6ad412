"""
Exact CDR (XCDR1, little endian) for the few standard messages the project writes.

rclpy's ``serialize_message`` can pad its output wrongly; these encoders give the
exact bytes a subscriber receives from a Fast DDS publisher: the CDR stream padded
with zeros to a multiple of 4 bytes, as the RTPS payload is (checked against the bytes
a raw subscription records, and against rosbags' serializer and strict reader).
Offline sessions and the twin's own channels need no rclpy.
"""

from dataclasses import dataclass
import struct
from typing import List, Sequence, Tuple

from synchro_ros.errors import ConfigError, SessionFileError

ENCAPSULATION = b'\x00\x01\x00\x00'


class Writer:
    """Append CDR primitives with alignment relative to the end of the encapsulation."""

    def __init__(self) -> None:
        self.buf = bytearray()

    def _align(self, size: int) -> None:
        self.buf.extend(b'\x00' * (-len(self.buf) % size))

    def uint8(self, value: int) -> None:
        """Append one byte."""
        self.buf.append(value & 0xFF)

    def uint32(self, value: int) -> None:
        """Append an aligned unsigned 32-bit integer."""
        self._align(4)
        self.buf.extend(struct.pack('<I', value))

    def int32(self, value: int) -> None:
        """Append an aligned signed 32-bit integer."""
        self._align(4)
        self.buf.extend(struct.pack('<i', value))

    def string(self, value: str) -> None:
        """Append text: its length counting the terminating NUL, then the bytes."""
        raw = value.encode('utf-8')
        self.uint32(len(raw) + 1)
        self.buf.extend(raw + b'\x00')

    def float64_seq(self, values: Sequence[float]) -> None:
        """Append a float64 sequence."""
        self.uint32(len(values))
        if values:
            self._align(8)
            self.buf.extend(struct.pack(f'<{len(values)}d', *values))

    def bytes(self) -> bytes:
        """Return the message with its encapsulation header, padded to 4 bytes."""
        return ENCAPSULATION + bytes(self.buf) + b'\x00' * (-len(self.buf) % 4)


class Reader:
    """
    Read CDR primitives (either byte order, as the encapsulation header says).

    Truncated or malformed bytes raise ``SessionFileError``.
    """

    def __init__(self, data: bytes) -> None:
        if len(data) < 4 or data[0] != 0 or data[1] > 1:
            raise SessionFileError('not a plain CDR message (bad encapsulation header)')
        self.data, self.pos = memoryview(data)[4:], 0
        self.endian = '<' if data[1] == 1 else '>'

    def _align(self, size: int) -> None:
        self.pos += -self.pos % size

    def _take(self, fmt: str, size: int, count: int = 1) -> tuple:
        self._align(size)
        try:
            values = struct.unpack_from(f'{self.endian}{count}{fmt}', self.data, self.pos)
        except struct.error:
            raise SessionFileError('CDR message ends too early') from None
        self.pos += size * count
        return values

    def uint8(self) -> int:
        """Read one byte."""
        return self._take('B', 1)[0]

    def uint32(self) -> int:
        """Read an aligned unsigned 32-bit integer."""
        return self._take('I', 4)[0]

    def int32(self) -> int:
        """Read an aligned signed 32-bit integer."""
        return self._take('i', 4)[0]

    def float64(self) -> float:
        """Read an aligned float64."""
        return self._take('d', 8)[0]

    def string(self) -> str:
        """Read text: its length counting the terminating NUL, then the bytes."""
        n = self.uint32()
        if self.pos + n > len(self.data):
            raise SessionFileError('CDR text runs past the end of the message')
        self.pos += n
        return bytes(self.data[self.pos - n:self.pos]).rstrip(b'\x00').decode(
            'utf-8', errors='replace')

    def float64_seq(self) -> List[float]:
        """Read a float64 sequence."""
        n = self.uint32()
        return list(self._take('d', 8, n)) if n else []


def _stamp(w: Writer, stamp_ns: int) -> None:
    w.int32(stamp_ns // 1_000_000_000)
    w.uint32(stamp_ns % 1_000_000_000)


def encode_string(text: str) -> bytes:
    """Return std_msgs/msg/String."""
    w = Writer()
    w.string(text)
    return w.bytes()


def decode_string(data: bytes) -> str:
    """Read std_msgs/msg/String."""
    return Reader(data).string()


def encode_float64(value: float) -> bytes:
    """Return std_msgs/msg/Float64."""
    return ENCAPSULATION + struct.pack('<d', value)


def decode_float64(data: bytes) -> float:
    """Read std_msgs/msg/Float64."""
    return Reader(data).float64()


def encode_float64_array(values: Sequence[float]) -> bytes:
    """Return std_msgs/msg/Float64MultiArray with an empty layout."""
    w = Writer()
    w.uint32(0)          # layout.dim: no dimensions
    w.uint32(0)          # layout.data_offset
    w.float64_seq(values)
    return w.bytes()


def decode_float64_array(data: bytes) -> List[float]:
    """Read the data of std_msgs/msg/Float64MultiArray (dimensions skipped)."""
    r = Reader(data)
    for _ in range(r.uint32()):
        r.string()
        r.uint32()
        r.uint32()
    r.uint32()
    return r.float64_seq()


def encode_joint_state(stamp_ns: int, names: Sequence[str], position: Sequence[float],
                       velocity: Sequence[float], effort: Sequence[float],
                       frame_id: str = '') -> bytes:
    """Return sensor_msgs/msg/JointState."""
    w = Writer()
    _stamp(w, stamp_ns)
    w.string(frame_id)
    w.uint32(len(names))
    for name in names:
        w.string(name)
    for values in (position, velocity, effort):
        w.float64_seq(values)
    return w.bytes()


class JointStateEncoder:
    """
    Encode sensor_msgs/msg/JointState for fixed names, frame and sequence lengths.

    The same bytes as :func:`encode_joint_state`, about 6x faster: the layout is worked
    out once, each message only packs the stamp and the values into a template (the
    twin records one message per publish period).

    :param names: the joint names.
    :param frame_id: the header's frame.
    """

    def __init__(self, names: Sequence[str], frame_id: str = '') -> None:
        count = len(names)
        w = Writer()
        _stamp(w, 0)
        w.string(frame_id)
        w.uint32(count)
        for name in names:
            w.string(name)
        offsets = []
        for _ in range(3):
            w.uint32(count)
            if count:
                w._align(8)
            offsets.append(len(ENCAPSULATION) + len(w.buf))
            w.buf.extend(b'\x00' * (8 * count))
        self._template = w.bytes()
        self._count = count
        self._offsets = offsets
        self._values = struct.Struct(f'<{count}d')

    def encode(self, stamp_ns: int, position: Sequence[float], velocity: Sequence[float],
               effort: Sequence[float]) -> bytes:
        """
        Return the message.

        :param stamp_ns: header stamp [ns].
        :param position: one value per name (likewise velocity and effort).
        :raises ConfigError: if a sequence has the wrong length.
        """
        if not len(position) == len(velocity) == len(effort) == self._count:
            raise ConfigError(f'JointState values must have {self._count} entries each')
        buf = bytearray(self._template)
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        struct.pack_into('<iI', buf, len(ENCAPSULATION), sec, nanosec)
        pack_into = self._values.pack_into
        p, v, e = self._offsets
        pack_into(buf, p, *position)
        pack_into(buf, v, *velocity)
        pack_into(buf, e, *effort)
        return bytes(buf)


def decode_joint_state(data: bytes) -> Tuple[int, List[str], List[float], List[float],
                                             List[float]]:
    """Read sensor_msgs/msg/JointState: (stamp_ns, names, position, velocity, effort)."""
    r = Reader(data)
    stamp_ns = r.int32() * 1_000_000_000 + r.uint32()
    r.string()
    names = [r.string() for _ in range(r.uint32())]
    return (stamp_ns, names, r.float64_seq(), r.float64_seq(), r.float64_seq())


def encode_diagnostic_status(level: int, name: str, message: str, hardware_id: str,
                             values: Sequence[Tuple[str, str]]) -> bytes:
    """Return diagnostic_msgs/msg/DiagnosticStatus."""
    w = Writer()
    w.uint8(level)
    w.string(name)
    w.string(message)
    w.string(hardware_id)
    w.uint32(len(values))
    for key, value in values:
        w.string(key)
        w.string(value)
    return w.bytes()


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
    Read diagnostic_msgs/msg/DiagnosticStatus without ROS.

    :param data: the serialized message (with its 4-byte encapsulation header).
    :return: level, name, message, hardware_id and the key-value list.
    :raises SessionFileError: if the bytes are truncated or malformed.
    """
    r = Reader(data)
    level = r.uint8()
    name, message, hardware_id = r.string(), r.string(), r.string()
    values = [(r.string(), r.string()) for _ in range(r.uint32())]
    return DiagnosticStatusData(level, name, message, hardware_id, values)
