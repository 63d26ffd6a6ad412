"""Phase sequences, mesh situations, the second bump, energy balance and determinism."""

import itertools
import math

from model_helpers import ideal_params
import numpy as np
import pytest
from synchro_ros.errors import ConfigError, ModelFault
from synchro_ros.io.config import load_preset
from synchro_ros.model import (Command, DriverProfile, InitialState, MESH_SITUATIONS, Phase,
                               simulate, StepProfile, Synchronizer, SynchroParams,
                               VelocityProfile)
from synchro_ros.model.derived import Derived

FULL_ORDER = [Phase(i) for i in range(1, 10)]


def _visited(result):
    return [e.to_phase for e in result.events]


def _in_order(phases):
    return phases == sorted(phases) and phases[-1] == Phase.ENGAGED


@pytest.mark.parametrize('preset,direction', [('passenger_car', 'up'),
                                              ('passenger_car', 'down'),
                                              ('heavy_truck', 'up')])
def test_default_shifts_visit_the_phases_in_order(preset, direction):
    pr = load_preset(preset)
    ini = pr.initial
    if direction == 'down':
        ini = InitialState(0.7 * ini.output_speed_rad_s, ini.output_speed_rad_s)
    pitch = 2 * math.pi / pr.params.gear.dog_teeth
    res = simulate(pr.params, StepProfile(pr.knob_force_n), ini, 0.25 * pitch)
    phases = _visited(res)
    assert phases == FULL_ORDER, [p.public_name for p in phases]
    assert res.report['completed'] and res.report['outcome'] == 'engaged'
    assert math.copysign(1, res.report['delta_omega_at_sync_start_rad_s']) == \
        (1 if direction == 'up' else -1)
    for a, b in zip(phases, phases[1:]):
        assert res.report[f'phase_start_s.{a.public_name}'] <= \
            res.report[f'phase_start_s.{b.public_name}']


def _mesh_angles(params):
    d = Derived(params)
    pitch = d.dog_pitch_rad
    r = params.chamfer.gear_radius_m
    return {'straight': 0.0, 'flank_forward': 0.25 * pitch,
            'flank_backward': 0.75 * pitch,
            'tip_to_tip': 0.5 * pitch + 0.5 * d.land_half_width_m / r}


@pytest.mark.parametrize('situation', MESH_SITUATIONS)
def test_each_mesh_situation_is_reached_and_engages(situation):
    pr = load_preset('passenger_car')
    angle = _mesh_angles(pr.params)[situation]
    res = simulate(pr.params, StepProfile(pr.knob_force_n), pr.initial, angle)
    rep = res.report
    assert rep['mesh_situation'] == situation
    assert rep['mesh_angle_rad'] == angle
    assert rep['completed']
    phases = _visited(res)
    assert _in_order(phases)
    if situation == 'straight':
        # The gear meets the dogs slipping (after unblocking the cone, pressed by the
        # strut residual alone, cannot hold it): the sleeve tooth enters its gap and
        # touches a chamfer only once the slip has turned the gap by the backlash.
        t_dogs = next(e.time_s for e in res.events if e.to_phase == Phase.SECOND_BUMP_START)
        t_touch = next(e.time_s for e in res.events if e.to_phase == Phase.GEAR_TURNING)
        k = int(np.searchsorted(res.time_s, t_dogs))
        slip = res.states['clutch_gear_speed_rad_s'][k] - res.states['output_speed_rad_s'][k]
        d = Derived(pr.params)
        drift = abs(slip) * pr.params.chamfer.gear_radius_m * (t_touch - t_dogs)
        assert drift > 0.99 * d.backlash_arc_m
    else:
        assert Phase.GEAR_TURNING in phases
        assert rep['second_bump_peak_n'] > 0.2 * rep['sync_force_n']


def test_flank_direction_turns_the_gear_forward_or_backward():
    p = ideal_params()
    angles = _mesh_angles(p)
    turned = {}
    for name in ('flank_forward', 'flank_backward'):
        res = simulate(p, StepProfile(400.0), InitialState(300.0, 210.0), angles[name],
                       sample_s=1e-4)
        rows = res.phase == int(Phase.GEAR_TURNING)
        dw = res.states['clutch_gear_speed_rad_s'] - res.states['output_speed_rad_s']
        turned[name] = dw[rows].mean()
    assert turned['flank_forward'] > 0.0 > turned['flank_backward']


def test_second_bump_grows_with_approach_speed():
    p0 = ideal_params(linkage__mass_kg=2.0)
    angle = _mesh_angles(p0)['flank_forward']
    speeds, bumps = [], []
    for pos in (0.0040, 0.0050, 0.0065):
        p = ideal_params(linkage__mass_kg=2.0, sleeve__gear_chamfer_position_m=pos)
        res = simulate(p, StepProfile(400.0), InitialState(300.0, 210.0), angle, sample_s=1e-4)
        i = list(res.phase).index(int(Phase.SECOND_BUMP_START))
        speeds.append(res.states['sleeve_velocity_m_s'][i])
        bumps.append(res.report['second_bump_peak_n'])
    assert speeds == sorted(speeds) and speeds[-1] > 1.3 * speeds[0]
    assert bumps == sorted(bumps) and bumps[-1] > 1.2 * bumps[0]


GRID = list(itertools.product(
    ('passenger_car', 'heavy_truck'), ('up', 'down'), MESH_SITUATIONS,
    ({}, {'cone.count': 2, 'detent.kind': 'ball'},
     {'cone.count': 3, 'linkage.stiffness_n_per_m': 0.0, 'ring.axial_stiffness_n_per_m': 2e7},
     {'cone.friction_slope_s_per_rad': 0.0004, 'ring.boost_angle_deg': 20.0})))


@pytest.mark.parametrize('preset,direction,situation,over', GRID)
def test_energy_balance_within_one_percent(preset, direction, situation, over):
    pr = load_preset(preset, over)
    ini = pr.initial
    if direction == 'down':
        ini = InitialState(0.7 * ini.output_speed_rad_s, ini.output_speed_rad_s)
    res = simulate(pr.params, StepProfile(pr.knob_force_n), ini,
                   _mesh_angles(pr.params)[situation])
    assert res.report is not None and res.status == 'running'
    assert res.report['energy_balance_error'] <= 0.01


def test_energy_balance_velocity_mode_and_driver_profile():
    pr = load_preset('passenger_car')
    for profile, mode in ((VelocityProfile(0.12), 'velocity'), (DriverProfile(70.0), 'force')):
        res = simulate(pr.params, profile, pr.initial, 0.05, actuation_mode=mode)
        assert res.report['completed'], mode
        assert res.report['energy_balance_error'] <= 0.01


def test_velocity_driven_sleeve_moves_at_the_commanded_speed():
    pr = load_preset('passenger_car')
    res = simulate(pr.params, VelocityProfile(0.12), pr.initial, 0.05,
                   actuation_mode='velocity', sample_s=1e-4)
    # Free sleeve before the first contact: the servo tracks the command.
    t = res.time_s
    rows = (t > 0.003) & (t < res.report['shift_start_s'] + res.report['phase_start_s.presync'])
    v = res.states['sleeve_velocity_m_s'][rows]
    assert rows.sum() > 10 and v.mean() == pytest.approx(0.12, rel=0.1)
    assert res.report['peak_sleeve_force_n'] <= pr.params.actuation.max_force_n + 1e-9


def test_determinism_and_seeded_mesh_angle():
    pr = load_preset('passenger_car')
    runs = [simulate(pr.params, StepProfile(70.0), pr.initial, None, seed=s)
            for s in (7, 7, 8)]
    assert runs[0].report == runs[1].report
    assert (runs[0].states['clutch_gear_angle_rad'] == runs[1].states['clutch_gear_angle_rad']
            ).all()
    assert runs[0].report['mesh_angle_rad'] != runs[2].report['mesh_angle_rad']


def test_transition_times_do_not_depend_on_the_step_size():
    pr = load_preset('passenger_car')
    times = []
    for dt in (1e-3, 3.7e-4):
        res = simulate(pr.params, StepProfile(70.0), pr.initial, 0.05, sample_s=dt)
        times.append([e.time_s for e in res.events])
    assert len(times[0]) == len(times[1])
    for a, b in zip(*times):
        # Rounding to step boundaries would err by up to 1e-3 s; integration error is ~1e-5 s.
        assert a == pytest.approx(b, abs=5e-5)


def test_step_advances_exactly_dt_and_reports_status():
    sync = Synchronizer(load_preset('passenger_car').params)
    t = 0.0
    for dt in (1e-3, 2.5e-4, 0.0123):
        res = sync.step(dt, Command(knob_force_n=70.0))
        t += dt
        assert res.time_s == pytest.approx(t, abs=1e-12)
        assert res.status == 'running'
    with pytest.raises(ConfigError, match='dt_s'):
        sync.step(0.0)
    with pytest.raises(ConfigError, match='knob_force_n'):
        sync.step(1e-3, Command(knob_force_n=math.nan))


def test_failed_model_refuses_to_step():
    sync = Synchronizer()
    sync.y[1] = math.inf            # force a fault: non-finite gear speed
    res = sync.step(1e-3)
    assert res.status == 'failed' and 'non-finite' in res.message
    with pytest.raises(ModelFault):
        sync.step(1e-3)


def test_pull_back_aborts_and_returns_to_neutral():
    pr = load_preset('passenger_car')
    sync = Synchronizer(pr.params, pr.initial, 0.05)
    report = None
    while sync.t < 0.03:
        sync.step(1e-3, Command(knob_force_n=70.0))
    assert sync.phase == Phase.SYNCHRONIZATION
    while report is None and sync.t < 0.5:
        report = sync.step(1e-3, Command(knob_force_n=-40.0)).report
    assert report['outcome'] == 'aborted' and not report['completed']
    assert sync.phase == Phase.NEUTRAL


def test_engaged_gear_disengages_on_pull_back():
    pr = load_preset('passenger_car')
    res = simulate(pr.params, StepProfile(70.0), pr.initial, 0.05)
    assert res.report['completed']
    sync = Synchronizer(pr.params, pr.initial, 0.05)
    while sync.phase != Phase.ENGAGED:
        sync.step(1e-3, Command(knob_force_n=70.0))
    while sync.phase != Phase.NEUTRAL and sync.t < 1.0:
        sync.step(1e-3, Command(knob_force_n=-60.0))
    assert sync.phase == Phase.NEUTRAL


def test_low_force_stays_in_presync_on_the_detent():
    p = ideal_params()          # rigid linkage: no fork overshoot over the ramp
    knob = 0.4 * Derived(p).release_force_n   # its momentum cannot carry it over
    res = simulate(p, StepProfile(knob), InitialState(300.0, 210.0), 0.05, duration_s=0.3)
    assert res.report is None
    assert res.phase[-1] == int(Phase.PRESYNC)


def test_stick_slip_lock_fails_when_drag_exceeds_static_friction():
    # Huge drag and a weak static friction: Karnopp lock-up must not hold.
    p = ideal_params(input__drag_coulomb_nm=40.0, cone__static_friction_coefficient=0.1)
    res = simulate(p, StepProfile(400.0), InitialState(300.0, 210.0), 0.0, duration_s=0.4)
    assert Phase.RING_UNBLOCKING not in _visited(res)


def test_params_and_initial_are_reused_after_reset():
    pr = load_preset('passenger_car')
    sync = Synchronizer(pr.params, pr.initial, 0.05)
    first = [sync.step(1e-3, Command(knob_force_n=70.0)).state for _ in range(50)]
    sync.reset()
    second = [sync.step(1e-3, Command(knob_force_n=70.0)).state for _ in range(50)]
    assert first == second
    assert isinstance(SynchroParams(), SynchroParams)


def test_massless_elastic_linkage_passes_the_force_like_a_rigid_one():
    pr = load_preset('passenger_car', {'linkage.mass_kg': 0.0})
    rigid = load_preset('passenger_car', {'linkage.mass_kg': 0.0,
                                          'linkage.stiffness_n_per_m': 0.0})
    a = simulate(pr.params, StepProfile(70.0), pr.initial, 0.05).report
    b = simulate(rigid.params, StepProfile(70.0), rigid.initial, 0.05).report
    assert a['completed'] and a == b


@pytest.mark.parametrize('over', [{'linkage.damping_ns_per_m': 5000.0},
                                  {'linkage.stiffness_n_per_m': 5e6},
                                  {'driveline.stiffness_nm_per_rad': 5e5}])
def test_stiff_settings_cap_the_step_and_stay_stable(over):
    pr = load_preset('passenger_car', over)
    res = simulate(pr.params, StepProfile(70.0), pr.initial, 0.05)
    assert res.status == 'running' and res.report['completed']
    assert res.report['energy_balance_error'] < 0.01
    assert Derived(pr.params).steps_s()[0] < pr.params.numerics.max_step_s


def test_a_held_sleeve_steps_with_the_fork_mass_alone():
    # The truck's elastic linkage caps the step of a moving sleeve (reduced mass of fork
    # and sleeve) below 1 ms; held in synchronization, the fork moves alone: 1 ms.
    pr = load_preset('heavy_truck')
    smooth, _, held = Derived(pr.params).steps_s()
    assert smooth < held == pr.params.numerics.max_step_s
    sync = Synchronizer(pr.params, pr.initial, 0.05)
    counts = []
    while sync.phase != Phase.RING_UNBLOCKING:
        start = sync.phase
        res = sync.step(1e-3, Command(pr.knob_force_n))
        if start == res.phase == Phase.SYNCHRONIZATION and not res.events:
            counts.append(res.substeps)
    assert len(counts) > 100 and counts.count(1) >= len(counts) - 2   # was 2 each


def test_driver_profile_can_be_reused_for_a_second_run():
    pr = load_preset('passenger_car')
    driver = DriverProfile(70.0)
    first = simulate(pr.params, driver, pr.initial, 0.05, settle_s=0.2).report
    second = simulate(pr.params, driver, pr.initial, 0.05, settle_s=0.2).report
    assert first == second and first['completed']
