"""Invariants over a seeded fuzz of gearbox shifts (both presets, every kind of shift)."""

import math
import random

import pytest

from synchro_ros.io.gearbox_config import load_gearbox_preset
from synchro_ros.model.gearbox import Gearbox
from synchro_ros.model.gearbox_runner import _Driver, ShiftPlan
from synchro_ros.model.state import E_CONE, E_DAMP, E_DRAG, E_FRIC, E_IMPACT, X_SL

RUNS = 250
PRESETS = {'passenger_car_6speed': (20.0, 120.0, 40.0, 100.0),
           'heavy_truck_gearbox': (8.0, 60.0, 100.0, 200.0)}   # output speeds, knob forces
LEDGERS = (E_CONE, E_DRAG, E_FRIC, E_DAMP, E_IMPACT)
_PARAMS = {}


def _case(k):
    rng = random.Random(1000 + k)
    preset = rng.choice(sorted(PRESETS))
    lo, hi, f_lo, f_hi = PRESETS[preset]
    a = rng.randint(1, 6)
    b = rng.choice([g for g in range(1, 7) if g != a])
    drag = rng.choice((0.0, 0.0, rng.uniform(0.0, 5.0)))
    key = (preset, round(drag, 6))
    if key not in _PARAMS:
        _PARAMS[key] = load_gearbox_preset(preset, {'clutch.drag_torque_nm': drag}).params
    plan = ShiftPlan(knob_force_n=rng.uniform(f_lo, f_hi),
                     clutch_level=rng.choice((0.0, 0.0, 0.0, 1.0)),
                     throttle_nm=rng.choice((0.0, 0.0, 50.0)), max_shift_s=0.8, settle_s=0.02)
    return _PARAMS[key], (a, b), rng.uniform(lo, hi) / max(a, b) * 2.0, plan, rng


def _losses(box):
    led, y = box.ledger, box.sync.y
    return (led.kernel_loss + sum(float(y[i]) for i in LEDGERS),
            led.engine_loss, led.sleeve_loss)


def test_invariants_over_a_seeded_fuzz_of_gearbox_shifts():
    outcomes = {}
    for k in range(RUNS):
        params, shift, w_out, plan, rng = _case(k)
        box = Gearbox(params, w_out, gear=shift[0], seed=k)
        driver = _Driver(box, shift, plan)
        before, t0, report = _losses(box), box.t, None
        while driver.stage != 'done' and box.t - t0 < plan.max_shift_s:
            step = box.step(plan.sample_s, driver.inputs())
            assert box.status == 'running', (k, box.message)
            assert all(map(math.isfinite, box.sync.y.tolist())) and math.isfinite(box.w_e)
            travel = params.synchro.sleeve.travel_m + 1e-4
            assert -1e-4 <= float(box.sync.y[X_SL]) <= travel, k
            rails = box.rail_positions_m()
            assert all(abs(r) <= travel for r in rails), k
            assert sum(1 for r in rails if r) <= 1, k
            now = _losses(box)
            # Every dissipation only grows (a kernel switch banks its ledger, it is kept).
            assert all(b - a >= -1e-9 for a, b in zip(before, now)), (k, before, now)
            before = now
            for rep in step.reports:
                report = report or rep
                if rep['outcome'] == 'clash':
                    driver.stage, driver.t_stage = 'back', box.t
            driver.advance()
        report = report or box.close_shift('timeout')
        outcomes[report['outcome']] = outcomes.get(report['outcome'], 0) + 1
        assert report['gearbox_energy_balance_error'] < 1e-2, (k, report)
        if report['energy_balance_error'] is not None:
            assert report['energy_balance_error'] < 1e-2, (k, report)
    # The fuzz reaches engagements and the failures of a closed clutch alike.
    assert outcomes.get('engaged', 0) > RUNS // 2
    assert len(outcomes) >= 2, outcomes


@pytest.mark.parametrize('k', [3, 17])
def test_a_fuzz_case_is_reproducible(k):
    runs = []
    for _ in range(2):
        params, shift, w_out, plan, _ = _case(k)
        box = Gearbox(params, w_out, gear=shift[0], seed=k)
        driver = _Driver(box, shift, plan)
        while driver.stage != 'done' and box.t < plan.max_shift_s:
            box.step(plan.sample_s, driver.inputs())
            driver.advance()
        runs.append(box.sync.y.tolist() + [box.w_e, box.t])
    assert runs[0] == runs[1]
