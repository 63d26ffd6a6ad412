"""rosbag2's own metadata: the ``rosbag2`` MCAP record and bag folders with metadata.yaml."""

import subprocess
import sys

import pytest
from synchro_ros.io import cdr, rosbag2_metadata, session_reader
from synchro_ros.io.qos_yaml import QosProfile, to_yaml
from synchro_ros.io.session_writer import SessionWriter, WriterConfig
import yaml

rosbags = pytest.importorskip('rosbags.rosbag2', reason='rosbags (requirements-dev.txt) '
                              'is the independent reader these tests compare with')
QOS = to_yaml([QosProfile(history='keep_last', depth=10, reliability='reliable',
                          durability='volatile')])


def _session(tmp_path, **config):
    cfg = WriterConfig(directory=tmp_path, compression='none', fsync=False, **config)
    with SessionWriter(cfg, name='bag') as writer:
        writer.add_topic('/v', 'std_msgs/msg/Float64', QOS)
        writer.add_topic('/s', 'std_msgs/msg/String', QOS)
        for i in range(20):
            writer.add_message('/v', cdr.encode_float64(float(i)), 10**9 + i * 1_000_000)
            if i % 4 == 0:
                writer.add_message('/s', cdr.encode_string(f'm{i}'), 10**9 + i * 1_000_000)
    return writer


def test_every_file_has_the_rosbag2_record(tmp_path) -> None:
    writer = _session(tmp_path)
    assert writer.bag_folder is None and len(writer.files) == 1
    record = session_reader.read_summary(writer.files[0]).metadata['rosbag2']
    assert record['ROS_DISTRO'] == 'jazzy'
    doc = yaml.safe_load(record['serialized_metadata'])
    assert doc['version'] == 9 and doc['storage_identifier'] == 'mcap'
    assert doc['relative_file_paths'] == ['bag.mcap'] and doc['message_count'] == 25
    assert doc['starting_time'] == {'nanoseconds_since_epoch': 10**9}
    assert doc['duration'] == {'nanoseconds': 19_000_000}
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in doc['topics_with_message_count']}
    assert counts == {'/v': 20, '/s': 5}
    topic = doc['topics_with_message_count'][0]['topic_metadata']
    assert topic['offered_qos_profiles'][0]['depth'] == 10
    assert topic['type_description_hash'].startswith('RIHS01_')


def _read_folder(folder):
    with rosbags.Reader(folder) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        return counts, reader.message_count, len(list(reader.messages()))


def test_split_session_is_a_bag_folder_rosbags_reads(tmp_path) -> None:
    writer = _session(tmp_path, split_duration_s=0.005)
    folder = writer.bag_folder
    assert folder == tmp_path / 'bag' and len(writer.files) == 4
    assert [f.name for f in writer.files] == [f'bag_{i}.mcap' for i in range(4)]
    meta = yaml.safe_load((folder / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    assert info['relative_file_paths'] == [f.name for f in writer.files]
    assert [f['message_count'] for f in info['files']] == [
        session_reader.read_summary(f).message_count for f in writer.files]
    assert _read_folder(folder) == ({'/v': 20, '/s': 5}, 25, 25)
    # ... and rosbags-convert turns it into a sqlite3 bag holding the same.
    out = tmp_path / 'converted'
    done = subprocess.run([sys.executable, '-m', 'rosbags.convert', '--src', str(folder),
                           '--dst', str(out), '--dst-storage', 'sqlite3'],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert _read_folder(out) == ({'/v': 20, '/s': 5}, 25, 25)


def test_bag_folder_on_request(tmp_path) -> None:
    writer = _session(tmp_path, bag_folder=True)
    assert writer.bag_folder == tmp_path / 'bag'
    assert [f.name for f in writer.files] == ['bag_0.mcap']
    assert _read_folder(writer.bag_folder)[1:] == (25, 25)
    again = _session(tmp_path, bag_folder=True)          # never overwritten
    assert again.bag_folder == tmp_path / 'bag_1'


def test_file_stats_follow_out_of_order_log_times() -> None:
    stats = rosbag2_metadata.FileStats('x.mcap')
    for t in (50, 10, 70, 30):
        stats.note('/a', t)
    assert (stats.start_ns, stats.end_ns, stats.message_count) == (10, 70, 4)


def test_twin_records_a_bag_folder_on_request(ctx, tmp_path) -> None:
    import time
    from test_twin_inprocess import make_twin
    node = make_twin(ctx, real_time_factor=0.0, **{
        'recording.enabled': True, 'recording.bag_folder': True,
        'recording.directory': str(tmp_path)})
    try:
        deadline = time.monotonic() + 10.0
        while node.state.sim_ns < 200_000_000 and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        node.close()
        node.destroy_node()
    folders = [p for p in tmp_path.iterdir() if p.is_dir()]
    assert len(folders) == 1 and (folders[0] / 'metadata.yaml').is_file()
    counts, total, read = _read_folder(folders[0])
    assert counts['/joint_states'] >= 50 and total == read
