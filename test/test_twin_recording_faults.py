"""Recording never endangers the twin: unwritable directory, disk full, a killed twin."""

import errno
import os
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from mcap.reader import make_reader
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from synchro_ros.io.session_reader import read_summary, recover
from test_twin_graph import Probe, start_twin, stop_twin


def test_unwritable_directory_reports_error_while_the_twin_runs_on(tmp_path):
    blocker = tmp_path / 'a_file'
    blocker.write_text('not a directory')
    proc = start_twin('/tf1', 'publish_rate_hz:=200', 'recording.enabled:=true',
                      f'recording.directory:={blocker / "sessions"}', 'real_time_factor:=2.0')
    probe = Probe('/tf1')
    statuses = {}
    probe.node.create_subscription(
        DiagnosticArray, '/diagnostics',
        lambda msg: statuses.update({(s.hardware_id, s.name): s for s in msg.status}), 10)
    try:
        probe.wait_ready()

        def recording_error():
            rec = statuses.get(('/tf1/synchro_twin', 'synchro_twin: recording'))
            return rec is not None and rec.level == DiagnosticStatus.ERROR
        assert probe.spin_until(recording_error, 10.0)
        assert probe.spin_until(lambda: probe.diagnostics, 5.0)
        assert 'a_file' in statuses['/tf1/synchro_twin', 'synchro_twin: recording'].message
        assert probe.diag()['recording'] == 'failed'
        before = len(probe.joints)
        probe.spin_for(1.0)
        assert len(probe.joints) > before + 100                   # still publishing
        probe.push(70.0, 15.0, until=lambda: probe.reports)      # and still shifting
        assert probe.reports and probe.reports[-1].message.startswith('engaged')
    finally:
        probe.close()
        out = stop_twin(proc)
    assert 'recording failed' in out and 'Traceback' not in out


def test_disk_full_mid_session_stops_recording_not_the_twin(ctx, tmp_path):
    from synchro_ros.ros.twin_node import TwinNode
    node = TwinNode(context=ctx, parameter_overrides=[
        Parameter('real_time_factor', value=0.0), Parameter('publish_rate_hz', value=500.0),
        Parameter('recording.enabled', value=True),
        Parameter('recording.directory', value=str(tmp_path))])
    node.start()
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    try:
        assert node.recording.state == 'recording'
        path = node.recording._recorder.files[0]

        def spin_for(seconds):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.01)
        spin_for(0.5)
        mcap_writer = node.recording._recorder._writer._writer   # inject ENOSPC below us

        def no_space(*args, **kwargs):
            raise OSError(errno.ENOSPC, 'No space left on device')
        mcap_writer.add_message = no_space
        t_fail = node.state.sync.t
        spin_for(1.0)
        assert node.recording.state == 'failed'
        status = node.recording.diagnostic_status('synchro_twin: recording')
        assert status.level == DiagnosticStatus.ERROR and 'No space' in status.message
        assert node.state.sync.t > t_fail + 0.1 and node.state.sync.status == 'running'
        # What was flushed before the failure is still a readable file (or recoverable).
        assert path.stat().st_size > 0
    finally:
        executor.shutdown()
        node.destroy_node()


def test_killed_twin_leaves_a_session_recovered_to_within_max_loss(tmp_path):
    proc = start_twin('/tk1', 'publish_rate_hz:=200', 'recording.enabled:=true',
                      f'recording.directory:={tmp_path}', 'recording.max_loss_s:=0.4')
    probe = Probe('/tk1')
    try:
        probe.wait_ready()
        probe.push(70.0, 3.0)
        kill_ns = time.time_ns()
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        probe.close()
        stop_twin(proc)
    src = next(tmp_path.glob('*.mcap'))
    out = tmp_path / 'recovered' / 'session.mcap'
    out.parent.mkdir()
    report = recover(src, out)
    summary = read_summary(out)
    assert report.message_count > 200 and summary.message_count == report.message_count
    # log_time is the ROS time of reception (system clock without /clock).
    assert (kill_ns - report.last_log_time_ns) * 1e-9 <= 0.4 + 0.1


def test_sigterm_and_sigint_finish_the_twin_session_file(tmp_path):
    for sig, ns in ((signal.SIGTERM, '/tt1'), (signal.SIGINT, '/tt2')):
        directory = tmp_path / ns.strip('/')
        proc = start_twin(ns, 'publish_rate_hz:=200', 'recording.enabled:=true',
                          f'recording.directory:={directory}')
        probe = Probe(ns)
        try:
            probe.wait_ready()
            probe.spin_for(1.0)
            os.killpg(proc.pid, sig)
            assert proc.wait(timeout=20) == 0
        finally:
            probe.close()
            stop_twin(proc)
        with open(next(directory.glob('*.mcap')), 'rb') as f:
            summary = make_reader(f).get_summary()       # needs the footer and summary
        assert summary is not None and summary.statistics.message_count > 100
