"""
Gearbox sessions without a graph: re-simulation, plotting, the live node's pure parts.

The shift actuator and the request checks of ``synchro_gearbox`` (refusals and their
counts), the session records (each one refused when damaged), the re-simulation of a
``synchro_sim gearbox --mcap`` session (bit-exact; a what-if ``--set`` moves it) and
``synchro_plot`` of a gearbox session.
"""

import math
import subprocess
import sys
import types

import pytest
from synchro_ros.errors import SessionFileError
from synchro_ros.io import cdr, gearbox_twin_session as gs
from synchro_ros.io.gearbox_config import load_gearbox_preset
from synchro_ros.io.gearbox_resimulate import is_gearbox_session, resimulate_gearbox
from synchro_ros.io.gearbox_session import write_gearbox_run
from synchro_ros.model.gearbox import Gearbox, GearboxInputs
from synchro_ros.model.gearbox_actuator import ActuatorParams, ShiftActuator
from synchro_ros.model.gearbox_runner import run_shifts, ShiftPlan
from synchro_ros.ros.gearbox_requests import GearboxRequests
from synchro_ros.ros.gearbox_twin_params import actuator_params, check_value, GEARBOX_PARAMS


@pytest.fixture(scope='module')
def car():
    return load_gearbox_preset('passenger_car_6speed')


@pytest.fixture(scope='module')
def offline_session(car, tmp_path_factory):
    plan = ShiftPlan()
    run = run_shifts(car.params, [(1, 2), (2, 3)], 40.0, plan, seed=3, record=True)
    path = tmp_path_factory.mktemp('gbs') / 'offline.mcap'
    return write_gearbox_run(path, run, car.params, 40.0, plan, 3, None)


def _drive(box, actuator, steps=3000):
    reports = []
    for _ in range(steps):
        force, select, clutch = actuator.inputs(box)
        result = box.step(1e-3, GearboxInputs(force, select, clutch))
        reports += result.reports
        for outcome, to_gear in actuator.advance(box, result.reports):
            report = box.close_shift(outcome)
            if report is not None:
                report['to_gear'] = to_gear
                reports.append(report)
        if not actuator.busy:
            break
    return reports


def test_actuator_shifts_up_across_the_gate_and_to_neutral(car):
    box = Gearbox(car.params, 40.0, gear=2)
    act = ShiftActuator()
    act.request(box, 3)                      # 2 -> 3: across the gate, 1/2 to 3/4
    (report,) = _drive(box, act)
    assert (box.gear_label, report['outcome'], report['synchronizer']) == \
        ('3', 'engaged', '3/4')
    assert report['select_time_s'] > 0 and report['pull_out_time_s'] > 0
    act.request(box, None)
    (report,) = _drive(box, act)
    assert box.gear_label == 'N' and report['outcome'] == 'neutral'
    assert report['to_gear'] is None and report['from_gear'] == 3


def test_actuator_with_the_clutch_left_closed_reports_a_blocked_pull_out(car):
    box = Gearbox(car.params, 40.0, gear=2)
    act = ShiftActuator(ActuatorParams(operates_clutch=False, timeout_s=0.3))
    act.request(box, 3)
    reports = []
    for _ in range(600):
        force, select, _ = act.inputs(box)
        result = box.step(1e-3, GearboxInputs(force, select, 1.0, 30.0))
        for outcome, to_gear in act.advance(box, result.reports):
            reports.append(box.close_shift(outcome))
    # The driving engine either holds the dogs (pull-out blocked) or, pulled out, keeps
    # the input side from synchronizing: the shift fails, reported once.
    assert [r['outcome'] for r in reports] in (['pull_out_blocked'], ['sync_timeout'])
    assert box.gear_label != '3'


def test_requests_refused_with_a_reason_and_counted(car):
    box, act, req = Gearbox(car.params, 40.0, gear=1), ShiftActuator(), GearboxRequests(500.0)
    assert req.gear('9', box, act) == ("gear_request refused: '9' is not a gear (N, 1 ... 6)",
                                       False)
    assert not req.gear('1', box, act)[1]
    assert req.gear(' 2 ', box, act) == ('shifting 1 -> 2', True)
    assert not req.gear('3', box, act)[1]
    assert req.lever(math.nan, 0.0, 0.0, 0.0) and req.lever(0.0, 501.0, 0.0, 0.0)
    assert req.lever(10.0, -20.0, 0.0, 1.0) is None and req.current_lever(1.2) == (10.0, -20.0)
    assert req.current_lever(1.6) == (0.0, 0.0) and req.lever_timeouts == 1
    assert req.clutch_pedal(-0.1) and req.clutch_pedal(math.inf)
    assert req.clutch_pedal(0.25) is None and req.clutch == 0.25
    assert req.rejected == {'unknown_gear': 1, 'while_shifting': 1, 'already_in_gear': 1,
                            'model_failed': 0, 'non_finite': 2, 'out_of_range': 2}
    assert req.received == 10 and req.rejected_total == 7


def test_a_sleeve_left_off_neutral_is_taken_over_unless_a_hand_is_on_the_knob(car):
    stray = types.SimpleNamespace(p=car.params, status='running', gear_label='shifting',
                                  phase='engaging', t=0.0, gear=None)
    req, act = GearboxRequests(), ShiftActuator()
    assert req.lever(30.0, 0.0, 0.0, 0.0) is None
    assert req.gear('2', stray, act) == ('gear_request 2 refused: a shift is under way '
                                         '(engaging)', False)
    assert req.lever(0.0, 0.0, 0.0, 0.1) is None
    assert req.gear('2', stray, act) == ('shifting shifting -> 2', True) and act.busy


def test_a_timed_out_synchronization_pulls_the_sleeve_back(car):
    box = Gearbox(car.params, 40.0, gear=2)
    act = ShiftActuator(ActuatorParams(operates_clutch=False, timeout_s=0.3))
    act.request(box, 3)
    stages = []
    for _ in range(400):
        force, select, _ = act.inputs(box)
        result = box.step(1e-3, GearboxInputs(force, select, 1.0, 30.0))
        for outcome, _ in act.advance(box, result.reports):
            box.close_shift(outcome)
        if not stages or stages[-1] != (act.stage, box.phase):
            stages.append((act.stage, box.phase))
    # Pulled out off throttle, the engine keeps the input side from synchronizing: at the
    # timeout the actuator pulls the sleeve back to neutral before it lets go.
    assert ('push', 'engaging') in stages and ('back', 'engaging') in stages
    assert stages.index(('back', 'engaging')) + 1 == stages.index(('release', 'neutral'))


@pytest.mark.parametrize('name,value', [
    ('publish_rate_hz', 0.5), ('publish_rate_hz', math.nan), ('real_time_factor', 0.001),
    ('initial.output_speed_rad_s', -1.0), ('mesh_angle_rad', math.inf),
    ('actuator.shift_force_n', 5000.0), ('actuator.timeout_s', math.inf),
    ('recording.compression', 'gzip'),
    ('gearbox.preset', ''), ('recording.topics', ['']), ('seed', -1)])
def test_bad_parameters_named_with_their_range(name, value):
    reason = check_value(name, value)
    assert reason and reason.startswith(name)
    assert check_value(name, next(p.default for p in GEARBOX_PARAMS if p.name == name)) is None


def test_actuator_defaults_to_the_preset_shift_plan():
    values = {p.name: p.default for p in GEARBOX_PARAMS}
    truck = load_gearbox_preset('heavy_truck_gearbox')
    params = actuator_params(values, truck.plan)
    assert (params.shift_force_n, params.timeout_s) == (truck.plan['knob_force_n'],
                                                        truck.plan['max_shift_s'])
    values['actuator.shift_force_n'] = 90.0
    assert actuator_params(values, truck.plan).shift_force_n == 90.0
    assert actuator_params(values, {}).select_force_n == ActuatorParams().select_force_n


def test_session_records_refused_when_damaged(car):
    good = gs.encode_config(car.params, 'car', 2, 40.0, 1, None, 0.0)
    assert gs.decode_config(good)['params'] == car.params
    for bad in (cdr.encode_string('{'), cdr.encode_string('[]'),
                good.replace(b'"gear": 2', b'"gear": 9'),
                good.replace(b'"seed": 1', b'"seed": -1')):
        with pytest.raises(SessionFileError):
            gs.decode_config(bad)
    assert gs.decode_command(gs.encode_command((0.0, 1e-3, 1, 2, 0.5, 0))) == \
        (0.0, 1e-3, 1.0, 2.0, 0.5, 0.0)
    for values in ((0.0, 1e-3, 1, 2, 1.5, 0), (0.0, 2.0, 0, 0, 0, 0),
                   (0.0, 1e-3, math.nan, 0, 0, 0), (0.0,), (0.0, 1e-3, -1e300, 0, 0, 0),
                   (0.0, 1e-3, 0, gs.MAX_COMMAND_FORCE_N * 1.01, 0, 0)):
        with pytest.raises(SessionFileError):
            gs.decode_command(gs.encode_command(values))
    assert gs.decode_close(gs.encode_close(1.5, 'neutral', None)) == (1.5, 'neutral', None)
    with pytest.raises(SessionFileError):
        gs.decode_close(cdr.encode_string('{"t_s": 1, "outcome": 3}'))


def test_offline_gearbox_session_resimulates_exactly(offline_session):
    assert is_gearbox_session(offline_session)
    result = resimulate_gearbox(offline_session)
    assert result.reports_compared == 2 and not result.report_mismatches
    assert result.steps > 300 and max(s.max_abs for s in result.signals.values()) == 0.0
    what_if = resimulate_gearbox(offline_session,
                                 {'model.cone.friction_coefficient': '0.05'})
    assert what_if.failures(1e-6, 1e-9)


def test_synchro_replay_resimulate_and_plot_of_a_gearbox_session(offline_session, tmp_path):
    out = subprocess.run([sys.executable, '-m', 'synchro_ros.ros.replay_node',
                          str(offline_session), '--resimulate'], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0 and 'PASS' in out.stdout, out.stdout + out.stderr
    png = tmp_path / 'seq.png'
    out = subprocess.run([sys.executable, '-m', 'synchro_ros.cli.plot', str(offline_session),
                          '--out', str(png)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert png.stat().st_size > 10_000
