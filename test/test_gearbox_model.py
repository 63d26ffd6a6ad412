"""The gearbox model: closed forms per gear pair, the gate's interlock, pull-out, params."""

import math

from gearbox_helpers import ideal_gearbox
import pytest
from synchro_ros.errors import ConfigError
from synchro_ros.io.config import load_yaml
from synchro_ros.io.gearbox_config import gearbox_preset_path, load_gearbox_preset
from synchro_ros.model import closed_forms
from synchro_ros.model.gearbox import Gearbox, GearboxInputs
from synchro_ros.model.gearbox_params import GearboxParams
from synchro_ros.model.gearbox_report import GEARBOX_REPORT_KEYS
from synchro_ros.model.gearbox_runner import run_shifts, ShiftPlan

FORCE = {'passenger_car_6speed': 300.0, 'heavy_truck_gearbox': 1500.0}
SPEED = {'passenger_car_6speed': 40.0, 'heavy_truck_gearbox': 20.0}
PAIRS = [(1, 2), (2, 3), (3, 4), (4, 5), (5, 6), (6, 5), (5, 4), (4, 3), (3, 2), (2, 1),
         (5, 3)]


def _ideal_plan(preset):
    # A step of the knob force (a rigid linkage: the sleeve sees it unchanged).
    return ShiftPlan(knob_force_n=FORCE[preset], force_rate_n_per_s=1e7, settle_s=0.0)


@pytest.mark.parametrize('preset', sorted(FORCE))
def test_reflected_inertia_is_the_input_side_seen_from_each_idler(preset):
    doc = load_yaml(gearbox_preset_path(preset))['model']['gearbox']
    ratios, idlers = doc['ratios'], doc['idler_inertias_kgm2']
    p = load_gearbox_preset(preset).params
    for m, i_m in enumerate(ratios, 1):
        expected = i_m ** 2 * (doc['input_inertia_kgm2'] + sum(
            j / i ** 2 for j, i in zip(idlers, ratios)))
        assert p.reflected_inertia_kgm2(m) == pytest.approx(expected, rel=1e-12)
        assert p.side(m).input.inertia_kgm2 == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize('preset', sorted(FORCE))
@pytest.mark.parametrize('pair', PAIRS, ids=lambda p: f'{p[0]}-{p[1]}')
def test_closed_form_per_gear_pair(preset, pair):
    p = ideal_gearbox(preset)
    w_out = SPEED[preset] * (3.0 if pair[0] > pair[1] else 1.0)
    run = run_shifts(p, [pair], w_out, _ideal_plan(preset), mesh_angle_rad=0.0)
    rep = run.reports[0]
    assert rep['outcome'] == 'engaged', rep['outcome']
    i_from, i_to = p.ratio(pair[0]), p.ratio(pair[1])
    dw0 = w_out * (i_from / i_to - 1.0)
    # Without drag the input side keeps its speed from the pull-out to the engagement;
    # the presync (the detent pressing the ring on the cone) then takes some of it.
    assert rep['delta_omega_at_engage_start_rad_s'] == pytest.approx(dw0, rel=1e-6)
    assert 0.6 * abs(dw0) < abs(rep['delta_omega_at_sync_start_rad_s']) < abs(dw0)
    side = p.side(pair[1])
    t_ref = closed_forms.sync_time_s(side, FORCE[preset],
                                     rep['delta_omega_at_sync_start_rad_s'],
                                     p.reflected_inertia_kgm2(pair[1]))
    assert rep['sync_time_s'] == pytest.approx(t_ref, rel=1e-4)
    assert rep['sync_friction_work_j'] == pytest.approx(closed_forms.friction_work_j(
        p.reflected_inertia_kgm2(pair[1]), rep['delta_omega_at_sync_start_rad_s']), rel=1e-4)
    assert rep['synchronizer'] == f'{2 * ((pair[1] - 1) // 2) + 1}/{2 * ((pair[1] - 1) // 2) + 2}'
    assert rep['side'] == ('a' if pair[1] % 2 else 'b')
    assert set(GEARBOX_REPORT_KEYS) <= set(rep)
    assert rep['gearbox_energy_balance_error'] < 1e-3


def test_clutch_drag_lengthens_a_downshift_and_a_strong_one_blocks_it():
    # The engine near idle holds the input side back through the open clutch's drag.
    plan = _ideal_plan('passenger_car_6speed')
    reps = [run_shifts(ideal_gearbox(clutch__drag_torque_nm=drag), [(3, 2)], 60.0, plan,
                       mesh_angle_rad=0.0).reports[0] for drag in (0.0, 1.5, 5.0)]
    assert reps[0]['outcome'] == reps[1]['outcome'] == 'engaged'
    assert reps[1]['sync_time_s'] > 1.05 * reps[0]['sync_time_s']
    # 5 N m at the input is 10 N m at the idler of 2nd, more than the index torque of
    # 300 N on the ring chamfers (about 6 N m): the ring stays blocked, the lever too.
    assert reps[2]['outcome'] == 'sync_timeout'


def _neutral_box(**over):
    p = load_gearbox_preset('passenger_car_6speed', over).params
    return Gearbox(p, 40.0, gear=None, seed=1)


def test_selector_moves_only_in_neutral_and_between_planes_no_rail_moves():
    box = Gearbox(load_gearbox_preset('passenger_car_6speed').params, 40.0, gear=3)
    y0 = box.selector.position_m
    for _ in range(200):                       # in gear: the select axis is locked
        box.step(1e-3, GearboxInputs(select_force_n=40.0, clutch=0.0))
    assert box.selector.position_m == y0 and box.phase == 'engaged'
    box = _neutral_box()
    half = 0.5 * box.p.selector.plane_spacing_m
    spring = box.p.selector.centring_stiffness_n_per_m
    for _ in range(400):                       # hold the finger between the 3/4 and 5/6 planes
        box.step(1e-3, GearboxInputs(select_force_n=spring * half, clutch=0.0))
    assert box.selector.selected() is None
    for _ in range(300):                       # the shift axis is blocked by the gate
        box.step(1e-3, GearboxInputs(shift_force_n=100.0, select_force_n=spring * half,
                                     clutch=0.0))
        assert box.rail_positions_m() == [0.0, 0.0, 0.0] and box.phase == 'neutral'


def test_interlock_never_two_rails_out_of_neutral_under_random_forces():
    import random
    rng = random.Random(7)
    box = _neutral_box()
    u, moved_while_out, engaged, stuck = GearboxInputs(), 0, set(), 0
    for _ in range(6000):
        # A new random hand on the knob whenever the gearbox rests (neutral or in gear);
        # a shift that does not finish (e.g. the clutch closed) is pulled back.
        stuck = stuck + 1 if box.phase in ('engaging', 'clash') else 0
        if box.phase in ('neutral', 'engaged') and rng.random() < 0.02:
            u = GearboxInputs(rng.uniform(-120, 120), rng.uniform(-40, 40),
                              rng.choice((0.0, 0.0, 1.0)))
        elif stuck == 300:
            u = GearboxInputs(-60.0 if u.shift_force_n > 0 else 60.0, u.select_force_n, 0.0)
        y0 = box.selector.position_m
        box.step(1e-3, u)
        assert box.status == 'running', box.message
        rails = box.rail_positions_m()
        assert sum(1 for r in rails if r != 0.0) <= 1
        if any(rails) and box.selector.position_m != y0:
            moved_while_out += 1
        if box.phase == 'engaged':
            engaged.add(box.gear)
    assert moved_while_out == 0
    assert len(engaged) >= 2          # the random hand found more than one gear


@pytest.mark.xfail(strict=True, reason='kernel: a returning sleeve pushed forward again '
                   'passes ring and dogs to the end stop (clash at 89 rad/s), and pulling '
                   'it back then loops end stop / pull back until the cascade limit')
def test_kernel_return_pushed_forward_then_pulled_back_does_not_fail():
    from synchro_ros.model import Command, InitialState, Synchronizer
    sync = Synchronizer(initial=InitialState(300.0, 210.0), mesh_angle_rad=0.1)
    for force, steps in ((60.0, 30), (-60.0, 8), (100.0, 300), (-30.0, 300)):
        for _ in range(steps):
            sync.step(1e-4, Command(force))
    assert sync.status == 'running', sync.message


def test_pull_out_free_with_the_clutch_open_refused_closed_and_driving():
    p = load_gearbox_preset('passenger_car_6speed').params
    free = Gearbox(p, 60.0, gear=2)
    phases = set()
    for _ in range(200):    # 15 N at the knob, 81 N at the sleeve: out and on into 1st
        phases.add(free.step(1e-3, GearboxInputs(shift_force_n=15.0, clutch=0.0)).phase)
    assert {'pull_out', 'crossing', 'neutral'} <= phases
    held = Gearbox(p, 60.0, gear=2)
    for _ in range(300):    # driving: the clutch damper winds up to the engine torque
        held.step(1e-3, GearboxInputs(clutch=1.0, throttle_nm=150.0))
    for _ in range(500):
        held.step(1e-3, GearboxInputs(shift_force_n=70.0, clutch=1.0, throttle_nm=150.0))
    assert held.phase == 'engaged' and held.sleeve.resistance_n > 0.9 * 6 * 70.0
    run = run_shifts(p, [(2, 3), (3, 4)], 60.0, ShiftPlan(clutch_level=1.0, throttle_nm=150.0))
    assert [r['outcome'] for r in run.reports] == ['pull_out_blocked', 'not_run']
    assert run.reports[0]['pull_out_force_n'] > 378.0


def test_clutch_left_closed_off_throttle_upshift_is_slower_downshift_fails():
    p = load_gearbox_preset('passenger_car_6speed').params
    open_, closed = (run_shifts(p, [(2, 3)], 60.0, ShiftPlan(clutch_level=level),
                                mesh_angle_rad=0.0).reports[0] for level in (0.0, 1.0))
    assert open_['outcome'] == 'engaged'
    assert closed['outcome'] != 'engaged' or closed['sync_time_s'] > 3 * open_['sync_time_s']
    down = run_shifts(p, [(3, 2)], 60.0, ShiftPlan(clutch_level=1.0)).reports[0]
    assert down['outcome'] in ('sync_timeout', 'clash')


@pytest.mark.parametrize('over, text', [
    ({'gearbox.ratios': [1.0, 2.0]}, 'must fall strictly'),
    ({'gearbox.idler_inertias_kgm2': [0.001]}, 'one per gear'),
    ({'gearbox.ratios': [25.0, 1.0]}, 'out of range'),
    ({'input.inertia_kgm2': 0.1}, 'derived'),
    ({'gear_9.cone.count': 2}, 'does not have'),
    ({'gear_1.detent.count': 2}, 'overrides only'),
    ({'gear_1.cone.count': 7}, 'gear 1'),
    ({'clutch.damper_stiffness_nm_per_rad': 1e5}, 'too stiff'),
    ({'clutch.damper_damping_nms_per_rad': 0.1}, 'must lie in'),
    ({'clutch.drag_torque_nm': 5.0, 'clutch.capacity_nm': 2.0}, 'must not exceed'),
    ({'gearbox.drag_table_torque_nm': [1.0]}, 'row'),
    ({'selector.neutral_plane': 5}, 'below the number of sleeves'),
    ({'engine.nonsense': 1}, 'unknown'),
])
def test_bad_parameters_are_one_line_config_errors(over, text):
    with pytest.raises(ConfigError) as err:
        load_gearbox_preset('passenger_car_6speed', over)
    assert text in str(err.value) and '\n' not in str(err.value)


def test_parameters_round_trip_through_their_mapping():
    p = load_gearbox_preset('heavy_truck_gearbox').params
    again = GearboxParams.from_mapping(p.to_mapping())
    assert again.to_mapping() == p.to_mapping()
    assert again.side(1).cone.count == 3 and again.side(3).cone.count == 2


def test_bad_step_inputs_are_refused():
    box = _neutral_box()
    for u in (GearboxInputs(shift_force_n=math.nan), GearboxInputs(clutch=1.5),
              GearboxInputs(select_force_n=math.inf)):
        with pytest.raises(ConfigError):
            box.step(1e-3, u)
    with pytest.raises(ConfigError):
        box.step(-1.0)


def test_model_doc_lists_every_gearbox_parameter():
    from dataclasses import fields
    from pathlib import Path
    from synchro_ros.model.gearbox_params import _OWN
    doc = (Path(__file__).resolve().parents[1] / 'docs' / 'model.md').read_text()
    missing = [f'model.{name}.{f.name}' for name, group in _OWN for f in fields(group)
               if f'`model.{name}.{f.name}`' not in doc]
    assert not missing
