"""
Physics fidelity after synchronization (issue 10).

The invariants of every run, a seeded property fuzz over the typical and the full
parameter ranges, and each reproducer of the issue as a regression test.
"""

import math

from fuzz_cases import (_simulate, at_rest, full_range_case, judge, regression_case,
                        run_case, typical_case)
from model_helpers import run_until
import numpy as np
import pytest
from synchro_ros.cli import sim
from synchro_ros.errors import ConfigError
from synchro_ros.io.config import load_preset
from synchro_ros.model import InitialState, Phase, simulate, StepProfile, Synchronizer
from synchro_ros.model.derived import Derived
from synchro_ros.model.invariants import Checker, InvariantError, LEDGERS, phase_step_allowed
from synchro_ros.model.state import Command, E_FRIC, V_SL, W_G, W_O, X_SL

HARD = {'exception', 'not_ended', 'sleeve_travel', 'ledger', 'phase_order',
        'sync_time_missing'}


def _fuzz(draw, n, seed):
    rng = np.random.default_rng(seed)
    outcomes = []
    while len(outcomes) < n:
        case = draw(rng)
        out = run_case(case)
        if out.rejected is None:
            outcomes.append((case, out))
    return outcomes


def test_fuzz_typical_ranges_keep_every_invariant():
    runs = _fuzz(typical_case, 250, 7)
    hard = [(c.cli(), o.defects, o.detail) for c, o in runs if o.defects & HARD]
    assert not hard, hard[:3]
    # Energy within 1 % and no failure in (nearly) every run (before the fixes: 3.3 %
    # energy errors, 5 % non-finite failures, 19 % of sleeves out of their travel).
    assert sum('energy' in o.defects for _, o in runs) <= 0.02 * len(runs)
    assert sum('failed' in o.defects for _, o in runs) <= 0.01 * len(runs)


def test_fuzz_full_ranges_keep_travel_ledgers_and_order():
    runs = _fuzz(full_range_case, 120, 11)
    # Every run ends or comes to rest (a force too weak for its configuration).
    bad = [(c.cli(), c.notes, o.defects, o.detail) for c, o in runs if o.defects & HARD]
    assert not bad, bad[:3]
    # Energy within 1 % and no failure in nearly every run (at the time of writing:
    # 2 and 1 of 120; before the fixes of issue 10: 3.7 % and 0.7 % over 300).
    assert sum('energy' in o.defects for _, o in runs) <= 0.05 * len(runs)
    assert sum('failed' in o.defects for _, o in runs) <= 0.02 * len(runs)


def _run(*sets, w_in=300.0, w_out=210.0, force=None, preset='passenger_car', **kw):
    pr = load_preset(preset, dict(s.split('=') for s in sets))
    return simulate(pr.params, StepProfile(force or pr.knob_force_n), InitialState(w_in, w_out),
                    kw.pop('mesh', 0.1), **kw), pr.params


@pytest.mark.parametrize('sets,w_out,force', [
    (('model.linkage.stiffness_n_per_m=1e6',), 325.9, None),     # issue 10 item 1
    (('model.linkage.stiffness_n_per_m=1e7',), 210.0, 128.0),
])
def test_sleeve_stays_in_its_travel_after_chamfer_separation(sets, w_out, force):
    res, p = _run(*sets, w_out=w_out, force=force)
    assert res.report is not None and res.report['completed']
    assert np.max(res.states['sleeve_position_m']) <= p.sleeve.travel_m + 1e-9
    assert not judge(res, p.sleeve.travel_m).defects


def test_reverse_travel_in_ring_unblocking_is_limited_and_dissipates():
    res, p = _run('model.input.drag_coulomb_nm=8', w_in=150.0, w_out=250.0)
    assert res.report is not None and res.report['completed']
    x = res.states['sleeve_position_m']
    assert np.min(x) >= 0.0
    fric = res.states['contact_friction_loss_j']
    assert np.all(np.diff(fric) >= -1e-12)
    assert res.report['energy_balance_error'] < 1e-3


def test_truck_contact_friction_never_decreases():
    res, p = _run(preset='heavy_truck')
    assert np.all(np.diff(res.states['contact_friction_loss_j']) >= -1e-12)


@pytest.mark.parametrize('k_ring', [1e6, 1e7, 1e8])
def test_ring_compliance_is_stable_with_a_stiffer_linkage(k_ring):
    res, p = _run(f'model.ring.axial_stiffness_n_per_m={k_ring}',
                  'model.linkage.stiffness_n_per_m=1e7')
    assert res.status == 'running' and res.report['completed']
    assert res.report['energy_balance_error'] < 1e-2
    assert np.max(res.states['sleeve_position_m']) <= p.sleeve.travel_m + 1e-9


def test_ring_compliance_below_its_range_is_refused_with_the_reason():
    with pytest.raises(ConfigError, match='deflect'):
        load_preset('passenger_car', {'model.ring.axial_stiffness_n_per_m': 1e5})


@pytest.mark.parametrize('sets', [
    ('model.input.inertia_kgm2=0.002', 'model.input.drag_viscous_nms=10'),
    ('model.input.inertia_kgm2=1e-4', 'model.cone.oil_film_drag_nms=0.5'),
    ('model.input.inertia_kgm2=0.002', 'model.cone.friction_slope_s_per_rad=0.001'),
])
def test_stiff_drag_film_and_slope_stay_finite(sets):
    res, p = _run(*sets)
    assert res.status == 'running', res.message
    if res.report is not None:
        assert res.report['energy_balance_error'] < 1e-2


def test_mu_slope_range_keeps_mu_physical():
    with pytest.raises(ConfigError, match='friction_slope_s_per_rad'):
        load_preset('passenger_car', {'model.cone.friction_slope_s_per_rad': 0.1})


@pytest.mark.parametrize('sets,match', [
    (('model.detent.ramp_angle_deg=70', 'model.detent.friction_coefficient=0.4'), 'detent'),
    (('model.chamfer.ring_pointing_angle_deg=170',
      'model.chamfer.ring_friction_coefficient=0.2'), 'ring_pointing'),
    (('model.chamfer.gear_pointing_angle_deg=170',
      'model.chamfer.gear_friction_coefficient=0.2'), 'gear_pointing'),
])
def test_self_locking_geometry_is_a_config_error_exit_2(sets, match, capsys):
    with pytest.raises(ConfigError, match='self-locking'):
        load_preset('passenger_car', dict(s.split('=') for s in sets))
    argv = [a for s in sets for a in ('--set', s)]
    assert sim.main(argv) == 2
    err = capsys.readouterr().err
    assert match in err and len(err.strip().splitlines()) == 1


def test_too_stiff_to_integrate_is_refused_not_run_forever(capsys):
    argv = ['--set', 'model.driveline.inertia_kgm2=1e-5',
            '--set', 'model.driveline.damping_nms_per_rad=1e5']
    assert sim.main(argv) == 2
    assert 'too stiff' in capsys.readouterr().err


def test_budget_stops_a_run_that_cannot_be_integrated(monkeypatch):
    from synchro_ros.model import budget
    monkeypatch.setattr(budget, 'SUBSTEP_BUDGET_PER_S', 10.0)
    monkeypatch.setattr(budget, 'SUBSTEP_BUDGET_START', 10.0)
    res, _ = _run()
    assert res.status == 'failed' and 'substep budget' in res.message


def test_equal_speeds_energy_and_sync_time():
    res, _ = _run(w_in=210.0, w_out=210.0, mesh=0.01)
    rep = res.report
    assert rep['completed'] and rep['sync_time_s'] == 0.0
    assert rep['energy_balance_error'] < 1e-2
    assert rep['cone_friction_work_j'] < 0.01


def test_energy_j_in_the_dog_phases():
    sync = Synchronizer(load_preset('passenger_car').params, mesh_angle_rad=0.05)
    seen = set()
    while sync.phase != Phase.ENGAGED and sync.t < 0.5:
        sync.step(1e-4, _cmd(70.0))
        if sync.phase in (Phase.SECOND_BUMP_START, Phase.GEAR_TURNING, Phase.LAST_FREE_FLY):
            seen.add(sync.phase)
            assert math.isfinite(sync.energy_j())
    assert seen


def _cmd(force):
    from synchro_ros.model import Command
    return Command(knob_force_n=force)


def test_debug_mode_checks_every_substep():
    p = load_preset('passenger_car').params
    sync = Synchronizer(p, mesh_angle_rad=0.05, debug=True)
    while sync.report is None and sync.t < 0.5:
        sync.step(1e-3, _cmd(70.0))
    assert sync.report['completed'] and not sync.checker.violations


def test_checker_catches_each_invariant():
    chk = Checker(0.009)
    y = np.zeros(25)
    chk.observe(0.0, y, Phase.NEUTRAL, 0.0)
    y2 = y.copy()
    y2[X_SL] = 0.02
    chk.observe(0.1, y2, Phase.FIRST_FREE_FLY, 0.0)
    y3 = y.copy()
    y3[E_FRIC] = -1.0
    chk.observe(0.2, y3, Phase.ENGAGED, 0.0)
    assert {'sleeve_travel', 'ledger', 'phase_order'} <= chk.names()
    with pytest.raises(InvariantError):
        Checker(0.009, raise_on=True).observe(0.0, [math.nan] * 25, Phase.NEUTRAL, 0.0)
    assert phase_step_allowed(Phase.RING_UNBLOCKING, Phase.SYNCHRONIZATION)
    assert not phase_step_allowed(Phase.NEUTRAL, Phase.ENGAGED)


@pytest.mark.parametrize('angle', [88.0, 90.0, 91.5, 93.0, 95.0, 100.0])
@pytest.mark.parametrize('boost', [0.0, 11.8])
def test_blocking_figures_agree_with_the_models_decision(angle, boost):
    res, p = _run(f'model.chamfer.ring_pointing_angle_deg={angle}',
                  f'model.ring.boost_angle_deg={boost}')
    rep = res.report
    assert rep is not None
    assert rep['clash'] == (not rep['blocking_condition_holds']), rep['blocking_margin']


# ------------------------------------------- two shifts ending within one step (item 10)
def _pulled_back_model() -> Synchronizer:
    """Return a model 6 ms into a 70 N shift on the elastic linkage of the defaults."""
    sync = Synchronizer()
    sync.step(0.006, Command(knob_force_n=70.0))
    return sync


def test_two_shifts_ending_in_one_step_keep_both_reports() -> None:
    # Pulled back at -10 N: the linkage still drives the sleeve onto the ring chamfers,
    # then its rebound pulls it back to neutral (aborted at 0.036 s), the next rebound
    # starts a second shift (0.057 s), which also ends in neutral (0.071 s), all inside
    # one 0.1 s step.
    result = _pulled_back_model().step(0.1, Command(knob_force_n=-10.0))
    assert [r['outcome'] for r in result.reports] == ['aborted', 'aborted']
    first, second = (r['shift_start_s'] for r in result.reports)
    assert all(r['phase_start_s.first_free_fly'] == 0.0 for r in result.reports)
    assert first < 0.01 < 0.05 < second < 0.106
    assert result.report is result.reports[-1]


@pytest.mark.parametrize('series', [True, False])
def test_simulate_keeps_the_first_of_two_reports_in_one_sample(series: bool) -> None:
    profile = StepProfile(-10.0) if series else (lambda t, phase: Command(knob_force_n=-10.0))
    res = simulate(model=_pulled_back_model(), profile=profile, sample_s=0.1)
    assert res.report['outcome'] == 'aborted'
    assert res.report['shift_start_s'] < 0.01     # the first shift's


# ------------------------------------------- pull-back with an elastic linkage (item 2)
def test_pull_back_waits_for_the_linkage_and_returns_to_neutral() -> None:
    # 70 N for 8 ms, then -10 N: the knob pulls while the linkage's 6 kg still drive
    # the sleeve forward.  It used to count as a pull-back at once; the sleeve then
    # flew on through the synchronizer to the end stop at 88 rad/s of slip (a clash
    # at full travel), and clash and return fired each other until the cascade failed.
    sync = Synchronizer(load_preset('passenger_car').params, mesh_angle_rad=0.01)
    events, reports = [], []
    for k in range(300):
        result = sync.step(1e-3, Command(knob_force_n=70.0 if k < 8 else -10.0))
        events += result.events
        reports += result.reports
        assert 0.0 <= sync.y[X_SL] <= sync.p.sleeve.ring_chamfer_position_m + 1e-9
    assert sync.status == 'running', sync.message
    assert sync.phase == Phase.NEUTRAL
    assert reports and {r['outcome'] for r in reports} == {'aborted'}
    pulls = [e for e in events if e.reason == 'pulled back towards neutral']
    assert pulls and all(e.time_s > 0.008 for e in pulls)
    assert not any(e.to_phase == Phase.CLASH for e in events)


def test_clash_at_the_return_stop_lets_the_sleeve_go_back() -> None:
    # A returning sleeve driven forward to its end stop at a slip above the threshold
    # clashes there; pulled back, it returns (it stayed past the stop and re-clashed).
    p = load_preset('passenger_car', {'model.linkage.stiffness_n_per_m': 0.0}).params
    sync = Synchronizer(p, InitialState(300.0, 210.0), 0.01)
    sync.phase, sync.returning = Phase.FIRST_FREE_FLY, True
    sync.start_shift()
    sync.y[X_SL], sync.y[V_SL] = p.sleeve.travel_m - 1e-4, 0.3
    sync.step(2e-3, Command(knob_force_n=0.0))
    assert sync.phase == Phase.CLASH and sync.y[X_SL] == p.sleeve.travel_m
    for _ in range(100):
        sync.step(1e-3, Command(knob_force_n=-40.0))
    assert sync.status == 'running', sync.message
    assert sync.phase == Phase.NEUTRAL


# ------------------------------------------- a slipping gear at the dogs (item 8)
@pytest.mark.parametrize('fraction,outcome', [(0.8, 'engaged'), (1.2, 'clash')])
def test_dog_chamfers_catch_a_slipping_gear_or_ratchet(fraction, outcome):
    # The sleeve crosses the dog chamfers (dog_pass_m) at v; the gear turns
    # |slip| * R_d * dog_pass_m / v of arc meanwhile: below one pitch the chamfer
    # catches it, above it the next dog arrives first and the teeth ratchet.
    pr = load_preset('passenger_car')
    p, d = pr.params, Derived(pr.params)
    v = 0.5
    critical = v * 2.0 * d.half_pitch_arc_m / (p.chamfer.gear_radius_m * d.dog_pass_m)
    sync = Synchronizer(p, pr.initial, 0.05)
    run_until(sync, Phase.SECOND_FREE_FLY, pr.knob_force_n)
    sync.y[X_SL] = p.sleeve.gear_chamfer_position_m - 1e-6
    sync.y[V_SL], sync.y[W_G] = v, sync.y[W_O] - fraction * critical
    events = []
    while sync.report is None and sync.t < 1.0:
        events += sync.step(1e-3, Command(knob_force_n=pr.knob_force_n)).events
    assert sync.report['outcome'] == outcome
    if outcome == 'clash':
        assert events[-1].reason.startswith('dog chamfers ratchet at slip')
    else:
        assert Phase.GEAR_TURNING in [e.to_phase for e in events]
        assert sync.report['final_delta_omega_rad_s'] == 0.0


# ------------------------------------------- the detent notch's seat (fuzz, full ranges)
@pytest.mark.parametrize('sets,force', [
    (('model.detent.spring_stiffness_n_per_m=2.07e6', 'model.sleeve.mass_kg=0.12'), 41.0),
    (('model.linkage.mass_kg=313', 'model.detent.spring_stiffness_n_per_m=2.78e6'), 70.0),
])
def test_a_sleeve_held_in_the_detent_notch_makes_no_energy(sets, force):
    # A stiff detent's preload (6 to 8 kN on the ramp) flipped its push at the notch's
    # seat within a substep: the sleeve bounced off the seat faster than it came (the
    # first went on to the dogs), and the friction ledger fell by 3 to 13 mJ.  The
    # rounded seat holds it there, at rest, every ledger rising.
    res, p = _run(*sets, force=force)
    for name in LEDGERS:
        assert np.all(np.diff(res.states[name]) >= -1e-12), name
    assert res.report is None and res.phase[-1] == int(Phase.PRESYNC)
    assert at_rest(res)
    assert np.max(res.states['sleeve_position_m']) < p.ring.axial_gap_m + 1e-5


def test_no_chatter_between_a_compliant_ring_and_its_chamfers():
    # A typical truck shift (the 108th draw of seed 7) on an elastic linkage and a
    # compliant ring: with the fork moving back, presync said 'push onto the chamfers'
    # (linkage spring alone) and synchronization 'release' (the softer springs in
    # series): 45879 such pairs at one instant, then 'substep budget exceeded'.
    rng = np.random.default_rng(7)
    for _ in range(108):
        case = typical_case(rng)
    assert case.overrides['ring.axial_stiffness_n_per_m'] > 0.0
    out = run_case(case)
    assert not out.defects, out.detail
    assert out.report['completed']


@pytest.mark.parametrize('force', [49.8, 60.0])
def test_a_detent_too_strong_for_the_force_holds_the_sleeve(force):
    # Preload 17.8 mm, detent friction 0.381: the detent releases at about 1.1 kN, the
    # sleeve gets 270-320 N. The friction's regularisation (a stiff damper near rest)
    # was stepped at 1 ms: it chattered, made 22-35 % of the input work and pushed the
    # sleeve through the detent to an 'engaged' shift. Now the detent holds it.
    res, p = _run('model.detent.friction_coefficient=0.381',
                  'model.detent.preload_compression_m=0.0178', force=force, mesh=0.01)
    assert res.report is None and res.phase[-1] == int(Phase.PRESYNC)
    assert at_rest(res) and not judge(res, p.sleeve.travel_m).defects


def test_the_cone_does_not_step_over_a_light_hubs_zero_slip_and_back() -> None:
    # Fuzz (typical ranges, seed 1, run 315): a truck ring blocked again after ring
    # unblocking left the gear slipping 0.012 rad/s on a light hub; one held-sleeve
    # substep of 0.66 ms stepped over the zero slip and back (RK4 stages at the wrong
    # sign), and the cone friction ledger fell by 0.01 J. The step now ends past the
    # cone's closing time, where the slip-zero guard locates it.
    case = regression_case('typical seed 1 run 315')
    out = run_case(case)
    assert not out.defects, out.detail


def test_the_linkage_swing_after_the_ring_releases_the_sleeve_is_resolved() -> None:
    # Fuzz (typical ranges, seed 1, run 155): when the ring released the sleeve, the
    # elastic linkage (charged by the synchronizing force) swung fork against sleeve in
    # a mode the 1 ms smooth step kept stable but did not resolve (h*|lambda| = 1.8):
    # one substep of second_free_fly booked 1.26 J of damping, 0.45 J too much, and
    # the energy balance was off by 2.4 %. The step now resolves the swing until it
    # has decayed: energy, damping and second-bump peak as at a 10x finer max_step_s.
    case = regression_case('typical seed 1 run 155')
    (res, fine), damping = _at_two_max_steps(case), 'damping_loss_j'
    assert res.report['energy_balance_error'] < 1e-3   # 0.048 %; 10x finer 0.026 %
    assert abs(res.states[damping][-1] - fine.states[damping][-1]) < 0.02   # was 0.455 J
    assert res.report['second_bump_peak_n'] == pytest.approx(   # was 5.3 % low
        fine.report['second_bump_peak_n'], rel=0.01)


def _at_two_max_steps(case):
    """Return the results of ``case`` at its max_step_s 1 ms and 10x finer."""
    runs = []
    for max_step_s in (1e-3, 1e-4):
        p = load_preset(case.preset, dict(case.overrides, **{
            'numerics.max_step_s': max_step_s})).params
        runs.append(_simulate(case, p, case.duration_s))
    return runs


def test_the_servo_swing_after_the_ring_releases_the_sleeve_is_resolved() -> None:
    # Fuzz (typical ranges, seed 1, run 46): as the linkage's above, the velocity
    # servo's mode (sleeve against the servo's reference point), stepped stable but not
    # resolved by the 0.92 ms smooth step (h*|lambda| = 2), swung after the release and
    # the servo's input work was 0.096 J short: energy error 0.57 %. The step now
    # resolves it: energy and input work as at a 10x finer max_step_s.
    case = regression_case('typical seed 1 run 46')
    (res, fine), work = _at_two_max_steps(case), 'input_work_j'
    assert res.report['energy_balance_error'] < 1e-3   # 0.035 %; 10x finer 0.0066 %
    assert abs(res.states[work][-1] - fine.states[work][-1]) < 0.01   # was 0.096 J
