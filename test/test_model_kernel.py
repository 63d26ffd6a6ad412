"""The compiled kernel: its fast paths agree exactly with stepping one call at a time."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from synchro_ros.errors import ConfigError
from synchro_ros.io.config import load_preset
from synchro_ros.model import (Command, FORCE_NAMES, make_profile, Phase, RampProfile, simulate,
                               StepProfile, Synchronizer, VelocityProfile)
from synchro_ros.model import jit, layout
from synchro_ros.model.dynamics import in_dog_contact
from synchro_ros.model.scenario import Scenario
from synchro_ros.model.signs import direction, signum
from synchro_ros.model.state import Force, V_SL
from synchro_ros.model.transitions import EVENTS, GUARD_TABLE

CAR = load_preset('passenger_car')


def _as_python_profile(profile):
    """Hide ``series`` so that simulate() steps the profile sample by sample."""
    return lambda t, phase: profile(t, phase)


@pytest.mark.parametrize('profile,mode', [
    (StepProfile(70.0), 'force'), (StepProfile(40.0), 'force'),
    (RampProfile(70.0, 900.0), 'force'), (VelocityProfile(0.05), 'velocity')])
def test_sampling_in_the_kernel_equals_sample_by_sample(profile, mode):
    args = {'params': CAR.params, 'initial': CAR.initial, 'mesh_angle_rad': 0.1,
            'actuation_mode': mode}
    fast = simulate(profile=profile, **args)
    slow = simulate(profile=_as_python_profile(profile), **args)
    assert fast.report == slow.report and fast.report is not None
    assert np.array_equal(fast.time_s, slow.time_s)
    assert np.array_equal(fast.phase, slow.phase)
    for name in fast.states:
        assert np.array_equal(fast.states[name], slow.states[name]), name
    for name in FORCE_NAMES:
        assert np.array_equal(fast.forces[name], slow.forces[name]), name
    assert fast.events == slow.events and fast.commands == slow.commands


def test_advance_equals_step_and_leaves_forces_at_the_end_state():
    a, b = Synchronizer(CAR.params, CAR.initial, 0.05), Synchronizer(CAR.params, CAR.initial,
                                                                     0.05)
    for _ in range(200):
        res = a.step(1e-3, Command(70.0))
        b.advance(1e-3, 70.0)
        assert res.state == tuple(b.y.tolist()) and res.forces == b.f
        assert res.events == b.events and res.report == b.report
    probe = Synchronizer(CAR.params, CAR.initial, 0.05)
    probe.y[:], probe.phase = b.y, b.phase
    for name in ('returning', 'cone_stuck', 'detent_released', 'ring_mode', 'slip_sign',
                 'index_sign', 'mesh_offset_rad', 'knob_force_n', 'ring_deflection_m'):
        setattr(probe, name, getattr(b, name))
    probe.evaluate()
    assert probe.f == b.f     # the forces returned are those of the end state


def test_non_finite_sampled_command_is_refused_before_stepping():
    sync = Synchronizer(CAR.params, CAR.initial, 0.05)
    n = 5
    out = (np.empty(n + 1), np.empty(n + 1, dtype=np.int64), np.empty((n + 1, sync.y.size)),
           np.empty((n + 1, len(FORCE_NAMES))))
    knob = np.full(n, 70.0)
    knob[3] = math.nan
    with pytest.raises(ConfigError, match='sample 3'):
        k = 0
        while k < n:
            k = sync.advance_samples(1e-3, knob, np.zeros(n), k, n, out)
    assert sync.t == pytest.approx(3e-3)   # samples 0..2 were stepped, 3 was not


def test_guard_table_follows_the_event_table():
    for phase, events in EVENTS.items():
        row = GUARD_TABLE[phase]
        assert list(row[:len(events)]) == [gid for _, gid, _ in events]
        assert (row[len(events):] == -1).all()
    assert set(EVENTS) == set(Phase)


def test_kernel_is_compiled_and_plain_python_gives_the_same_shift():
    assert jit.COMPILED
    code = ('import json; from synchro_ros.io.config import load_preset; '
            'from synchro_ros.model import simulate, StepProfile; '
            "pr = load_preset('passenger_car'); "
            'r = simulate(pr.params, StepProfile(70.0), pr.initial, 0.05).report; '
            'print(json.dumps(r))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=600, env=dict(os.environ, NUMBA_DISABLE_JIT='1'))
    assert out.returncode == 0, out.stderr
    python = json.loads(out.stdout)
    compiled = simulate(CAR.params, StepProfile(70.0), CAR.initial, 0.05).report
    assert python.keys() == compiled.keys()
    for key, value in compiled.items():
        if isinstance(value, float):
            assert python[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key
        else:
            assert python[key] == value, key


def test_kernel_slots_and_numbers_come_from_the_enums():
    # The kernel compares with Phase and RingMode members and indexes with the slot
    # classes; the tables around them must follow the same enums.
    actuation = [layout.Par.VELOCITY_MODE, layout.Par.ELASTIC_LINKAGE, layout.Par.SWING_STEP]
    assert list(layout._PACK) + actuation == list(layout.Par)
    for slots in (layout.Par, layout.Mode, layout.Cmd, layout.Aux, layout.Peak, Force):
        assert [int(s) for s in slots] == list(range(len(slots))), slots
    assert FORCE_NAMES == tuple(f.name.lower() for f in Force)
    assert layout.RING_MODES == ('hub', 'free', 'gear')
    assert [int(m) for m in layout.RingMode] == [0, 1, 2]
    assert len(GUARD_TABLE) == len(Phase) and list(Phase) == list(range(len(Phase)))
    sync = Synchronizer(CAR.params, CAR.initial, 0.05)
    assert sync.P[layout.Par.J1] == CAR.params.input.inertia_kgm2
    assert sync.P[layout.Par.VELOCITY_MODE] == 0.0
    assert sync.j_hub_ring == CAR.params.output.inertia_kgm2 + CAR.params.ring.inertia_kgm2
    for name in layout.RING_MODES:
        sync.ring_mode = name
        assert layout.RingMode(int(sync.M[layout.Mode.RING_MODE])).name.lower() == name
    for phase in Phase:
        sync.phase = phase
        assert sync.M[layout.Mode.PHASE] == phase
        assert in_dog_contact(int(phase)) == (phase in (
            Phase.SECOND_BUMP_START, Phase.GEAR_TURNING, Phase.LAST_FREE_FLY))


def test_signum_is_zero_at_zero_and_direction_is_never_zero():
    assert [signum(x) for x in (-2.0, 0.0, 3.0)] == [-1.0, 0.0, 1.0]
    assert [direction(x) for x in (-2.0, 0.0, 3.0)] == [-1.0, 1.0, 1.0]


def test_energy_in_every_phase_with_and_without_the_state_argument():
    # Without an argument energy_j uses the current state: also in the contact phases
    # 6 to 8, where it once failed to compile (a list passed to the kernel).
    sync = Synchronizer(CAR.params, CAR.initial, 0.05)
    seen = set()
    for _ in range(400):
        sync.advance(1e-3, 70.0)
        seen.add(sync.phase)
        assert sync.energy_j() == pytest.approx(sync.energy_j(sync.y.copy()), rel=1e-12)
        if sync.phase == Phase.ENGAGED:
            break
    assert {Phase.GEAR_TURNING, Phase.LAST_FREE_FLY, Phase.ENGAGED} <= seen


def test_energy_uses_the_mass_moving_with_the_sleeve():
    sync = Synchronizer(CAR.params, CAR.initial, 0.05)
    sync.y[:] = 0.0
    sync.y[V_SL] = 1.0
    d = sync.d
    sync.phase = Phase.FIRST_FREE_FLY
    assert sync.energy_j() == pytest.approx(0.5 * (d.sleeve_mass_kg + d.carried_mass_kg))
    sync.returning = True
    assert sync.energy_j() == pytest.approx(0.5 * d.sleeve_mass_kg)


def test_a_changed_kernel_source_empties_the_numba_cache(tmp_path):
    (tmp_path / 'layout.py').write_text('A = 1\n')
    cache = tmp_path / '__pycache__'
    cache.mkdir()
    assert not jit.drop_stale_cache(tmp_path)          # stamps the cache
    (cache / 'stepper.advance-1.py311.nbi').write_text('compiled with A = 1')
    assert not jit.drop_stale_cache(tmp_path)          # same sources: kept
    assert (cache / 'stepper.advance-1.py311.nbi').exists()
    (tmp_path / 'layout.py').write_text('A = 2\n')     # another module changed
    assert jit.drop_stale_cache(tmp_path)
    assert not list(cache.glob('*.nbi'))


def test_simulate_with_a_model_refuses_the_arguments_it_would_ignore():
    sync = Synchronizer(CAR.params, CAR.initial, 0.05)
    for kw in ({'params': CAR.params}, {'initial': CAR.initial}, {'mesh_angle_rad': 0.1},
               {'seed': 3}, {'actuation_mode': 'velocity'}):
        with pytest.raises(ConfigError, match=next(iter(kw))):
            simulate(model=sync, **kw)
        if 'params' not in kw:
            with pytest.raises(ConfigError, match=next(iter(kw))):
                simulate(scenario=Scenario(), **kw)
    assert simulate(model=sync, duration_s=0.01).status == 'running'
    assert Scenario(mesh_angle_rad=math.nan).mesh_angle_rad is None
    same = simulate(CAR.params, StepProfile(70.0), CAR.initial, 0.05)
    other = simulate(CAR.params, StepProfile(70.0), scenario=Scenario(CAR.initial, 0.05))
    assert same.report == other.report


def test_one_profile_builder_for_force_and_velocity_actuation():
    assert make_profile('ramp', 70.0, 900.0) == RampProfile(70.0, 900.0)
    assert make_profile('step', 70.0, actuation_mode='velocity',
                        sleeve_velocity_m_s=0.2) == VelocityProfile(0.2)
    with pytest.raises(ConfigError, match='profile'):
        make_profile('sine', 70.0)


def test_cold_cache_is_announced_once_with_the_compile_time(tmp_path, monkeypatch, capsys):
    import types
    from synchro_ros.model import stepper

    def fake_dispatcher(name, index):
        cache_file = types.SimpleNamespace(_index_path=str(index))
        return types.SimpleNamespace(__qualname__=name, _cache=types.SimpleNamespace(
            _cache_file=cache_file))
    (tmp_path / 'warm.nbi').write_text('')
    cold = [fake_dispatcher('warm', tmp_path / 'warm.nbi'),
            fake_dispatcher('cold', tmp_path / 'cold.nbi'), 3]
    assert jit.cold_entry_points(cold) == ['cold']
    warm = [stepper.advance, stepper.advance_samples]
    assert jit.cold_entry_points(warm) == []          # make install warmed them
    compiled = []
    monkeypatch.setattr(jit, '_first_use_checked', False)
    monkeypatch.setattr(jit, 'COMPILED', True)
    jit.compile_once_noting(cold, lambda: compiled.append(1))
    jit.compile_once_noting(cold, lambda: compiled.append(1))    # once a process
    err = capsys.readouterr().err.splitlines()
    assert compiled == [1] and len(err) == 2
    assert err[0].startswith('synchro_ros: compiling the numba kernel, about')
    assert 'once' in err[0] and err[1].startswith('synchro_ros: kernel compiled in ')
    monkeypatch.setattr(jit, '_first_use_checked', False)
    jit.compile_once_noting(warm, lambda: compiled.append(1))    # warm: silent
    assert compiled == [1] and capsys.readouterr().err == ''


def test_the_cached_kernel_loads_without_numba_registries():
    # numba's target refresh before a cache load imports its registries (numba.np.*,
    # scipy.linalg through the BLAS check): 0.15-0.35 s a start for nothing (jit.py).
    code = ('import sys; from synchro_ros.model.simulate import warm_up; warm_up(); '
            "print(sorted(m for m in ('numba.np.arraymath', 'scipy.linalg') "
            'if m in sys.modules))')
    for _ in range(2):    # the first run compiles if the cache is cold
        out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                             timeout=600)
        assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == '[]'


def test_a_compile_after_a_registry_free_cache_load_works(tmp_path):
    # A cached kernel function loaded without the registries, then one compiled that
    # needs them (an array method): numba's compiler refreshes the target itself.
    (tmp_path / 'kern.py').write_text(
        'from synchro_ros.model.jit import kernel\n\n\n'
        '@kernel\ndef twice(x):\n    return 2.0 * x\n\n\n'
        '@kernel\ndef total(a):\n    return a.sum()\n')
    run = ('import sys, numpy as np, kern; print(kern.twice(1.5)); '
           "'--sum' in sys.argv and print(sum(kern.twice.stats.cache_hits.values()), "
           "kern.total(np.arange(4.0)), 'numba.np.arraymath' in sys.modules)")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path)] + sys.path))
    outs = [subprocess.run([sys.executable, '-c', run] + args, capture_output=True,
                           text=True, timeout=300, env=env, cwd=tmp_path)
            for args in ([], ['--sum'])]
    assert [o.returncode for o in outs] == [0, 0], outs[1].stderr
    assert outs[1].stdout.split() == ['3.0', '1', '6.0', 'True']   # loaded, then compiled
    assert list((tmp_path / '__pycache__').glob('kern.twice-*.nbi'))
