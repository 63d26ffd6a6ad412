"""Batch engine against the single-run model: the same report, figure by figure."""

import itertools
import math

import pytest

from synchro_ros.errors import ConfigError
from synchro_ros.io.config import load_preset
from synchro_ros.model import InitialState, make_profile, simulate
from synchro_ros.model.batch import simulate_batch
from synchro_ros.model.derived import Derived

REL, ABS = 1e-6, 1e-9

OPTIONS = (
    {},
    {'cone.count': 2, 'detent.kind': 'ball'},
    {'cone.count': 3, 'linkage.stiffness_n_per_m': 0.0, 'ring.axial_stiffness_n_per_m': 2e7},
    {'cone.friction_slope_s_per_rad': 0.0004, 'ring.boost_angle_deg': 20.0},
    {'cone.friction_table_slip_rad_s': [0.0, 20.0, 100.0],
     'cone.friction_table_mu': [0.12, 0.1, 0.09]},
)


def mesh_angles(params):
    """Return one mesh angle per mesh situation (as test_model_phases does)."""
    d = Derived(params)
    pitch = d.dog_pitch_rad
    r = params.chamfer.gear_radius_m
    return {'straight': 0.0, 'flank_forward': 0.25 * pitch, 'flank_backward': 0.75 * pitch,
            'tip_to_tip': 0.5 * pitch + 0.5 * d.land_half_width_m / r}


def assert_same(batch, single, label=''):
    """Assert equal keys, equal strings/bools/None and numbers within REL (ABS near 0)."""
    if single is None or batch is None:
        assert batch is None and single is None, label
        return
    assert set(batch) == set(single), label
    for key, ref in single.items():
        got = batch[key]
        if ref is None or isinstance(ref, (bool, str)):
            assert got == ref, f'{label} {key}: {got!r} != {ref!r}'
        else:
            assert got == pytest.approx(ref, rel=REL, abs=ABS), f'{label} {key}'


def check(cases, profile='step', rate=2000.0, **kw):
    """Run ``cases`` (params, force, initial, mesh) as one batch and one by one."""
    params, forces, inis, meshes = zip(*cases)
    reports = simulate_batch(list(params), list(forces), list(inis), list(meshes), profile,
                             rate, **kw)
    assert len(reports) == len(cases)
    rates = rate if isinstance(rate, (list, tuple)) else [rate] * len(cases)
    for k, (case, rep) in enumerate(zip(cases, reports)):
        p, force, ini, mesh = case
        ref = simulate(p, make_profile(profile, force, rates[k]), ini, mesh, **kw).report
        assert_same(rep, ref, f'run {k} force={force} {ini}')
    return reports


def directions(pr):
    """Return the preset's upshift and a downshift from the same output speed."""
    ini = pr.initial
    down = InitialState(0.7 * ini.output_speed_rad_s, ini.output_speed_rad_s)
    return {'up': ini, 'down': down}


def test_presets_directions_and_mesh_situations_in_one_mixed_batch():
    cases = []
    for preset in ('passenger_car', 'heavy_truck'):
        pr = load_preset(preset)
        for ini in directions(pr).values():
            for angle in mesh_angles(pr.params).values():
                cases.append((pr.params, pr.knob_force_n, ini, angle))
    reports = check(cases)
    assert {r['mesh_situation'] for r in reports} == set(mesh_angles(pr.params))
    assert all(r['completed'] for r in reports)


@pytest.mark.parametrize('preset', ('passenger_car', 'heavy_truck'))
def test_model_options_cone_counts_detents_friction_laws(preset):
    cases = []
    for over, direction in itertools.product(OPTIONS, ('up', 'down')):
        pr = load_preset(preset, over)
        cases.append((pr.params, pr.knob_force_n, directions(pr)[direction],
                      mesh_angles(pr.params)['flank_forward']))
    check(cases)


def test_sweeps_of_inertia_force_and_speed_difference():
    pr = load_preset('passenger_car')
    angle = mesh_angles(pr.params)['tip_to_tip']
    cases = [(load_preset('passenger_car', {'input.inertia_kgm2': j}).params, pr.knob_force_n,
              pr.initial, angle) for j in (0.005, 0.01, 0.02)]
    cases += [(pr.params, force, pr.initial, angle) for force in (40.0, 55.0, 100.0)]
    cases += [(pr.params, pr.knob_force_n, InitialState(210.0 + dw, 210.0), angle)
              for dw in (-60.0, 30.0, 150.0)]
    reports = check(cases)
    times = [r['sync_time_s'] for r in reports[:3]]
    assert times == sorted(times)


def test_ramp_profile_with_a_rate_per_run():
    pr = load_preset('passenger_car')
    angles = list(mesh_angles(pr.params).values())
    cases = [(pr.params, pr.knob_force_n, pr.initial, a) for a in angles]
    check(cases, 'ramp', [500.0, 2000.0, 8000.0, 1e6])


def test_clash_abort_and_fallback_runs_agree():
    weak = load_preset('passenger_car', {'chamfer.ring_pointing_angle_deg': 75.0}).params
    lax = load_preset('passenger_car', {'chamfer.ring_pointing_angle_deg': 80.0,
                                        'gear.clash_speed_threshold_rad_s': 200.0}).params
    pr = load_preset('passenger_car')
    angle = mesh_angles(pr.params)['flank_backward']
    reports = check([
        (weak, 70.0, pr.initial, angle),                               # blocking lost: clash
        (lax, 20.0, pr.initial, angle),                                # pulled back: aborted
        (pr.params, 70.0, InitialState(210.0, 210.0), angle),          # ring not indexed
        (pr.params, -10.0, pr.initial, angle),                         # never starts
        (pr.params, 70.0, pr.initial, None),                           # drawn mesh angle
    ], duration_s=0.5)
    assert [r and r['outcome'] for r in reports[:2]] == ['clash', 'aborted']
    assert reports[3] is None


def test_runs_that_do_not_end_in_time_are_none_in_both():
    pr = load_preset('passenger_car')
    massless = load_preset('passenger_car', {'linkage.mass_kg': 0.0}).params
    angle = mesh_angles(pr.params)['straight']
    reports = check([(pr.params, 70.0, pr.initial, angle), (massless, 70.0, pr.initial, angle),
                     (pr.params, 200.0, pr.initial, angle)], duration_s=0.1)
    assert reports[0] is None and reports[1] is None and reports[2] is not None


def test_scalars_broadcast_and_equal_runs_give_equal_reports():
    pr = load_preset('passenger_car')
    reports = simulate_batch(pr.params, pr.knob_force_n, pr.initial, [0.0, 0.0, 0.05])
    assert reports[0] == reports[1]
    assert reports[2]['mesh_angle_rad'] == 0.05


def test_bad_inputs_are_config_errors():
    pr = load_preset('passenger_car')
    with pytest.raises(ConfigError, match='mesh_angle_rad'):
        simulate_batch(pr.params, 70.0, pr.initial, [0.0, math.pi])
    with pytest.raises(ConfigError, match='profile'):
        simulate_batch(pr.params, 70.0, pr.initial, 0.0, profile='sine')
    with pytest.raises(ConfigError, match='lengths|entries'):
        simulate_batch([pr.params] * 2, [70.0] * 3, pr.initial, 0.0)
    with pytest.raises(ConfigError, match='sample_s'):
        simulate_batch(pr.params, 70.0, pr.initial, 0.0, sample_s=0.0)
