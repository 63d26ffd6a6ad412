"""
The pure parts of shadow mode and the health ledger, without a ROS graph.

A "plant" here is the model stepped at 1 ms with hidden parameters and white noise on
what it reports; the shadow follows that stream sample by sample.
"""

import json
import math
import os

import numpy as np
import pytest
from synchro_ros.errors import ConfigError
from synchro_ros.io import cdr, health
from synchro_ros.io.config import load_preset
from synchro_ros.io.measured_joints import MeasuredJoints, parse_mapping
from synchro_ros.model import Command, InitialState, simulate, StepProfile, Synchronizer
from synchro_ros.model.derived import Derived
from synchro_ros.model.shadow import ShadowConfig, ShadowFollower, watch_limits
from synchro_ros.model.shadow_estimate import shift_figures, Trace
from synchro_ros.model.shift_watch import ShiftWatch

PRESET = load_preset('passenger_car')
NAMES = ['clutch_gear', 'synchro_ring', 'sleeve', 'output_shaft', 'driveline']


def params(**changes):
    return PRESET.params.from_mapping({f'model.{k}': v for k, v in changes.items()},
                                      base=PRESET.params)


def plant_stream(p, initial, t0, rng, noise=(0.2, 1e-5, 3.0), force=70.0, knobs=None):
    """
    Return (samples, report, end time) of one shift: 0.1 s in neutral, then ``force``.

    ``knobs``, a list, gets the knob force of each sample.
    """
    sync = Synchronizer(p, initial, 0.05)
    out, t, report, after = [], t0, None, 0
    while after < 50:
        knob = 0.0 if t - t0 < 0.1 else force
        if knobs is not None:
            knobs.append(knob)
        res = sync.step(1e-3, Command(knob))
        t += 1e-3
        y, f = res.state, res.forces
        out.append((t, y[1] + rng.normal(0, noise[0]), y[10] + rng.normal(0, noise[0]),
                    y[5] + rng.normal(0, noise[1]), f['sleeve_force_n'] + rng.normal(0, noise[2]),
                    f['cone_torque_nm'] + rng.normal(0, noise[2])))
        report = report or (res.reports[0] if res.reports else None)
        after += report is not None
    return out, report, t


def follow(follower, plant, shifts, rng, t0=0.0):
    comparisons, t = [], t0
    for k in range(shifts):
        stream, _, t = plant_stream(plant, InitialState(300.0 + 10 * k, 210.0), t, rng)
        for s in stream:
            step = follower.offer(s, s[4])
            if step.comparison:
                comparisons.append(step.comparison)
    return comparisons, t


def test_figures_of_a_model_trace_match_its_report() -> None:
    r = simulate(PRESET.params, StepProfile(70.0), initial=PRESET.initial, mesh_angle_rad=0.05)
    s, f = r.states, r.forces
    d = Derived(PRESET.params)
    slip0 = PRESET.initial.input_speed_rad_s - PRESET.initial.output_speed_rad_s
    args = (r.time_s, s['clutch_gear_speed_rad_s'], s['output_speed_rad_s'],
            s['sleeve_position_m'], f['sleeve_force_n'])
    torque = shift_figures(Trace(*args, f['cone_torque_nm']), slip0, d)
    decel = shift_figures(Trace(*args), slip0, d)
    assert torque.friction_coefficient == pytest.approx(0.10, rel=1e-6)
    assert torque.friction_source == 'cone_torque'
    assert decel.friction_coefficient == pytest.approx(0.10, rel=0.03)
    assert torque.sync_time_s == pytest.approx(r.report['sync_time_s'], rel=0.02)
    assert torque.delta_omega_at_sync_start_rad_s == pytest.approx(
        r.report['delta_omega_at_sync_start_rad_s'], rel=0.01)
    assert shift_figures(Trace(*args), 0.5, d).sync_time_s is None   # no slip to speak of


def test_shadow_estimates_a_hidden_friction_and_warns_when_it_drops() -> None:
    rng = np.random.default_rng(3)
    plant = params(**{'cone.friction_coefficient': 0.093, 'input.drag_coulomb_nm': 0.3})
    follower = ShadowFollower(PRESET.params, lambda p, i: Synchronizer(p, i, 0.05),
                              ShadowConfig(min_friction_coefficient=0.085))
    comparisons, t = follow(follower, plant, 5, rng)
    assert [c['outcome'] for c in comparisons] == ['engaged'] * 5
    assert all(c['in_band'] for c in comparisons), [c['problems'] for c in comparisons]
    assert abs(follower.trend()['mean'] / 0.093 - 1.0) < 0.05
    assert all(abs(c['sync_time_residual_rel']) < 0.1 for c in comparisons)
    worn = params(**{'cone.friction_coefficient': 0.093 * 0.8, 'input.drag_coulomb_nm': 0.3})
    comparisons, _ = follow(follower, worn, 1, rng, t)
    assert not comparisons[0]['in_band'] and 'below 0.085' in comparisons[0]['problems']
    assert follower.followed == 6 and follower.trend()['slope_per_shift'] < 0.0


def test_watch_ignores_a_force_spike_and_loses_a_shift_at_a_gap() -> None:
    watch = ShiftWatch(watch_limits(PRESET.params))
    quiet = [(k * 1e-3, 300.0, 210.0, 0.0, 0.0, 0.0) for k in range(30)]
    for s in quiet:
        assert watch.offer(s) == (None, None)
    t = quiet[-1][0]
    starts = [watch.offer((t + k * 1e-3, 300.0, 210.0, 0.0, 50.0, 0.0))[0]
              for k in range(1, 4)]
    assert starts[-1] is not None and starts[-1].gear_speed_rad_s == pytest.approx(300.0)
    ends = [watch.offer((t + k * 1e-3, 300.0, 210.0, 0.0, 0.0, 0.0))[1]
            for k in range(4, 40)]
    assert 'false_start' in ends and watch.false_starts == 1
    t += 0.05
    for k in range(1, 5):    # a real start, then a gap of 1 s: lost
        watch.offer((t + k * 1e-3, 300.0, 210.0, 1e-3, 50.0, 0.0))
    assert watch.offer((t + 1.0, 300.0, 210.0, 1e-3, 50.0, 0.0))[1] == 'lost'


def test_measured_joint_states_are_validated() -> None:
    joints = MeasuredJoints(parse_mapping(['sleeve=fork']))
    names = ['clutch_gear', 'synchro_ring', 'fork', 'output_shaft', 'driveline']
    good = cdr.encode_joint_state(2_000_000, names, [0, 0, 1e-3, 0, 0], [300, 0, 0, 210, 0],
                                  [-20, 20, 500, 0, 0])
    assert joints.take(good) == (0.002, 300.0, 210.0, 1e-3, 500.0, -20.0)
    bad = [b'\x00\x01\x00\x00\x05',
           cdr.encode_joint_state(3_000_000, names, [0] * 5, [math.nan] * 5, [0] * 5),
           cdr.encode_joint_state(3_000_000, names, [0] * 3, [0] * 5, [0] * 5),
           cdr.encode_joint_state(3_000_000, NAMES, [0] * 5, [0] * 5, [0] * 5),
           cdr.encode_joint_state(3_000_000, names, [0] * 5, [1e4] * 5, [0] * 5),
           good]
    assert all(joints.take(b) is None for b in bad)
    assert joints.refused == {'malformed': 1, 'non_finite': 1, 'joints': 2,
                              'out_of_range': 1, 'time_backwards': 1}
    with pytest.raises(ConfigError):
        parse_mapping(['ring=x'])


def test_ledger_round_trip_missing_and_corrupt_files(tmp_path) -> None:
    path = str(tmp_path / 'ring.json')
    ledger, note = health.load(path, '/a/synchro_twin')
    assert ledger.shifts == 0 and 'does not exist' in note
    for outcome, work in (('engaged', 40.0), ('clash', 10.0), ('aborted', 0.0)):
        ledger.note({'outcome': outcome, 'cone_friction_work_j': work,
                     'specific_friction_work_j_mm2': work / 2000.0}, 360.0 + work)
    health.save(path, ledger)
    again, note = health.load(path, '/a/synchro_twin')
    assert note is None and again == ledger
    assert (again.shifts, again.engaged, again.clashes, again.aborted) == (3, 1, 1, 1)
    assert again.cumulative_friction_work_j == 50.0 and again.peak_ring_temperature_k == 400.0
    assert os.listdir(tmp_path) == ['ring.json']           # no temporary file left
    doc = json.loads(open(path).read())
    for broken in ('{', '[]', json.dumps({**doc, 'shifts': -1}),
                   json.dumps({**doc, 'version': 2}), json.dumps({**doc, 'ring': '/b'}),
                   json.dumps({**doc, 'peak_ring_temperature_k': 'hot'})):
        with open(path, 'w') as f:
            f.write(broken)
        fresh, note = health.load(path, '/a/synchro_twin')
        assert fresh.shifts == 0 and 'is corrupt' in note and '\n' not in note
    with pytest.raises(OSError):
        health.save(str(tmp_path / 'missing' / 'ring.json'), ledger)


def test_shadow_driven_by_the_knob_force_through_its_linkage() -> None:
    rng = np.random.default_rng(5)
    plant = params(**{'cone.friction_coefficient': 0.09})
    follower = ShadowFollower(PRESET.params, lambda p, i: Synchronizer(p, i, 0.05),
                              ShadowConfig(drive='knob_force'))
    knobs = []
    stream, report, _ = plant_stream(plant, InitialState(300.0, 210.0), 0.0, rng, knobs=knobs)
    comparisons = [c for c in (follower.offer(s, k).comparison for s, k in zip(stream, knobs))
                   if c]
    assert len(comparisons) == 1 and comparisons[0]['model_outcome'] == 'engaged'
    assert comparisons[0]['cone_friction_coefficient_estimate'] == pytest.approx(0.09, rel=0.05)
    # the model has 0.10: about 10 % faster than the plant
    assert -0.15 < comparisons[0]['sync_time_residual_rel'] < -0.05


def test_a_shift_right_at_a_reset_starts_from_the_speeds_after_it() -> None:
    plant = params(**{'cone.friction_coefficient': 0.09, 'input.drag_coulomb_nm': 0.3})
    follower = ShadowFollower(PRESET.params, lambda p, i: Synchronizer(p, i, 0.05),
                              ShadowConfig())
    t, found = 0.0, []
    for sync, steps, knob in ((Synchronizer(plant, InitialState(300, 210), 0.05), 1000, 0.0),
                              (Synchronizer(plant, InitialState(300, 210), 0.05), 400, 70.0)):
        for _ in range(steps):      # 1 s coasting in neutral, then a reset and 70 N at once
            r = sync.step(1e-3, Command(knob))
            t += 1e-3
            y, f = r.state, r.forces
            step = follower.offer((t, y[1], y[10], y[5], f['sleeve_force_n'],
                                   f['cone_torque_nm']), f['sleeve_force_n'])
            found += [step.comparison] if step.comparison else []
    assert len(found) == 1
    assert found[0]['predicted_delta_omega_at_sync_start_rad_s'] == pytest.approx(
        found[0]['measured_delta_omega_at_sync_start_rad_s'], rel=0.02)
