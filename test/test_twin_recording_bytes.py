"""The twin's own publications in its session are byte for byte what a subscriber gets."""

import os
import signal
import subprocess
import sys
import time

from std_srvs.srv import Trigger
from synchro_ros.io.session_reader import iter_messages, read_summary
from test_twin_graph import DISCOVERY_S, Probe, start_twin, stop_twin

TOPICS = ('/tb/joint_states', '/tb/phase', '/tb/shift_report')


def _by_topic(path):
    out = {}
    for msg in iter_messages(path):
        out.setdefault(msg.topic, []).append(msg.data)
    return out


def test_embedded_recording_equals_an_external_raw_recorder(tmp_path):
    own, external = tmp_path / 'own', tmp_path / 'external'
    twin = start_twin('/tb', 'publish_rate_hz:=200', f'recording.directory:={own}')
    probe = Probe('/tb')
    recorder = None
    try:
        probe.wait_ready()
        recorder = subprocess.Popen(
            [sys.executable, '-m', 'synchro_ros.ros.record_node', '-o', str(external),
             *TOPICS],
            env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            start_new_session=True)
        # The external recorder subscribes once it has discovered the topics: the probe's
        # own subscription and the recorder's make two on each.
        assert probe.spin_until(
            lambda: all(probe.node.count_subscribers(t) >= 2 for t in TOPICS), 2 * DISCOVERY_S)
        probe.spin_for(1.0)                  # the recorder's subscriptions match the writer
        assert probe.call(Trigger, 'start_recording', Trigger.Request()).success
        probe.push(70.0, 15.0, until=lambda: probe.reports)
        probe.spin_for(0.5)
        assert probe.call(Trigger, 'stop_recording', Trigger.Request()).success
        time.sleep(0.5)
    finally:
        if recorder is not None:
            os.killpg(recorder.pid, signal.SIGINT)
            recorder.wait(timeout=20)
        probe.close()
        stop_twin(twin)
    ours = _by_topic(next(own.glob('*.mcap')))
    theirs = _by_topic(next(external.glob('*.mcap')))
    joints = set(ours['/tb/joint_states'])
    common = joints & set(theirs['/tb/joint_states'])
    # The external recorder ran the whole time: the messages the twin wrote itself are
    # among the bytes it received (the stamps make each message unique; an encoding
    # difference would leave none in common). A reader on a loaded machine may miss a
    # few: reliable with depth 10 lets the writer drop samples a slow reader has not
    # taken yet.
    assert len(joints) > 100 and len(common) >= 0.9 * len(joints), (len(common), len(joints))
    assert ours['/tb/shift_report'] == theirs['/tb/shift_report'][-1:]
    assert set(ours['/tb/phase']) <= set(theirs['/tb/phase'])
    summary = read_summary(next(own.glob('*.mcap')))
    assert {t.topic for t in summary.topics} >= {'/tb/joint_states', '/tb/phase',
                                                 '/tb/shift_report'}
