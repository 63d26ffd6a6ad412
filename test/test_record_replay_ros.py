"""
Record and replay across process boundaries: zero loss, crash safety, timing.

Every ROS participant runs in its own process (``synchro_record``, ``synchro_replay``
and the helper roles at the bottom of this file, run as ``python THIS_FILE ROLE``),
on a private ROS domain, talking over loopback.
"""

import argparse
from contextlib import contextmanager
import json
import os
from pathlib import Path
import signal
import struct
import subprocess
import sys
import time

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
FIXTURES = Path(__file__).resolve().parent / 'fixtures' / 'rosbag2'
DOMAIN_ID = str(70 + os.getpid() % 10)


def _env() -> dict:
    env = dict(os.environ)
    env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = DOMAIN_ID
    env['PYTHONPATH'] = os.pathsep.join(
        [str(REPO_ROOT)] + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    env['PYTHONUNBUFFERED'] = '1'
    return env


def _spawn(args: list, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, *args], env=_env(), cwd=REPO_ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            **kwargs)


def _record(tmp_path: Path, *extra: str) -> subprocess.Popen:
    return _spawn(['-m', 'synchro_ros.ros.record_node', '-o', str(tmp_path), *extra])


def _helper(role: str, *extra: str) -> subprocess.Popen:
    return _spawn([__file__, role, *extra])


def _wait_line(proc: subprocess.Popen, prefix: str, timeout_s: float = 20.0) -> str:
    """Return the first stdout line starting with prefix (fails on exit or timeout)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if line.startswith(prefix):
            return line.strip()
        if not line and proc.poll() is not None:
            break
    proc.kill()
    out, err = proc.communicate()
    pytest.fail(f'no {prefix!r} line; rc={proc.returncode} stderr={err[-2000:]}')


def _finish(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout_s: float = 20.0):
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=timeout_s)
    return proc.returncode, out, err


def _counts(path: Path) -> dict:
    from synchro_ros.io.session_reader import read_summary
    return {t.topic: t.message_count for t in read_summary(path).topics}


def _missing(path: Path, total: int) -> dict:
    """Return the indices (``position[0]``) missing per topic, as ranges (a diagnosis)."""
    from synchro_ros.io import cdr
    from synchro_ros.io.session_reader import iter_messages
    seen: dict = {}
    for msg in iter_messages(path):
        seen.setdefault(msg.topic, set()).add(int(cdr.decode_joint_state(msg.data)[2][0]))
    out = {}
    for topic, got in seen.items():
        gone = sorted(set(range(total)) - got)
        ranges, start = [], None
        for i, k in enumerate(gone):
            start = k if start is None else start
            if i + 1 == len(gone) or gone[i + 1] != k + 1:
                ranges.append((start, k))
                start = None
        out[topic] = ranges
    return out


def _rosbags_count(path: Path) -> int:
    from rosbags.highlevel import AnyReader
    with AnyReader([path]) as reader:
        n = 0
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            n += 1
    return n


def test_zero_loss_1khz_three_topics(tmp_path):
    """Messages recorded equal messages published, per topic, at 1 kHz for 10 s."""
    topics = ['/zl/a', '/zl/b', '/zl/c']
    rec = _record(tmp_path, *topics)
    path = Path(_wait_line(rec, 'recording to ').split(' ', 2)[2])
    pub = _helper('publish', '--duration', '10', '--rate', '1000', *topics)
    out, err = pub.communicate(timeout=60)
    assert pub.returncode == 0, err
    published = json.loads(out.strip().splitlines()[-1])
    time.sleep(0.5)
    rc, _, err = _finish(rec)
    assert rc == 0, err
    assert published == dict.fromkeys(topics, 10000)
    assert _counts(path) == published, _missing(path, 10000)
    assert _rosbags_count(path) == 30000


def test_sigkill_recovery_within_max_loss(tmp_path):
    """A killed recorder's data is recovered up to at most max_loss_s before the kill."""
    from synchro_ros.io.session_reader import read_summary, recover
    rec = _record(tmp_path, '/kill/a', '--max-loss-s', '1.0')
    path = Path(_wait_line(rec, 'recording to ').split(' ', 2)[2])
    pub = _helper('publish', '--duration', '30', '--rate', '1000', '/kill/a')
    _wait_line(pub, 'publishing')
    time.sleep(3.3)
    kill_ns = time.time_ns()
    rec.send_signal(signal.SIGKILL)
    rec.communicate(timeout=10)
    pub.kill()
    pub.communicate(timeout=10)
    out = tmp_path / 'recovered.mcap'
    report = recover(path, out)
    assert report.message_count > 1000
    lost_s = (kill_ns - report.last_log_time_ns) / 1e9
    assert 0.0 <= lost_s <= 1.0, lost_s
    assert read_summary(out).message_count == report.message_count
    assert _rosbags_count(out) == report.message_count


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signal_finishes_file(tmp_path, sig):
    """SIGINT and SIGTERM leave a complete file with its summary."""
    rec = _record(tmp_path, '/sig/a', '--compression', 'lz4')
    path = Path(_wait_line(rec, 'recording to ').split(' ', 2)[2])
    pub = _helper('publish', '--duration', '1.5', '--rate', '200', '/sig/a')
    pub.communicate(timeout=30)
    rc, out, err = _finish(rec, sig)
    assert rc == 0, err
    assert 'recorded' in out
    counts = _counts(path)
    assert counts['/sig/a'] == 300
    assert _rosbags_count(path) == 300


def test_unwritable_directory_is_one_clear_line(tmp_path):
    """A recording directory that cannot be created is an error line, not a traceback."""
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    rec = _spawn(['-m', 'synchro_ros.ros.record_node', '-o', str(blocker / 'sub'), '/x'])
    out, err = rec.communicate(timeout=30)
    assert rec.returncode != 0
    assert 'Traceback' not in err
    assert 'synchro_record: cannot create recording directory' in err


@pytest.fixture
def talker():
    path = FIXTURES / 'talker.mcap'
    return path


def test_replay_talker_timing(talker):
    """Replaying talker.mcap delivers 10 Strings with the recorded spacing (+-10 ms)."""
    from synchro_ros.io.session_reader import iter_messages
    recorded = [m.log_time_ns for m in iter_messages(talker, topics=['/topic'])]
    sub = _helper('subscribe', '/topic', '--count', '10', '--timeout', '30')
    _wait_line(sub, 'ready')
    play = _spawn(['-m', 'synchro_ros.ros.replay_node', str(talker), '--topics', '/topic',
                   '--wait-for-subscribers', '10'])
    out, err = sub.communicate(timeout=60)
    play.communicate(timeout=30)
    assert sub.returncode == 0, err
    received = json.loads(out.strip().splitlines()[-1])
    assert [m['data'] for m in received] == [f'Hello, world! {i}' for i in range(10)]
    gaps_rec = [(b - a) / 1e9 for a, b in zip(recorded, recorded[1:])]
    times = [m['t'] for m in received]
    gaps_got = [b - a for a, b in zip(times, times[1:])]
    assert max(abs(g - r) for g, r in zip(gaps_got, gaps_rec)) <= 0.010


@pytest.mark.parametrize('name', ['only_topics.mcap', 'bag_with_topics_and_service_events.mcap'])
def test_replay_foreign_files_skips_unknown_types(name):
    """Files with uninstalled types play the rest and warn once per type."""
    path = FIXTURES / name
    play = _spawn(['-m', 'synchro_ros.ros.replay_node', str(path), '--rate', '5',
                   '--linger', '0'])
    out, err = play.communicate(timeout=30)
    assert play.returncode == 0, err
    assert 'Traceback' not in err
    assert err.count('rosbag2_interfaces/msg/WriteSplitEvent') == 1
    if name.startswith('bag_with'):
        assert err.count('test_msgs/msg/Strings') == 1
        assert 'played 0 messages' in out
    else:
        assert 'played 7 messages' in out


def test_replay_of_session_reproduces_counts(tmp_path):
    """A session replayed into a recorder gives the same per-topic counts."""
    from synchro_ros.io.qos_yaml import QosProfile, to_yaml
    from synchro_ros.io.session_writer import SessionWriter, WriterConfig
    src_dir, dst_dir = tmp_path / 'src', tmp_path / 'dst'
    start = time.time_ns()
    latched = to_yaml([QosProfile(durability='transient_local', depth=1)])
    with SessionWriter(WriterConfig(directory=src_dir), name='session') as writer:
        writer.add_topic('/rp/phase', 'std_msgs/msg/String', latched)
        writer.add_topic('/rp/value', 'std_msgs/msg/Float64', to_yaml([QosProfile()]))
        writer.add_message('/rp/phase', _cdr_string('neutral'), start)
        for i in range(200):
            writer.add_message('/rp/value', b'\x00\x01\x00\x00' + struct.pack('<d', i * 0.5),
                               start + (i + 1) * 5_000_000)
    src = writer.path
    rec = _record(dst_dir, '/rp/phase', '/rp/value')
    dst = Path(_wait_line(rec, 'recording to ').split(' ', 2)[2])
    play = _spawn(['-m', 'synchro_ros.ros.replay_node', str(src), '--rate', '2',
                   '--wait-for-subscribers', '10'])
    _, err = play.communicate(timeout=60)
    assert play.returncode == 0, err
    rc, _, err = _finish(rec)
    assert rc == 0, err
    assert _counts(dst) == _counts(src) == {'/rp/phase': 1, '/rp/value': 200}


@contextmanager
def _private_node(name: str):
    """Yield (node, executor) in a private rclpy Context; shut everything down after."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(DOMAIN_ID))
    try:
        node = rclpy.create_node(name, context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        yield node, executor
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_disk_error_stops_recording_not_the_node(tmp_path, monkeypatch):
    """A write error mid-session: recorder failed with ERROR diagnostics, node still spins."""
    import errno

    from std_msgs.msg import String
    from synchro_ros.io import session_writer
    from synchro_ros.io.session_writer import WriterConfig
    from synchro_ros.ros.record_node import SessionRecorder

    real_fdopen = os.fdopen

    class FullDisk:
        def __init__(self, stream):
            self._stream, self._budget = stream, 4000

        def write(self, data):
            if len(data) > self._budget:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            self._budget -= len(data)
            return self._stream.write(data)

        def __getattr__(self, name):
            return getattr(self._stream, name)

    monkeypatch.setattr(session_writer.os, 'fdopen',
                        lambda fd, *a, **k: FullDisk(real_fdopen(fd, *a, **k)))
    with _private_node('twin_like') as (node, executor):
        pub = node.create_publisher(String, 'state', 10)
        ticks = []
        node.create_timer(0.002, lambda: (ticks.append(1), pub.publish(String(data='x' * 200))))
        recorder = SessionRecorder(node, WriterConfig(directory=tmp_path, max_loss_s=0.1,
                                                      fsync=False), topics=['state'])
        recorder.start()
        deadline = time.monotonic() + 10
        while recorder.state == 'recording' and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert recorder.state == 'failed'
        assert 'No space left on device' in recorder.error
        status = recorder.diagnostic_status()
        assert status.level == status.ERROR and 'No space left' in status.message
        before = len(ticks)
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        assert len(ticks) > before + 20  # the node keeps stepping and publishing
        recorder.stop()


def test_one_callback_takes_the_backlog_of_its_topic(tmp_path):
    """A recorder behind its topic catches up in a few callbacks, not one per message."""
    from rclpy.qos import QoSProfile
    from std_msgs.msg import String
    from synchro_ros.io import cdr
    from synchro_ros.io.session_reader import iter_messages
    from synchro_ros.io.session_writer import WriterConfig
    from synchro_ros.ros.record_node import DRAIN_MAX, SessionRecorder

    with _private_node('backlog') as (node, executor):
        pub = node.create_publisher(String, 'backlog', QoSProfile(depth=1000))
        recorder = SessionRecorder(node, WriterConfig(directory=tmp_path, fsync=False),
                                   topics=['backlog'])
        path = recorder.start()
        deadline = time.monotonic() + 10
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)   # discovery subscribes the recorder
        time.sleep(0.3)
        for i in range(250):
            pub.publish(String(data=str(i)))
        time.sleep(0.5)                             # delivered into the reader's queue
        spins = 0
        while recorder.message_count < 250 and spins < 10:
            executor.spin_once(timeout_sec=0.5)
            spins += 1
        assert recorder.message_count == 250
        # Each wake-up that serves the topic takes up to 1 + DRAIN_MAX messages (one per
        # wake-up without the draining: 250 spins).
        assert spins <= 250 // (1 + DRAIN_MAX) + 4, spins
        recorder.stop()
    texts = [cdr.decode_string(m.data) for m in iter_messages(path)]
    assert texts == [str(i) for i in range(250)]      # all, once each, in order


def _cdr_string(text: str) -> bytes:
    raw = text.encode() + b'\x00'
    return b'\x00\x01\x00\x00' + len(raw).to_bytes(4, 'little') + raw


# -- helper roles (each runs in its own process) ---------------------------------
def _publish(args: argparse.Namespace) -> None:
    """Publish JointState on each topic at a fixed rate, exactly rate*duration each."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState
    rclpy.init()
    node = rclpy.create_node('loss_publisher')
    qos = QoSProfile(depth=1000)
    pubs = {t: node.create_publisher(JointState, t, qos) for t in args.topics}
    deadline = time.monotonic() + 15
    while any(p.get_subscription_count() == 0 for p in pubs.values()):
        if time.monotonic() > deadline:
            sys.exit('no subscriber')
        time.sleep(0.01)
    time.sleep(0.3)
    total = int(round(args.rate * args.duration))
    msg = JointState(name=['clutch_gear', 'synchro_ring', 'sleeve'],
                     position=[0.0, 0.1, 0.2], velocity=[1.0, 2.0, 3.0], effort=[0.0] * 3)
    sent = dict.fromkeys(args.topics, 0)
    t0 = time.monotonic()

    def tick() -> None:
        due = min(total, int((time.monotonic() - t0) * args.rate) + 1)
        while sent[args.topics[0]] < due:
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.position[0] = float(sent[args.topics[0]])
            for topic, pub in pubs.items():
                pub.publish(msg)
                sent[topic] += 1

    node.create_timer(1.0 / args.rate, tick)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    print('publishing', flush=True)
    while sent[args.topics[0]] < total:
        executor.spin_once(timeout_sec=0.1)
    time.sleep(1.0)  # reliable delivery of the tail before the writers go away
    print(json.dumps(sent), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def _subscribe(args: argparse.Namespace) -> None:
    """Print the arrival times and contents of String messages as JSON."""
    import rclpy
    from rclpy.qos import QoSProfile
    from std_msgs.msg import String
    rclpy.init()
    node = rclpy.create_node('timing_subscriber')
    got = []
    node.create_subscription(String, args.topic,
                             lambda m: got.append({'t': time.monotonic(), 'data': m.data}),
                             QoSProfile(depth=100))
    print('ready', flush=True)
    deadline = time.monotonic() + args.timeout
    while len(got) < args.count and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps(got), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    sys.exit(0 if len(got) >= args.count else 1)


def _helper_main() -> None:
    parser = argparse.ArgumentParser()
    roles = parser.add_subparsers(dest='role', required=True)
    pub = roles.add_parser('publish')
    pub.add_argument('topics', nargs='+')
    pub.add_argument('--rate', type=float, default=1000.0)
    pub.add_argument('--duration', type=float, default=10.0)
    sub = roles.add_parser('subscribe')
    sub.add_argument('topic')
    sub.add_argument('--count', type=int, default=10)
    sub.add_argument('--timeout', type=float, default=30.0)
    args = parser.parse_args()
    {'publish': _publish, 'subscribe': _subscribe}[args.role](args)


if __name__ == '__main__':
    _helper_main()


def test_own_messages_are_written_in_order_in_batches_within_the_loss_budget(tmp_path):
    """write_own batches: in order, kept by stop, and put on disk by the flush timer."""
    from mcap.reader import make_reader
    from synchro_ros.io.session_writer import WriterConfig
    from synchro_ros.ros import session_recorder as sr

    with _private_node('batching') as (node, executor):
        config = WriterConfig(directory=tmp_path, max_loss_s=0.4, fsync=False,
                              compression='none')     # the bytes readable on disk
        recorder = sr.SessionRecorder(node, config, topics=[])
        path = recorder.start()
        recorder.add_own_channel('/own', 'std_msgs/msg/String', '[]')
        data = [struct.pack('<I', 4) + b'm%03d' % i for i in range(sr.OWN_BATCH_MESSAGES + 5)]
        for i, item in enumerate(data):     # one batch full, five left waiting
            recorder.write_own('/own', item, 1000 + i)
        # No later write comes: the flush timer (every max_loss_s / 4) writes the five and
        # puts them on disk within the budget.
        deadline = time.monotonic() + 0.4
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
        with open(path, 'rb') as stream:
            on_disk = stream.read()
        assert all(item in on_disk for item in data)
        recorder.write_own('/own', data[0], 5000)     # waits in a batch ...
        recorder.stop()                                # ... which stop writes
    with open(path, 'rb') as stream:
        got = [(m.log_time, bytes(m.data)) for _, _, m in make_reader(stream).iter_messages(
            log_time_order=False)]
    assert got == [(1000 + i, item) for i, item in enumerate(data)] + [(5000, data[0])]
