"""
synchro_plot: the shift diagram's data and axes, from CSV, a run and an MCAP session.

The MCAP session is built like the twin writes one (joint order, efforts, topics of
docs/interfaces.md) with rosbags as the independent serializer; our CDR decoding is
checked against it. Also: the Foxglove layout file and a missing matplotlib.
"""

import csv
import json
import os
from pathlib import Path
import sys

import numpy as np
import pytest
from synchro_ros.cli import plot as plot_cli
from synchro_ros.cli import sim
from synchro_ros.errors import ConfigError
from synchro_ros.io.config import load_preset
from synchro_ros.model import FORCE_NAMES, PHASE_NAMES, simulate, StepProfile
from synchro_ros.plotting import diagram, pyplot, session_series

REPO_ROOT = Path(__file__).resolve().parents[1]
LAYOUT = REPO_ROOT / 'foxglove' / 'synchro_twin_layout.json'
LABELS = [label for label, _ in diagram.PANELS]


@pytest.fixture(autouse=True)
def _ament_prefix(monkeypatch):
    monkeypatch.setenv('AMENT_PREFIX_PATH', os.environ.get('AMENT_PREFIX_PATH', sys.prefix))


@pytest.fixture(scope='module')
def shift_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp('plot') / 'shift.csv'
    assert sim.main(['--mesh-angle', '0.05', '--csv', str(path), '--json']) == 0
    return path


def _lines(ax):
    return {line.get_label(): line for line in ax.get_lines()}


def test_csv_diagram_axes_and_data(shift_csv, capsys):
    out = shift_csv.with_suffix('.png')
    assert plot_cli.main([str(shift_csv), '--out', str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    assert out.stat().st_size > 20_000
    rows = list(csv.DictReader(shift_csv.open()))
    col = {k: np.array([float(r[k]) for r in rows]) for k in rows[0] if k != 'phase'}
    fig = diagram.draw(diagram.from_csv(str(shift_csv)))
    axes = fig.axes
    assert [ax.get_ylabel() for ax in axes] == LABELS
    assert axes[-1].get_xlabel() == 'time [s]'
    sleeve = axes[0].get_lines()[0]
    np.testing.assert_allclose(sleeve.get_xdata(), col['time_s'])
    np.testing.assert_allclose(sleeve.get_ydata(), col['sleeve_position_m'] * 1e3)
    forces = _lines(axes[1])
    np.testing.assert_allclose(forces['sleeve force'].get_ydata(), col['sleeve_force_n'])
    np.testing.assert_allclose(forces['knob force'].get_ydata(), col['knob_force_n'])
    speeds = _lines(axes[2])
    np.testing.assert_allclose(speeds['clutch gear'].get_ydata(),
                               col['clutch_gear_speed_rad_s'])
    np.testing.assert_allclose(speeds['output'].get_ydata(), col['output_speed_rad_s'])
    np.testing.assert_allclose(speeds['Δω'].get_ydata(),
                               col['clutch_gear_speed_rad_s'] - col['output_speed_rad_s'])
    np.testing.assert_allclose(axes[3].get_lines()[0].get_ydata(), col['cone_torque_nm'])
    np.testing.assert_allclose(axes[4].get_lines()[0].get_ydata(), col['ring_temperature_k'])
    # Phases shaded: one span per phase, in order, labelled with their numbers on top.
    names = [p for p, _, _ in diagram.from_csv(str(shift_csv)).phases]
    assert names == list(PHASE_NAMES[:10])
    assert len(axes[0].patches) == 10
    assert [t.get_text() for t in axes[0].texts] == [str(i) for i in range(10)]
    pyplot().close(fig)


def test_single_shift_plot_has_report_figures_in_the_title(tmp_path, capsys):
    out = tmp_path / 'one.png'
    assert sim.main(['--mesh-angle', '0.05', '--plot', str(out), '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    assert out.stat().st_size > 20_000
    pr = load_preset('passenger_car')
    res = simulate(pr.params, StepProfile(pr.knob_force_n), pr.initial, 0.05)
    data = diagram.from_result(res, 'passenger_car')
    assert f'sync {report["sync_time_s"] * 1e3:.3g} ms' in data.title
    assert 'engaged' in data.title and 'flank_forward' in data.title
    np.testing.assert_allclose(data.series['cone_torque_nm'], res.forces['cone_torque_nm'])


def _session(tmp_path, prefix=''):
    """Write a session of one simulated shift the way the twin publishes it."""
    rosbags = pytest.importorskip('rosbags.typesys')
    from synchro_ros.io.session_writer import SessionWriter, WriterConfig
    from synchro_ros.io.twin_session import JOINT_NAMES, joint_arrays, report_items
    store = rosbags.get_typestore(rosbags.Stores.ROS2_JAZZY)
    t = store.types
    pr = load_preset('passenger_car')
    res = simulate(pr.params, StepProfile(pr.knob_force_n), pr.initial, 0.05)
    topics = {'joint_states': 'sensor_msgs/msg/JointState', 'phase': 'std_msgs/msg/String',
              'shift_force': 'std_msgs/msg/Float64',
              'shift_report': 'diagnostic_msgs/msg/DiagnosticStatus'}
    t0_ns = 5_000_000_000

    def put(writer, topic, msg, time_s):
        writer.add_message(f'{prefix}/{topic}',
                           bytes(store.serialize_cdr(msg, topics[topic])),
                           t0_ns + int(round(time_s * 1e9)))
    cfg = WriterConfig(directory=tmp_path, compression='none', fsync=False)
    with SessionWriter(cfg, name='twin') as writer:
        for topic, type_name in topics.items():
            writer.add_topic(f'{prefix}/{topic}', type_name)
        put(writer, 'phase', t['std_msgs/msg/String'](data='neutral'), 0.0)
        put(writer, 'shift_force', t['std_msgs/msg/Float64'](data=pr.knob_force_n), 0.0)
        events = list(res.events)
        state = np.column_stack([res.states[k] for k in res.states])
        for i, time_s in enumerate(res.time_s):
            while events and events[0].time_s <= time_s:
                put(writer, 'phase', t['std_msgs/msg/String'](
                    data=events.pop(0).to_phase.public_name), time_s)
            pos, vel, eff = joint_arrays(state[i], {k: res.forces[k][i] for k in FORCE_NAMES})
            sec, nsec = divmod(int(round((100.0 + time_s) * 1e9)), 1_000_000_000)
            header = t['std_msgs/msg/Header'](
                stamp=t['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec), frame_id='')
            put(writer, 'joint_states', t['sensor_msgs/msg/JointState'](
                header=header, name=list(JOINT_NAMES), position=np.array(pos),
                velocity=np.array(vel), effort=np.array(eff)), time_s)
        end_s = res.report['shift_start_s'] + res.report['phase_start_s.engaged']
        kv = t['diagnostic_msgs/msg/KeyValue']
        put(writer, 'shift_report', t['diagnostic_msgs/msg/DiagnosticStatus'](
            level=0, name='shift', message='engaged', hardware_id='twin',
            values=[kv(key=k, value=v) for k, v in report_items(res.report)]), end_s)
    return writer.path, res


def test_session_diagram_matches_the_simulation(tmp_path):
    path, res = _session(tmp_path, '/sync12')
    data = session_series.from_session(str(path))
    end = res.report['shift_start_s'] + res.report['phase_start_s.engaged'] + \
        session_series.SETTLE_S
    keep = res.time_s <= end + 1e-9
    np.testing.assert_allclose(data.time_s, res.time_s[keep], atol=2e-9)
    np.testing.assert_allclose(data.series['sleeve_position_mm'],
                               res.states['sleeve_position_m'][keep] * 1e3)
    np.testing.assert_allclose(data.series['sleeve_force_n'],
                               res.forces['sleeve_force_n'][keep])
    np.testing.assert_allclose(data.series['clutch_gear_speed_rad_s'],
                               res.states['clutch_gear_speed_rad_s'][keep])
    np.testing.assert_allclose(data.series['output_speed_rad_s'],
                               res.states['output_speed_rad_s'][keep])
    np.testing.assert_allclose(data.series['cone_torque_nm'],
                               res.forces['cone_torque_nm'][keep])
    assert np.all(data.series['knob_force_n'] == 70.0)
    assert np.isnan(data.series['ring_temperature_k']).all()
    assert [p for p, _, _ in data.phases] == list(PHASE_NAMES[:10])
    assert data.report['sync_time_s'] == pytest.approx(res.report['sync_time_s'])
    assert 'shift 1: engaged' in data.title and 'sync' in data.title
    out = tmp_path / 'session.png'
    assert plot_cli.main([str(path), '--out', str(out), '--namespace', 'sync12']) == 0
    fig = diagram.draw(data)
    assert [ax.get_ylabel() for ax in fig.axes] == LABELS
    assert fig.axes[4].texts[0].get_text() == 'not in this source'
    pyplot().close(fig)


def test_session_errors_are_one_line(tmp_path, capsys):
    path, _ = _session(tmp_path)
    for args, needle in (([str(path), '--shift', '2'], 'holds 1 shift(s)'),
                         ([str(path), '--namespace', 'other'], 'no messages on '
                          '/other/joint_states'),
                         ([str(tmp_path / 'missing.mcap')], 'is not a readable file'),
                         ([str(REPO_ROOT / 'setup.py')], 'is not an MCAP file')):
        assert plot_cli.main(args) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0], err


def test_missing_matplotlib_is_one_clear_line(shift_csv, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, 'matplotlib', None)
    with pytest.raises(ConfigError, match='matplotlib is not installed'):
        pyplot()
    assert plot_cli.main([str(shift_csv), '--out', str(shift_csv) + '.png']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ['synchro_plot: error: ' + diagram.pyplot.__globals__['MISSING']]


def test_model_import_does_not_need_matplotlib():
    import subprocess
    code = ('import sys; import synchro_ros.studies.batch_runs, synchro_ros.cli.sim; '
            'print("matplotlib" in sys.modules)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    assert out.stdout.strip() == 'False', out.stderr


def test_offline_session_diagram_has_the_resimulated_ring_temperature(tmp_path):
    path = tmp_path / 'run.mcap'
    assert sim.main(['--mesh-angle', '0.05', '--mcap', str(path), '--json']) == 0
    pr = load_preset('passenger_car')
    res = simulate(pr.params, StepProfile(pr.knob_force_n), pr.initial, 0.05)
    data = session_series.from_session(str(path))
    temperature = data.series['ring_temperature_k']
    assert np.isfinite(temperature).all()
    n = len(temperature)
    # The session starts at t = 0 like the run: the re-simulated temperature is the run's.
    np.testing.assert_allclose(temperature, res.states['ring_temperature_k'][:n], rtol=1e-12)
    assert data.series['knob_force_n'][-1] == pr.knob_force_n
    assert any('re-simulating' in note for note in data.notes)
