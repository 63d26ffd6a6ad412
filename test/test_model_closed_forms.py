"""The checks of physics.md section 5, each against its closed-form solution."""

import math

from model_helpers import closed_form_sync_time, ideal_params, run, run_until, \
    sync_constants
import numpy as np
import pytest
from synchro_ros.model import closed_forms, Command, InitialState, Phase, Synchronizer
from synchro_ros.model.derived import Derived

PRESETS = ('passenger_car', 'heavy_truck')
FORCES = {'passenger_car': 400.0, 'heavy_truck': 2500.0}
SPEEDS = {'passenger_car': (300.0, 210.0), 'heavy_truck': (200.0, 140.0)}


@pytest.mark.parametrize('preset', PRESETS)
def test_constant_force_sync_time_and_work(preset):
    p = ideal_params(preset)
    rep = run(p, FORCES[preset], *SPEEDS[preset]).report
    dw0 = rep['delta_omega_at_sync_start_rad_s']
    t_ref = closed_form_sync_time(p, FORCES[preset], dw0)
    w_ref = closed_forms.friction_work_j(p.input.inertia_kgm2, dw0)
    assert rep['completed']
    assert rep['sync_time_s'] == pytest.approx(t_ref, rel=0.01)
    assert rep['sync_friction_work_j'] == pytest.approx(w_ref, rel=0.02)


@pytest.mark.parametrize('direction', ['up', 'down'])
def test_drag_helps_upshift_and_opposes_downshift(direction):
    drag = 0.8
    p = ideal_params(input__drag_coulomb_nm=drag)
    w_in, w_out = (300.0, 210.0) if direction == 'up' else (150.0, 210.0)
    rep = run(p, 400.0, w_in, w_out).report
    dw0 = rep['delta_omega_at_sync_start_rad_s']
    k = sync_constants(p)
    t_cone = p.cone.friction_coefficient * 400.0 * k['radius_m'] / k['sin_alpha']
    # Upshift: the gear runs faster than the output and drag slows it: torques add.
    t_ref = p.input.inertia_kgm2 * abs(dw0) / (t_cone + drag if direction == 'up'
                                               else t_cone - drag)
    assert rep['completed']
    assert rep['sync_time_s'] == pytest.approx(t_ref, rel=0.01)
    # Without drag the two cases would be equal: make sure the sign matters.
    t_no_drag = p.input.inertia_kgm2 * abs(dw0) / t_cone
    assert abs(rep['sync_time_s'] - t_no_drag) > 0.02 * t_no_drag


def test_finite_output_inertia():
    j_out = 0.02
    p = ideal_params(output__inertia_kgm2=j_out)
    rep = run(p, 400.0).report
    j1 = p.input.inertia_kgm2
    j_hub = j_out + p.ring.inertia_kgm2       # the indexed ring turns with the hub
    j_eff = j1 * j_hub / (j1 + j_hub)
    t_ref = closed_form_sync_time(p, 400.0, rep['delta_omega_at_sync_start_rad_s'], j_eff)
    assert rep['sync_time_s'] == pytest.approx(t_ref, rel=0.01)


def test_force_ramp_during_synchronization():
    rate = 4000.0                               # N/s, from the start of synchronization
    p = ideal_params()
    sync = Synchronizer(p, InitialState(300.0, 210.0), 0.0)
    run_until(sync, Phase.SYNCHRONIZATION, 400.0, dt_s=1e-5)
    # The step that found t3 ran at 400 N for at most 1e-5 s: 0.01 % of the impulse.
    t3 = sync.tracker.phase_start['synchronization']
    dw0 = sync.delta_omega_sync_start
    dt = 1e-4
    while sync.phase == Phase.SYNCHRONIZATION:
        mid = sync.t + 0.5 * dt - t3            # midpoint rule: exact for a linear ramp
        sync.step(dt, Command(knob_force_n=rate * mid))
    t_sync = sync.tracker.phase_start['ring_unblocking'] - t3
    k = sync_constants(p)
    needed = p.input.inertia_kgm2 * dw0 * k['sin_alpha'] / (
        p.cone.friction_coefficient * k['radius_m'])          # integral of F over t_s
    assert t_sync == pytest.approx(math.sqrt(2.0 * needed / rate), rel=0.01)


def test_slip_linear_friction():
    mu0, mu1 = 0.08, 0.0005
    p = ideal_params(cone__friction_coefficient=mu0, cone__friction_slope_s_per_rad=mu1)
    rep = run(p, 400.0).report
    dw0 = rep['delta_omega_at_sync_start_rad_s']
    k = sync_constants(p)
    big_k = 400.0 * k['radius_m'] / k['sin_alpha']
    t_ref = p.input.inertia_kgm2 / (big_k * mu1) * math.log(1.0 + mu1 * dw0 / mu0)
    assert rep['sync_time_s'] == pytest.approx(t_ref, rel=0.01)
    # Constant mu0 would be slower by a clear margin.
    assert rep['sync_time_s'] < 0.95 * closed_form_sync_time(p, 400.0, dw0)


@pytest.mark.parametrize('what,factor', [('j1', 2.0), ('dw', 2.0), ('force', 2.0)])
def test_scaling_laws(what, factor):
    base_j1 = 0.015
    j1 = base_j1 * (factor if what == 'j1' else 1.0)
    force = 400.0 * (factor if what == 'force' else 1.0)
    w_in = 210.0 + 90.0 * (factor if what == 'dw' else 1.0)
    ref = run(ideal_params(input__inertia_kgm2=base_j1), 400.0, 300.0).report
    rep = run(ideal_params(input__inertia_kgm2=j1), force, w_in).report
    # Normalise by the speed difference actually present at sync start (presync takes a bit).
    dw_ratio = rep['delta_omega_at_sync_start_rad_s'] / ref['delta_omega_at_sync_start_rad_s']
    expected = {'j1': factor * dw_ratio, 'dw': dw_ratio, 'force': dw_ratio / factor}[what]
    assert rep['sync_time_s'] / ref['sync_time_s'] == pytest.approx(expected, rel=0.01)
    if what == 'force':
        # Friction work does not depend on the force (zero drag).
        assert rep['sync_friction_work_j'] / dw_ratio ** 2 == pytest.approx(
            ref['sync_friction_work_j'], rel=0.01)


@pytest.mark.parametrize('force', [200.0, 400.0, 3000.0, 20000.0])
def test_blocking_holds_whatever_the_force(force):
    p = ideal_params()
    res = run(p, force, sample_s=2e-4)
    sync_rows = res.phase == int(Phase.SYNCHRONIZATION)
    assert sync_rows.sum() > 5
    x = res.states['sleeve_position_m'][sync_rows]
    assert max(abs(x - p.sleeve.ring_chamfer_position_m)) < 1e-12   # never passes
    # Held exactly as long as the speeds need to match under this force, then released.
    rep = res.report
    t_ref = closed_form_sync_time(p, force, rep['delta_omega_at_sync_start_rad_s'])
    assert rep['sync_time_s'] == pytest.approx(t_ref, rel=0.01)
    unblock = next(e for e in res.events if e.to_phase == Phase.RING_UNBLOCKING)
    assert unblock.reason == 'speeds equal and the cone holds'


# Slip the unblocking leaves in the gear (ring aligned) on the ideal car, by force.
UNBLOCKING_SLIP = {200.0: -4.36, 400.0: -6.24, 3000.0: -17.3, 20000.0: -44.7}


@pytest.mark.parametrize('force', sorted(UNBLOCKING_SLIP))
def test_gear_meets_the_dogs_slipping_and_the_chamfers_catch_it(force):
    # After unblocking the cone, pressed by the strut residual alone, cannot stop the
    # gear: it keeps the slip the chamfers gave it (no instant merge) and the outcome
    # is the dog contact's.  At these sleeve speeds the dogs catch it (no ratchet).
    res = run(ideal_params(), force, sample_s=2e-4)

    def slip_at(phase):
        t = next(e.time_s for e in res.events if e.to_phase == phase)
        k = int(np.searchsorted(res.time_s, t))
        return res.states['clutch_gear_speed_rad_s'][k] - res.states['output_speed_rad_s'][k]
    aligned, dogs = slip_at(Phase.SECOND_FREE_FLY), slip_at(Phase.SECOND_BUMP_START)
    assert aligned == pytest.approx(UNBLOCKING_SLIP[force], rel=0.02)
    assert dogs == pytest.approx(aligned, abs=0.2)
    assert Phase.GEAR_TURNING in [e.to_phase for e in res.events]
    rep = res.report
    assert rep['completed'] and not rep['clash'] and rep['final_delta_omega_rad_s'] == 0.0


def test_violated_blocking_condition_is_a_clash():
    # A blunt chamfer (2*delta = 70 deg) turns the ring back before the speeds match.
    p = ideal_params(chamfer__ring_pointing_angle_deg=70.0)
    rep = run(p, 400.0).report
    assert rep['blocking_margin'] < 1.0 and not rep['blocking_condition_holds']
    assert rep['clash'] and not rep['completed'] and rep['outcome'] == 'clash'
    assert abs(rep['final_delta_omega_rad_s']) > 10.0


def test_design_blocking_margin_is_the_torque_ratio():
    p = ideal_params()
    rep = run(p, 400.0).report
    c, ch = p.cone, p.chamfer
    k = sync_constants(p)
    delta = math.radians(ch.ring_pointing_angle_deg) / 2.0
    ref = c.friction_coefficient * k['radius_m'] / (ch.ring_radius_m * k['sin_alpha']) * \
        math.tan(delta + math.atan(ch.ring_friction_coefficient))
    d = Derived(p)
    assert d.blocking_margin == pytest.approx(ref, rel=1e-12)
    # The report's margin is the model's decision: the strut residual stays on the
    # struts, only the rest of the 400 N loads the chamfers (issue 10 item 9).
    assert rep['blocking_margin'] == pytest.approx(
        ref * 400.0 / (400.0 - d.detent_residual_n), rel=1e-9)


def test_friction_table_matches_the_law_it_tabulates():
    mu0, mu1 = 0.08, 0.0005
    linear = run(ideal_params(cone__friction_coefficient=mu0,
                              cone__friction_slope_s_per_rad=mu1), 400.0).report
    slips = [0.0, 50.0, 100.0, 200.0]
    table = run(ideal_params(cone__friction_coefficient=mu0,
                             cone__friction_table_slip_rad_s=slips,
                             cone__friction_table_mu=[mu0 + mu1 * s for s in slips]),
                400.0).report
    assert table['sync_time_s'] == pytest.approx(linear['sync_time_s'], rel=1e-6)


def test_ring_temperature_rise_is_work_over_heat_capacity_without_cooling():
    p = ideal_params(thermal__heat_transfer_w_per_k=0.0)
    rep = run(p, 400.0).report
    heat_capacity = p.ring.mass_kg * p.thermal.specific_heat_j_per_kgk
    assert rep['ring_temperature_rise_k'] == pytest.approx(
        rep['cone_friction_work_j'] / heat_capacity, rel=1e-6)
    cooled = run(ideal_params(thermal__heat_transfer_w_per_k=20.0), 400.0).report
    assert cooled['ring_temperature_rise_k'] < rep['ring_temperature_rise_k']


def test_ring_compliance_moves_the_blocked_sleeve_by_force_over_stiffness():
    k = 2.0e7
    p = ideal_params(ring__axial_stiffness_n_per_m=k)
    res = run(p, 400.0, sample_s=2e-4)
    rows = res.phase == int(Phase.SYNCHRONIZATION)
    x = res.states['sleeve_position_m'][rows]
    assert x[-1] - p.sleeve.ring_chamfer_position_m == pytest.approx(400.0 / k, rel=1e-9)
    assert res.report['energy_balance_error'] < 1e-3


def test_double_cone_shortens_the_synchronization():
    single = run(ideal_params(cone__count=1), 400.0).report
    double = run(ideal_params(cone__count=2), 400.0).report
    p = ideal_params(cone__count=2)
    r1, step = p.cone.mean_radius_m, p.cone.radius_step_m
    ratio = (r1 + (r1 - step)) / r1
    dw = double['delta_omega_at_sync_start_rad_s'] / single['delta_omega_at_sync_start_rad_s']
    assert single['sync_time_s'] / double['sync_time_s'] == pytest.approx(ratio / dw, rel=0.01)
