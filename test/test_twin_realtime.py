"""
synchro_twin under parameters that ask more than the machine can do, and hostile time.

The twin in a subprocess (as in test_twin_graph), probed from this process.
"""

import os
import pathlib
import signal
import threading
import time

from builtin_interfaces.msg import Time
from mcap.reader import make_reader
import pytest
from rosgraph_msgs.msg import Clock
from std_srvs.srv import SetBool
from synchro_ros.ros import twin_core as core
from synchro_ros.ros import twin_guard
from test_twin_graph import DISCOVERY_S, Probe, start_twin, stop_twin


def test_catch_up_is_capped_in_simulated_time_whatever_the_factor() -> None:
    s = core.RealTimeScheduler(0.0005, 100.0)   # 2 kHz at factor 100
    assert s.max_steps == 200                   # 0.1 s simulated, not 0.1 s x 100
    s.start(0.0)
    assert s.due(1.0) == 200                    # a 1 s stall: 100 s simulated were due
    assert s.dropped_steps == 200_000 - 200
    # A tick is due factor steps (one wall period): the cap never forbids the factor.
    assert core.RealTimeScheduler(0.002, 100.0).max_steps == 100


def test_steps_given_back_are_due_again() -> None:
    s = core.RealTimeScheduler(0.001, 1.0)
    s.start(0.0)
    assert s.due(0.0051) == 5
    s.give_back(3)                              # the tick's budget ran out after 2
    assert s.due(0.0055) == 3 and s.dropped_steps == 0


def test_the_holder_hands_the_lock_to_a_waiter_between_steps() -> None:
    lock, stop, waits = twin_guard.HandOffLock(), threading.Event(), []

    def stepping() -> None:
        with lock:
            while not stop.is_set():
                end = time.monotonic() + 1e-4
                while time.monotonic() < end:   # a 0.1 ms model step, GIL held
                    pass
                lock.hand_off()

    thread = threading.Thread(target=stepping)
    thread.start()
    try:
        for _ in range(20):
            time.sleep(0.01)
            t0 = time.monotonic()
            with lock:
                waits.append(time.monotonic() - t0)
    finally:
        stop.set()
        thread.join()
    # A plain lock would stay with the stepping thread for the whole loop.
    assert max(waits) < 0.1, waits


def test_sane_clock_ignores_steps_back_and_jumps_and_follows_the_rest() -> None:
    raw, steady = [0], [0]
    clock = twin_guard.SaneClock(lambda: raw[0], max_jump_ns=10_000_000_000,
                                 steady_ns=lambda: steady[0])
    readings = []
    for r, s in ((0, 0), (2**31 * 10**9, 1000), (0, 2000), (1000, 3000),   # jump, back
                 (30 * 10**9, 30 * 10**9),      # 30 s later on the steady clock too: no jump
                 (31 * 10**9, 30 * 10**9)):     # 1 s forward, none steady: under the bound
        raw[0], steady[0] = r, s
        readings.append(clock())
    assert readings == [0, 0, 0, 1000, 30 * 10**9, 31 * 10**9]
    assert clock.jumps_ignored == 2


def timed_call(probe: Probe, name: str, request) -> tuple:
    """Call a twin service once discovered; return (response, seconds to the answer)."""
    client = probe.node.create_client(SetBool, f'{probe.ns}/synchro_twin/{name}')
    assert client.wait_for_service(timeout_sec=DISCOVERY_S)
    t0 = time.monotonic()
    future = client.call_async(request)
    probe.executor.spin_until_future_complete(future, timeout_sec=30.0)
    return future.result(), time.monotonic() - t0


def sigterm_seconds(proc) -> float:
    """SIGTERM the twin; return the seconds until it exited (at most 30)."""
    t0 = time.monotonic()
    os.killpg(proc.pid, signal.SIGTERM)
    proc.wait(timeout=30)
    return time.monotonic() - t0


@pytest.mark.parametrize('params, behind', [
    # The reproducer of issue 11: 50 model steps of 10 us per 0.5 ms publish period at
    # factor 100 ask ~100x what a core can step. Before the wall-time budget each tick
    # held the lock for up to 10 s: services timed out at 30 s, /diagnostics was silent
    # for > 15 s and SIGTERM took 46-80 s (23.6 s in one run here).
    (('real_time_factor:=100.0', 'publish_rate_hz:=2000.0', 'physics.max_step_s:=0.00001'),
     True),
    # One publish step of 100 000 model steps (1-2 s of CPU): the lock is handed off
    # inside it, and a stop cuts it short.
    (('real_time_factor:=100.0', 'publish_rate_hz:=1.0', 'physics.max_step_s:=0.00001'),
     False),
], ids=['2kHz', '1Hz'])
def test_expensive_steps_at_factor_100_leave_services_diagnostics_and_stop(
        params: tuple, behind: bool) -> None:
    proc = start_twin('/trt1', *params)
    probe = Probe('/trt1')
    try:
        probe.wait_ready()
        for data in (True, False):
            response, answer_s = timed_call(probe, 'pause', SetBool.Request(data=data))
            assert response is not None and response.success, answer_s
            assert answer_s < 3.0, f'~/pause answered in {answer_s:.2f} s'
        seen = len(probe.diagnostics)
        t0 = time.monotonic()
        assert probe.spin_until(lambda: len(probe.diagnostics) >= seen + 2, 6.0), \
            f'{len(probe.diagnostics) - seen} /diagnostics in {time.monotonic() - t0:.1f} s'
        diag = probe.diag()
        if behind:      # it could not keep up, and says so
            assert int(diag['dropped_steps']) > 0, diag
            assert float(diag['real_time_factor_achieved']) < 100.0, diag
        stop_s = sigterm_seconds(proc)
        assert proc.returncode == 0, stop_twin(proc)
        print(f'~/pause answered in {answer_s:.3f} s; SIGTERM to exit {stop_s:.3f} s; '
              f'dropped_steps {diag["dropped_steps"]}, achieved factor '
              f'{diag["real_time_factor_achieved"]}')
        assert stop_s <= 2.0, f'SIGTERM took {stop_s:.2f} s'
    finally:
        probe.close()
        print(stop_twin(proc))


def test_a_peer_clock_jumping_back_and_forth_never_reaches_session_log_times(
        tmp_path: pathlib.Path) -> None:
    # The reproducer of issue 11 (a peer drives the twin's use_sim_time clock between 0
    # and 2^31 s) with use_sim_time set at start: the twin may refuse the run-time
    # change, and the filter must hold either way. Before it the session spanned 68 years.
    proc = start_twin('/trt2', 'use_sim_time:=true', 'recording.enabled:=true',
                      f'recording.directory:={tmp_path}', 'publish_rate_hz:=100')
    probe = Probe('/trt2')
    clock = probe.node.create_publisher(Clock, '/clock', 10)
    try:
        probe.wait_ready()
        for k in range(300):                # 3 s at 100 Hz, each message a 2^31 s jump
            sec = 2**31 - 1 if k % 2 else 0
            clock.publish(Clock(clock=Time(sec=sec)))
            probe.spin_for(0.01)
        assert probe.spin_until(lambda: int(probe.diag()['clock_jumps_ignored']) > 100, 3.0), \
            probe.diag()
    finally:
        probe.close()
        out = stop_twin(proc)
    assert proc.returncode == 0, out
    files = sorted(tmp_path.glob('*.mcap'))
    assert files, out
    log_times = []
    for path in files:
        with open(path, 'rb') as stream:
            log_times += [m.log_time for _, _, m in
                          make_reader(stream).iter_messages(log_time_order=False)]
    assert len(log_times) > 100
    span_s = (max(log_times) - min(log_times)) * 1e-9
    assert span_s < 60.0, f'session log times span {span_s:.0f} s'
    assert log_times == sorted(log_times)       # in file order too: never backwards
