"""
Session files without a ROS graph: schemas, QoS text, round trips, faults, recovery.

rosbags (strict ``AnyReader``, its own type store and ``hash_rihs01``) and the
``mcap_ros2`` decoder are the independent readers; messages are serialized with
rosbags, never with rclpy (whose serializer pads some messages).
"""

import errno
import json
import os
from pathlib import Path
import re
import subprocess
import sys

from mcap.reader import make_reader
import pytest
from synchro_ros.cli import info as info_cli
from synchro_ros.errors import SessionFileError
from synchro_ros.io import msg_schema, session_reader, session_writer
from synchro_ros.io.qos_yaml import from_yaml, QosProfile, to_yaml
from synchro_ros.io.session_writer import SessionWriter, WriterConfig

REPO_ROOT = Path(__file__).resolve().parents[1]
FIXTURES = Path(__file__).resolve().parent / 'fixtures' / 'rosbag2'
ROSBAGS = ('rosbags (requirements-dev.txt) is the independent reader these tests '
           'compare with')
AnyReader = pytest.importorskip('rosbags.highlevel', reason=ROSBAGS).AnyReader
typesys = pytest.importorskip('rosbags.typesys', reason=ROSBAGS)
DecoderFactory = pytest.importorskip(
    'mcap_ros2.decoder', reason='mcap-ros2-support (requirements-dev.txt) is the second '
    'independent decoder').DecoderFactory
STORE = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
TYPES = ['std_msgs/msg/String', 'sensor_msgs/msg/JointState',
         'diagnostic_msgs/msg/DiagnosticStatus', 'diagnostic_msgs/msg/DiagnosticArray',
         'rosgraph_msgs/msg/Clock', 'std_msgs/msg/Float64']


@pytest.fixture(autouse=True)
def _ament_prefix(monkeypatch):
    monkeypatch.setenv('AMENT_PREFIX_PATH', os.environ.get('AMENT_PREFIX_PATH', sys.prefix))


def _fixture(name: str) -> Path:
    path = FIXTURES / name
    return path


def _sample(type_name: str, i: int) -> object:
    """Return a rosbags message of each tested type, varied by i."""
    t = STORE.types
    stamp = t['builtin_interfaces/msg/Time'](sec=i, nanosec=1000 * i)
    header = t['std_msgs/msg/Header'](stamp=stamp, frame_id='sync')
    kv = t['diagnostic_msgs/msg/KeyValue']
    status = t['diagnostic_msgs/msg/DiagnosticStatus'](
        level=b'\x01'[0] if i % 2 else 0, name='shift', message=f'engaged {i}',
        hardware_id='twin', values=[kv(key='shift_time_s', value=f'{0.1 * i:.3f}'),
                                    kv(key='clash', value='false')])
    import numpy as np
    return {
        'std_msgs/msg/String': lambda: t['std_msgs/msg/String'](data=f'phase {i}'),
        'sensor_msgs/msg/JointState': lambda: t['sensor_msgs/msg/JointState'](
            header=header, name=['clutch_gear', 'sleeve'],
            position=np.array([0.1 * i, 0.002]), velocity=np.array([1.0, 0.0]),
            effort=np.array([], dtype=np.float64)),
        'diagnostic_msgs/msg/DiagnosticStatus': lambda: status,
        'diagnostic_msgs/msg/DiagnosticArray': lambda: t['diagnostic_msgs/msg/DiagnosticArray'](
            header=header, status=[status, status]),
        'rosgraph_msgs/msg/Clock': lambda: t['rosgraph_msgs/msg/Clock'](clock=stamp),
        'std_msgs/msg/Float64': lambda: t['std_msgs/msg/Float64'](data=0.5 * i),
    }[type_name]()


def _cdr(type_name: str, i: int) -> bytes:
    return bytes(STORE.serialize_cdr(_sample(type_name, i), type_name))


def _write_session(directory: Path, compression: str = 'zstd', count: int = 20,
                   **config) -> Path:
    cfg = WriterConfig(directory=directory, compression=compression, **config)
    meta = {'synchro_ros': session_writer.session_metadata(
        {'model.cone.count': 1}, {'initial.input_speed_rad_s': 100.0}, 0.25)}
    with SessionWriter(cfg, metadata=meta) as writer:
        for type_name in TYPES:
            topic = '/twin/' + type_name.rsplit('/', 1)[1].lower()
            writer.add_topic(topic, type_name, to_yaml([QosProfile(depth=10)]))
        for i in range(count):
            for type_name in TYPES:
                topic = '/twin/' + type_name.rsplit('/', 1)[1].lower()
                writer.add_message(topic, _cdr(type_name, i), 1_000_000_000 + i * 1_000_000)
    return writer.path


# -- schemas and hashes -----------------------------------------------------------
@pytest.mark.parametrize('type_name', TYPES)
def test_schema_parses_to_rosbags_types_with_installed_hash(type_name):
    """Our schema text gives rosbags the types whose RIHS01 is the installed hash."""
    store = typesys.get_typestore(typesys.Stores.EMPTY)
    store.register(typesys.get_types_from_msg(msg_schema.message_definition(type_name), type_name))
    assert store.hash_rihs01(type_name) == msg_schema.type_hash(type_name)
    assert STORE.hash_rihs01(type_name) == msg_schema.type_hash(type_name)


def test_schema_text_equals_rosbag2_written(monkeypatch):
    """The schema text is byte-identical to what rosbag2 wrote for the same .msg files."""
    path = _fixture('only_topics.mcap')
    with open(path, 'rb') as stream:
        schemas = {s.name: s.data.decode() for s in make_reader(stream).get_summary()
                   .schemas.values()}
    # The fixture was recorded with an older builtin_interfaces/Time.msg comment: use
    # its text for that one file, and the installed files for everything else.
    log = schemas['rcl_interfaces/msg/Log']
    old_time = log.split('MSG: builtin_interfaces/Time\n', 1)[1]
    original = msg_schema._msg_text.__wrapped__
    monkeypatch.setattr(msg_schema, '_msg_text', lambda name: old_time if name in (
        'builtin_interfaces/Time', 'builtin_interfaces/msg/Time') else original(name))
    msg_schema.message_definition.cache_clear()
    try:
        for name in ('rcl_interfaces/msg/Log', 'rcl_interfaces/msg/ParameterEvent'):
            assert msg_schema.message_definition(name) == schemas[name]
    finally:
        msg_schema.message_definition.cache_clear()
    with open(_fixture('talker.mcap'), 'rb') as stream:
        talker = {s.name: s.data.decode() for s in make_reader(stream).get_summary()
                  .schemas.values()}
    assert msg_schema.message_definition('std_msgs/msg/String') == talker['std_msgs/msg/String']


def test_unknown_type_is_a_clear_error():
    """A type that is not installed raises InterfaceNotFoundError naming the file."""
    with pytest.raises(LookupError, match='test_msgs/msg/Strings.msg'):
        msg_schema.message_definition('test_msgs/msg/Strings')


# -- QoS text -----------------------------------------------------------------------
def test_qos_yaml_as_jazzy_writes_it():
    """Policy names, infinite durations as sec/nsec, yaml-cpp layout, no final newline."""
    text = to_yaml([QosProfile(durability='transient_local', depth=1)])
    assert text.splitlines()[:4] == ['- history: keep_last', '  depth: 1',
                                     '  reliability: reliable', '  durability: transient_local']
    assert '  deadline:\n    sec: 9223372036\n    nsec: 854775807\n' in text
    assert text.endswith('avoid_ros_namespace_conventions: false')
    assert to_yaml([]) == '[]'
    assert from_yaml(text) == [QosProfile(durability='transient_local', depth=1)]


def test_qos_yaml_reads_older_integer_form():
    """Integer policies and Foxy-era infinities (talker.mcap) read as names / infinite."""
    with open(_fixture('talker.mcap'), 'rb') as stream:
        channels = make_reader(stream).get_summary().channels.values()
    by_topic = {c.topic: from_yaml(c.metadata['offered_qos_profiles'])[0] for c in channels}
    assert by_topic['/rosout'].durability == 'transient_local'
    assert by_topic['/topic'] == QosProfile(history='unknown', depth=0)
    assert by_topic['/rosout'].lifespan_ns == 10_000_000_000


# -- round trips --------------------------------------------------------------------
@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_round_trip_strict_readers(tmp_path, compression):
    """Decode every message with rosbags AnyReader (strict) and the mcap_ros2 decoder."""
    path = _write_session(tmp_path, compression)
    with AnyReader([path]) as reader:
        decoded = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()]
    assert len(decoded) == 20 * len(TYPES)
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        n = sum(1 for _ in reader.iter_decoded_messages())
        summary = reader.get_summary()
    assert n == 20 * len(TYPES)
    assert summary.statistics.message_count == n
    assert {ci.compression for ci in summary.chunk_indexes} == {
        '' if compression == 'none' else compression}
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert channel.message_encoding == 'cdr' and schema.encoding == 'ros2msg'
        assert channel.metadata['topic_type_hash'] == msg_schema.type_hash(schema.name)
        assert from_yaml(channel.metadata['offered_qos_profiles'])[0].depth == 10


def test_summary_metadata_and_exact_bytes(tmp_path):
    """Bytes come back unchanged; the synchro_ros metadata record is there."""
    path = _write_session(tmp_path, count=3)
    summary = session_reader.read_summary(path)
    assert summary.message_count == 3 * len(TYPES)
    assert summary.duration_s == pytest.approx(0.002)
    meta = summary.metadata['synchro_ros']
    assert json.loads(meta['model_parameters']) == {'model.cone.count': 1}
    assert json.loads(meta['mesh_angle_seed']) == 0.25
    got = [m.data for m in session_reader.iter_messages(path, topics=['/twin/float64'])]
    assert got == [_cdr('std_msgs/msg/Float64', i) for i in range(3)]


def test_file_naming_permissions_and_no_overwrite(tmp_path):
    """synchro_<YYYYmmdd-HHMMSS>.mcap, suffix _1 when taken, mode 0644 at most."""
    first = _write_session(tmp_path, count=1)
    assert re.fullmatch(r'synchro_\d{8}-\d{6}(_\d+)?\.mcap', first.name)
    assert os.stat(first).st_mode & 0o777 == 0o644 & ~_umask()
    cfg = WriterConfig(directory=tmp_path)
    with SessionWriter(cfg, name='run') as a, SessionWriter(cfg, name='run') as b:
        assert (a.path.name, b.path.name) == ('run.mcap', 'run_1.mcap')
    with pytest.raises(SessionFileError, match='never overwritten'):
        SessionWriter(cfg, name='run', allow_suffix=False).open()
    for bad in ('../escape', 'a/b', '/etc/x', '..'):
        with pytest.raises(SessionFileError, match='plain name'):
            SessionWriter(cfg, name=bad)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_split_by_size_and_duration(tmp_path):
    """A split session is several complete files holding every message once."""
    path_dir = tmp_path / 'split'
    cfg = WriterConfig(directory=path_dir, split_duration_s=0.005, compression='none')
    with SessionWriter(cfg) as writer:
        writer.add_topic('/v', 'std_msgs/msg/Float64', '[]')
        for i in range(20):
            writer.add_message('/v', _cdr('std_msgs/msg/Float64', i), i * 1_000_000)
    assert len(writer.files) == 4
    counts = [session_reader.read_summary(f).message_count for f in writer.files]
    assert counts == [5, 5, 5, 5]
    cfg = WriterConfig(directory=tmp_path / 'size', split_size_bytes=2000, compression='none',
                       max_loss_s=0.01, fsync=False)
    with SessionWriter(cfg, clock=iter(range(10**6)).__next__) as writer:
        writer.add_topic('/v', 'std_msgs/msg/Float64', '[]')
        for i in range(100):
            writer.add_message('/v', _cdr('std_msgs/msg/Float64', i), i)
    assert len(writer.files) > 1
    assert sum(session_reader.read_summary(f).message_count for f in writer.files) == 100


# -- crash safety -------------------------------------------------------------------
def test_time_budget_flush_and_truncated_recovery(tmp_path):
    """Chunks close at max_loss_s/2; a file cut mid-chunk recovers every closed chunk."""
    now = [0.0]
    cfg = WriterConfig(directory=tmp_path, max_loss_s=1.0, fsync=False)
    writer = SessionWriter(cfg, clock=lambda: now[0])
    writer.open()
    writer.add_topic('/v', 'std_msgs/msg/Float64', '[]')
    for i in range(300):  # 3 s of 100 Hz data, the fake clock in step
        now[0] = i * 0.01
        writer.add_message('/v', _cdr('std_msgs/msg/Float64', i), i * 10_000_000)
        if i % 25 == 0:
            writer.poll()
    data = writer.path.read_bytes()  # a killed writer: no summary, no footer
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:-7])
    writer.finish()
    with pytest.raises(SessionFileError, match='--recover'):
        session_reader.read_summary(cut)
    report = session_reader.recover(cut, tmp_path / 'recovered.mcap')
    assert 200 <= report.message_count < 300
    assert (299 * 10_000_000 - report.last_log_time_ns) / 1e9 <= cfg.max_loss_s
    with AnyReader([report.path]) as reader:
        assert sum(1 for _ in reader.messages()) == report.message_count
    # Only the rosbag2 record the recovering writer adds, counting what it recovered.
    metadata = session_reader.read_summary(report.path).metadata
    assert set(metadata) == {'rosbag2'}
    import yaml
    doc = yaml.safe_load(metadata['rosbag2']['serialized_metadata'])
    assert doc['message_count'] == report.message_count


def test_recover_cli_and_header_only_file(tmp_path):
    """synchro_info --recover works from the command line; junk is one error line."""
    writer = SessionWriter(WriterConfig(directory=tmp_path, fsync=False), name='crash')
    writer.open()
    writer.add_topic('/v', 'std_msgs/msg/Float64', '[]')
    writer.add_message('/v', _cdr('std_msgs/msg/Float64', 1), 5)
    writer.flush()
    out = tmp_path / 'out.mcap'
    assert info_cli.main([str(writer.path), '--recover', str(out)]) == 0
    assert session_reader.read_summary(out).message_count == 1
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'not an mcap file')
    proc = subprocess.run([sys.executable, '-m', 'synchro_ros.cli.info', str(junk)],
                          capture_output=True, text=True, cwd=REPO_ROOT)
    assert proc.returncode == 2 and 'Traceback' not in proc.stderr
    assert proc.stderr.count('\n') == 1


# -- faults -------------------------------------------------------------------------
def test_unwritable_directory_raises_session_file_error(tmp_path):
    """A directory that cannot be created is a SessionFileError naming it."""
    blocker = tmp_path / 'plainfile'
    blocker.write_text('x')
    writer = SessionWriter(WriterConfig(directory=blocker / 'sessions'))
    with pytest.raises(SessionFileError, match='plainfile/sessions'):
        writer.open()
    assert writer.state == 'failed'
    writer.finish()  # idempotent and quiet after a failure


class _FullDisk:
    """A binary stream that fails with ENOSPC after a byte budget (a full disk)."""

    def __init__(self, stream, budget: int) -> None:
        self._stream, self._budget = stream, budget

    def write(self, data) -> int:
        if len(data) > self._budget:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self._budget -= len(data)
        return self._stream.write(data)

    def __getattr__(self, name):
        return getattr(self._stream, name)


def test_disk_full_mid_session_fails_cleanly(tmp_path, monkeypatch):
    """ENOSPC mid-session: SessionFileError, writer failed, earlier chunks recoverable."""
    real_fdopen = os.fdopen
    monkeypatch.setattr(session_writer.os, 'fdopen',
                        lambda fd, *a, **k: _FullDisk(real_fdopen(fd, *a, **k), 6000))
    now = [0.0]
    writer = SessionWriter(WriterConfig(directory=tmp_path, compression='none', fsync=False),
                           clock=lambda: now[0])
    writer.open()
    writer.add_topic('/v', 'std_msgs/msg/Float64', '[]')
    with pytest.raises(SessionFileError, match='No space left on device'):
        for i in range(10000):
            now[0] = i * 0.1
            writer.add_message('/v', _cdr('std_msgs/msg/Float64', i), i)
    assert writer.state == 'failed' and 'No space left' in writer.error
    with pytest.raises(SessionFileError):
        writer.add_message('/v', _cdr('std_msgs/msg/Float64', 0), 0)
    assert writer.finish() == [writer.path]
    monkeypatch.undo()
    report = session_reader.recover(writer.path, tmp_path / 'salvaged.mcap')
    assert report.message_count > 0


# -- inspection ---------------------------------------------------------------------
def test_info_lists_shifts(tmp_path, capsys):
    """synchro_info lists each shift_report with its key-value report, also as JSON."""
    cfg = WriterConfig(directory=tmp_path, fsync=False)
    with SessionWriter(cfg, name='shifts') as writer:
        writer.add_topic('/sync12/shift_report', 'diagnostic_msgs/msg/DiagnosticStatus', '[]')
        for i in range(2):
            writer.add_message('/sync12/shift_report',
                               _cdr('diagnostic_msgs/msg/DiagnosticStatus', i), i * 10**9)
    assert info_cli.main([str(writer.path), '--json']) == 0
    info = json.loads(capsys.readouterr().out)
    assert [s['values']['shift_time_s'] for s in info['shifts']] == ['0.000', '0.100']
    assert [s['level'] for s in info['shifts']] == ['OK', 'WARN']
    assert info_cli.main([str(writer.path)]) == 0
    text = capsys.readouterr().out
    assert 'Shifts:       2' in text and 'shift_time_s: 0.100' in text


@pytest.mark.parametrize('name', ['talker.mcap', 'only_topics.mcap',
                                  'bag_with_topics_and_service_events.mcap'])
def test_info_on_rosbag2_files(name, capsys):
    """Foreign files: topics, types and counts as rosbag2 wrote them."""
    assert info_cli.main([str(_fixture(name)), '--json']) == 0
    info = json.loads(capsys.readouterr().out)
    counts = {t['topic']: t['message_count'] for t in info['topics']}
    expected = {'talker.mcap': {'/topic': 10, '/rosout': 10, '/parameter_events': 0},
                'only_topics.mcap': {'/parameter_events': 7, '/rosout': 0,
                                     '/events/write_split': 0}}.get(name)
    if expected:
        assert counts == expected
    else:
        assert counts['/test_topic1'] == 1 and counts['/test_service1/_service_event'] == 4


def test_io_and_info_do_not_import_rclpy():
    """The io layer and synchro_info load without rclpy."""
    code = ('import sys; import synchro_ros.io.session_reader, synchro_ros.io.session_writer, '
            'synchro_ros.io.msg_schema, synchro_ros.io.qos_yaml, synchro_ros.cli.info; '
            'print("rclpy" in sys.modules)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         cwd=REPO_ROOT, check=True).stdout
    assert out.strip() == 'False'
