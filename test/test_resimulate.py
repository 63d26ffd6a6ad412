"""Exact CDR, offline session files and re-simulation of sessions."""

import json
import math
import subprocess
import sys

from mcap.reader import make_reader
from mcap.writer import Writer
import pytest
from synchro_ros.errors import SessionFileError
from synchro_ros.io import cdr, twin_session
from synchro_ros.io.config import load_preset
from synchro_ros.io.offline_session import write_simulation
from synchro_ros.io.resimulate import resimulate
from synchro_ros.model import simulate, StepProfile

ROSBAGS = ('rosbags (requirements-dev.txt) is the independent reader these tests '
           'compare with')
AnyReader = pytest.importorskip('rosbags.highlevel', reason=ROSBAGS).AnyReader
typesys = pytest.importorskip('rosbags.typesys', reason=ROSBAGS)
STORE = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)


def _padded(data):
    """Return rosbags' CDR as a Fast DDS publisher sends it (zero-padded to 4 bytes)."""
    data = bytes(data)
    return data + b'\x00' * (-len(data) % 4)


def test_fixed_layout_joint_state_encoder_gives_the_same_bytes():
    import random
    import numpy as np
    JointState = STORE.types['sensor_msgs/msg/JointState']
    Header = STORE.types['std_msgs/msg/Header']
    Time = STORE.types['builtin_interfaces/msg/Time']
    rng = random.Random(7)
    for names, frame in ((list(twin_session.JOINT_NAMES), ''), (['a', 'bb', 'ccc'], 'base'),
                         (['x'], 'odd'), ([], '')):
        encoder = cdr.JointStateEncoder(names, frame)
        for _ in range(20):
            values = [[rng.uniform(-1e4, 1e4) for _ in names] for _ in range(3)]
            stamp_ns = rng.randrange(0, 2 ** 40)
            ours = encoder.encode(stamp_ns, *values)
            assert ours == cdr.encode_joint_state(stamp_ns, names, *values, frame)
            sec, nanosec = divmod(stamp_ns, 1_000_000_000)
            msg = JointState(Header(Time(sec, nanosec), frame), names,
                             *(np.array(v, dtype=np.float64) for v in values))
            assert ours == _padded(STORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))
    with pytest.raises(ValueError, match='5 entries'):
        cdr.JointStateEncoder(twin_session.JOINT_NAMES).encode(0, [1.0], [1.0], [1.0])


def test_cdr_bytes_are_what_rosbags_serialises():
    JointState = STORE.types['sensor_msgs/msg/JointState']
    Header = STORE.types['std_msgs/msg/Header']
    Time = STORE.types['builtin_interfaces/msg/Time']
    import numpy as np
    msg = JointState(Header(Time(3, 250), 'base'), ['a', 'bb', 'ccc'],
                     np.array([1.0, 2.0, 3.0]), np.array([4.5, 5.5, 6.5]),
                     np.array([]))
    ours = cdr.encode_joint_state(3_000_000_250, ['a', 'bb', 'ccc'], [1, 2, 3],
                                  [4.5, 5.5, 6.5], [], 'base')
    assert ours == _padded(STORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))
    assert cdr.decode_joint_state(ours)[0] == 3_000_000_250
    String = STORE.types['std_msgs/msg/String']
    for text in ('engaged', 'first_free_fly', 'second_bump_start'):
        ours = cdr.encode_string(text)
        assert ours == _padded(STORE.serialize_cdr(String(text), 'std_msgs/msg/String'))
        assert STORE.deserialize_cdr(ours, 'std_msgs/msg/String').data == text
    Arr = STORE.types['std_msgs/msg/Float64MultiArray']
    Layout = STORE.types['std_msgs/msg/MultiArrayLayout']
    arr = Arr(Layout([], 0), np.array([0.5, 1e-3, 70.0, 0.0]))
    assert cdr.encode_float64_array([0.5, 1e-3, 70.0, 0.0]) == _padded(
        STORE.serialize_cdr(arr, 'std_msgs/msg/Float64MultiArray'))
    Status = STORE.types['diagnostic_msgs/msg/DiagnosticStatus']
    Kv = STORE.types['diagnostic_msgs/msg/KeyValue']
    st = Status(2, 'n/shift', 'clash', 'n', [Kv('k', 'v'), Kv('x', '')])
    assert cdr.encode_diagnostic_status(2, 'n/shift', 'clash', 'n', [('k', 'v'), ('x', '')]) \
        == _padded(STORE.serialize_cdr(st, 'diagnostic_msgs/msg/DiagnosticStatus'))
    assert cdr.encode_float64(2.5) == _padded(STORE.serialize_cdr(
        STORE.types['std_msgs/msg/Float64'](2.5), 'std_msgs/msg/Float64'))


@pytest.fixture
def session(tmp_path):
    pr = load_preset('passenger_car')
    res = simulate(pr.params, StepProfile(70.0), pr.initial, None, seed=5)
    return write_simulation(tmp_path / 'shift.mcap', res, pr.params, pr.initial, None, 5), res


def test_offline_session_opens_in_rosbags_strictly(session):
    path, res = session
    counts = {}
    with AnyReader([path]) as reader:
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    assert counts['/joint_states'] == len(res.time_s)
    assert counts['/synchro_sim/applied_command'] == len(res.commands)
    assert counts['/shift_report'] == 1 and counts['/synchro_sim/model_config'] == 1
    assert counts['/phase'] == len(res.events) + 1
    with open(path, 'rb') as f:
        records = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert json.loads(records['synchro_ros']['mesh_angle_seed'])['seed'] == 5


def test_resimulation_reproduces_the_recording(session):
    path, res = session
    result = resimulate(path)
    assert result.steps == len(res.commands) and result.reports_compared == 1
    assert not result.failures(1e-6, 1e-9)
    assert all(s.max_abs == 0.0 for s in result.signals.values())   # deterministic
    assert result.signals['sleeve.position'].samples == len(res.time_s) - 1


def _tamper(src, dst, key, value):
    """Copy a session, changing one model parameter in its model_config messages."""
    with open(src, 'rb') as f_in, open(dst, 'wb') as f_out:
        reader = make_reader(f_in)
        writer = Writer(f_out)
        writer.start(profile='ros2', library='test')
        ids = {}
        for schema, channel, message in reader.iter_messages():
            if channel.topic not in ids:
                sid = writer.register_schema(schema.name, schema.encoding, schema.data)
                ids[channel.topic] = writer.register_channel(
                    channel.topic, channel.message_encoding, sid, channel.metadata)
            data = message.data
            if channel.topic.endswith('/model_config'):
                doc = json.loads(cdr.decode_string(data))
                doc['model_parameters'][key] = value
                data = cdr.encode_string(json.dumps(doc))
            writer.add_message(ids[channel.topic], message.log_time, data, message.publish_time)
        writer.finish()


def test_resimulation_fails_on_tampered_parameters(session, tmp_path):
    path, _ = session
    bad = tmp_path / 'tampered.mcap'
    _tamper(path, bad, 'model.cone.friction_coefficient', 0.105)
    failures = resimulate(bad).failures(1e-6, 1e-9)
    assert 'clutch_gear.velocity' in failures and 'report.sync_time_s' in failures


def test_replay_cli_resimulate_exit_codes(session, tmp_path):
    path, _ = session
    cmd = [sys.executable, '-m', 'synchro_ros.ros.replay_node', '--resimulate']
    ok = subprocess.run(cmd + [str(path)], capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert 'PASS' in ok.stdout and 'sleeve.position' in ok.stdout
    what_if = subprocess.run(cmd + [str(path), '--set', 'model.input.inertia_kgm2=0.02'],
                             capture_output=True, text=True, timeout=120)
    assert what_if.returncode == 1 and 'FAIL' in what_if.stdout
    missing = subprocess.run(cmd + [str(tmp_path / 'missing.mcap')], capture_output=True,
                             text=True, timeout=60)
    assert missing.returncode == 2


def test_foreign_file_cannot_be_resimulated(tmp_path):
    from pathlib import Path
    talker = Path(__file__).resolve().parent / 'fixtures' / 'rosbag2' / 'talker.mcap'
    with pytest.raises(SessionFileError, match='model_config'):
        resimulate(talker)


def test_config_round_trip():
    pr = load_preset('heavy_truck')
    data = twin_session.encode_config(pr.params, pr.initial, math.nan, 4, 'velocity', 1.5)
    doc = twin_session.decode_config(data)
    assert doc['params'] == pr.params and doc['initial_state'] == pr.initial
    assert doc['mesh_angle_rad'] is None and doc['time_offset_s'] == 1.5


def test_command_records_beyond_what_a_twin_accepts_are_refused():
    # The offline fuzz's case 158: a knob force of -1e300 in an applied_command record
    # overflowed the model (a RuntimeWarning) instead of being refused as damage.
    ok = twin_session.encode_command(0.1, 1e-3, 70.0, 0.0)
    assert twin_session.decode_command(ok) == (0.1, 1e-3, 70.0, 0.0)
    for knob, vel in ((-1e300, 0.0), (twin_session.MAX_KNOB_FORCE_N * 1.01, 0.0),
                      (0.0, -twin_session.MAX_SLEEVE_VELOCITY_M_S * 1.01)):
        with pytest.raises(SessionFileError, match='beyond what a twin accepts'):
            twin_session.decode_command(twin_session.encode_command(0.1, 1e-3, knob, vel))
