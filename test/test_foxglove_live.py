"""
The live view of synchro_twin: a Foxglove WebSocket server serving the twin's CDR bytes.

A client speaking the Foxglove WebSocket protocol (the ``websockets`` package) connects
to a twin in a private rclpy Context, checks the advertised channels (topic, ``cdr``,
``ros2msg`` schema as rosbag2 stores it), subscribes and decodes what arrives. Without
the foxglove-sdk package, ``foxglove.enabled`` is refused with one line and exit 2.
"""

import asyncio
import json
import os
import struct
import subprocess
import sys
import threading

from diagnostic_msgs.msg import DiagnosticArray
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from synchro_ros.io import cdr, msg_schema
from synchro_ros.io.twin_session import JOINT_NAMES

foxglove = pytest.importorskip('foxglove', reason='foxglove-sdk (extra "live") not installed')
websockets = pytest.importorskip('websockets', reason='websockets not installed')

# foxglove-sdk >= 0.2x speaks foxglove.sdk.v1; the older servers foxglove.websocket.v1.
SUBPROTOCOLS = ['foxglove.sdk.v1', 'foxglove.websocket.v1']
NS = '/fxlive'
MESSAGE_DATA = 0x01     # binary opcode of a messageData frame
TYPES = {f'{NS}/joint_states': 'sensor_msgs/msg/JointState',
         f'{NS}/phase': 'std_msgs/msg/String',
         f'{NS}/shift_report': 'diagnostic_msgs/msg/DiagnosticStatus',
         '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
         '/clock': 'rosgraph_msgs/msg/Clock'}


async def _client(port: int, wanted: dict, timeout_s: float = 20.0) -> tuple:
    """
    Subscribe to every advertised channel; collect payloads until ``wanted`` counts are met.

    :param port: the server's port.
    :param wanted: topic -> number of messages to receive.
    :return: (advertised channels by topic, topic -> list of (log_time_ns, payload)).
    """
    got = {topic: [] for topic in wanted}
    async with websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=SUBPROTOCOLS,
                                  open_timeout=timeout_s) as ws:
        assert ws.subprotocol in SUBPROTOCOLS
        channels, by_sub = {}, {}

        async def receive() -> None:
            while any(len(got[t]) < n for t, n in wanted.items()):
                frame = await ws.recv()
                if isinstance(frame, str):
                    op = json.loads(frame)
                    if op['op'] != 'advertise':
                        continue
                    subs = []
                    for channel in op['channels']:
                        channels[channel['topic']] = channel
                        sub_id = len(by_sub) + 1
                        by_sub[sub_id] = channel['topic']
                        subs.append({'id': sub_id, 'channelId': channel['id']})
                    await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))
                elif frame[0] == MESSAGE_DATA:
                    sub_id, log_time = struct.unpack_from('<IQ', frame, 1)
                    topic = by_sub[sub_id]
                    if topic in got:
                        got[topic].append((log_time, bytes(frame[13:])))
        await asyncio.wait_for(receive(), timeout_s)
    return channels, got


def _spin(ctx, node, stop: threading.Event) -> None:
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.05)
    executor.shutdown()


def test_client_subscribes_and_decodes_the_twin_topics(ctx) -> None:
    from synchro_ros.ros.twin_node import TwinNode
    params = [Parameter('foxglove.enabled', value=True), Parameter('foxglove.port', value=0),
              Parameter('publish_rate_hz', value=200.0), Parameter('clock.publish', value=True)]
    node = TwinNode(context=ctx, namespace=NS, parameter_overrides=params)
    stop = threading.Event()
    spinner = threading.Thread(target=_spin, args=(ctx, node, stop))
    try:
        node.start()
        assert node.live.port > 0 and not node.live.error
        spinner.start()
        wanted = {f'{NS}/joint_states': 20, f'{NS}/phase': 1, '/diagnostics': 1, '/clock': 5}
        channels, got = asyncio.run(_client(node.live.port, wanted))
    finally:
        stop.set()
        if spinner.is_alive():
            spinner.join()
        node.close()
        node.destroy_node()
    assert set(channels) == set(TYPES)
    for topic, channel in channels.items():
        assert channel['encoding'] == 'cdr'
        assert channel['schemaEncoding'] == 'ros2msg'
        assert channel['schemaName'] == TYPES[topic]
        assert channel['schema'] == msg_schema.message_definition(TYPES[topic])
    joints = [cdr.decode_joint_state(data) for _, data in got[f'{NS}/joint_states']]
    assert all(j[1] == list(JOINT_NAMES) for j in joints) and JOINT_NAMES[0] == 'clutch_gear'
    stamps = [j[0] for j in joints]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    angles = [j[2][0] for j in joints]      # clutch gear at 300 rad/s: its angle advances
    assert all(b > a for a, b in zip(angles, angles[1:]))
    # The latched phase arrives on subscription, as on the ROS graph.
    assert cdr.decode_string(got[f'{NS}/phase'][0][1]) == 'neutral'
    array = deserialize_message(got['/diagnostics'][0][1], DiagnosticArray)
    statuses = {s.name: s for s in array.status}
    assert set(statuses) == {'synchro_twin: model', 'synchro_twin: recording',
                             'synchro_twin: health', 'synchro_twin: live view'}
    assert {s.hardware_id for s in array.status} == {f'{NS}/synchro_twin'}
    live = statuses['synchro_twin: live view']
    assert live.message == f'serving ws://127.0.0.1:{node.live.port}'
    # /clock (clock.publish): the twin is the time source, and the log time is its time.
    clocks = [(log_time, struct.unpack_from('<iI', data, 4)) for log_time, data in got['/clock']]
    assert all(log_time == sec * 10 ** 9 + nsec for log_time, (sec, nsec) in clocks)
    assert [c[0] for c in clocks] == sorted(c[0] for c in clocks)


def test_a_port_in_use_is_reported_and_the_twin_runs_on(ctx) -> None:
    from synchro_ros.ros.twin_node import TwinNode
    taken = foxglove.start_server(host='127.0.0.1', port=0, context=foxglove.Context())
    params = [Parameter('foxglove.enabled', value=True),
              Parameter('foxglove.port', value=taken.port)]
    node = TwinNode(context=ctx, namespace='/fxbusy', parameter_overrides=params)
    try:
        node.start()
        t0 = node.state.sim_ns
        assert 'live view failed' in node.live.error and 'in use' in node.live.error
        status = node.live.diagnostic_status()
        assert status.level == status.ERROR and status.name == 'synchro_twin: live view'
        deadline = node.steady.now().nanoseconds + 5_000_000_000
        while node.state.sim_ns - t0 < 100_000_000 and node.steady.now().nanoseconds < deadline:
            threading.Event().wait(0.05)
        assert node.state.sim_ns - t0 >= 100_000_000 and node.failure is None
    finally:
        node.close()
        node.destroy_node()
        taken.stop()


@pytest.mark.parametrize('fake', ['raise ImportError("No module named foxglove")\n',
                                  '"""An unrelated package also named foxglove."""\n'])
def test_enabled_without_the_sdk_is_one_line_and_exit_2(tmp_path, fake: str) -> None:
    (tmp_path / 'foxglove').mkdir()
    (tmp_path / 'foxglove' / '__init__.py').write_text(fake)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(tmp_path)] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]))
    out = subprocess.run([sys.executable, '-m', 'synchro_ros.ros.twin_main', '--ros-args',
                          '-r', '__ns:=/fxmissing', '-p', 'foxglove.enabled:=true'],
                         env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and 'foxglove-sdk' in lines[0] and 'Traceback' not in out.stderr
    assert lines[0].startswith('synchro_twin: ')


def test_disabled_view_leaves_the_publishers_as_they_are(ctx) -> None:
    from synchro_ros.ros.twin_node import TwinNode
    node = TwinNode(context=ctx, namespace='/fxoff')
    try:
        assert not node.live.enabled
        assert type(node.pub_joints).__name__ == 'Publisher'
        array = node.live.with_status(DiagnosticArray())
        assert array.status == []
    finally:
        node.destroy_node()


def test_max_rate_thins_the_stream_and_keeps_latched_topics(ctx) -> None:
    from synchro_ros.ros.twin_node import TwinNode
    params = [Parameter('foxglove.enabled', value=True), Parameter('foxglove.port', value=0),
              Parameter('foxglove.max_rate_hz', value=50.0),
              Parameter('publish_rate_hz', value=500.0)]
    node = TwinNode(context=ctx, namespace='/fxrate', parameter_overrides=params)
    try:
        node.start()
        _, got = asyncio.run(_client(node.live.port, {'/fxrate/joint_states': 12,
                                                      '/fxrate/phase': 1}))
    finally:
        node.close()
        node.destroy_node()
    joints = got['/fxrate/joint_states']
    assert all(cdr.decode_joint_state(data)[1] == list(JOINT_NAMES) for _, data in joints)
    # 500 Hz thinned to at most 50 Hz of wall time (log time: the node's clock). On the
    # limiter's grid, n messages span at least n - 2 gaps; a loaded machine may send fewer.
    log_times = [log_time for log_time, _ in joints]
    rate_hz = (len(log_times) - 1) / ((log_times[-1] - log_times[0]) * 1e-9)
    assert 15.0 <= rate_hz <= 50.0 * 11 / 10 + 0.5, rate_hz
    assert cdr.decode_string(got['/fxrate/phase'][0][1]) == 'neutral'


def test_messages_go_out_in_bursts_in_order_and_none_is_held_back(monkeypatch) -> None:
    """Bursts of at most BURST_S or BURST_MESSAGES; a latched message, the tick and stop flush."""
    from synchro_ros.ros import live_view as lv

    class Channel:
        def __init__(self, topic: str, out: list) -> None:
            self.base, self._topic, self._out = self, topic, out

        def has_sinks(self) -> bool:
            return True

        def log(self, data: bytes, log_time_ns: int, sink: object) -> None:
            self._out.append((self._topic, data, log_time_ns))

    class Server:
        def stop(self) -> None:
            pass

    class State:
        values = {'foxglove.enabled': False, 'foxglove.host': '127.0.0.1', 'foxglove.port': 0,
                  'foxglove.max_rate_hz': 0.0}
        clock = iter(range(10 ** 6))

        def log_clock(self) -> int:
            return next(self.clock)

    now = [100.0]
    monkeypatch.setattr(lv.time, 'monotonic', lambda: now[0])
    view, out = lv.LiveView(None, State()), []
    view._channels = {'/j': Channel('/j', out), '/p': Channel('/p', out)}
    view._latched, view._server = {'/p'}, Server()
    for i in range(lv.BURST_MESSAGES - 1):
        view.send('/j', b'j%d' % i)
    assert out == []                                  # waiting for its burst
    view.send('/j', b'full')
    assert [d for _, d, _ in out][-2:] == [b'j14', b'full'] and len(out) == lv.BURST_MESSAGES
    view.send('/j', b'a')
    now[0] += lv.BURST_S / 2
    view.flush_due()
    assert len(out) == lv.BURST_MESSAGES              # not due yet
    view.send('/p', b'phase')                         # latched: the burst goes at once
    assert [d for _, d, _ in out[-2:]] == [b'a', b'phase']
    view.send('/j', b'b')
    now[0] += lv.BURST_S
    view.flush_due()                                  # the tick: the oldest is due
    assert out[-1][1] == b'b'
    view.send('/j', b'c')
    view.stop()                                       # stop sends what waits
    assert out[-1][1] == b'c' and view.sent == len(out)
    assert [t for _, _, t in out] == sorted(t for _, _, t in out)   # log times in order
