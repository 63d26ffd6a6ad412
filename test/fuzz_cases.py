"""
Seeded property fuzz of the model: random shifts and the invariants each must keep.

Random shifts over the typical ranges of real cars and trucks, or over the
parameters' full ranges.

``typical_case(rng)`` draws one car or truck shift inside the ranges of the physics
brief (docs/model.md "Invariants"); ``full_range_case(rng)`` starts from one and
redraws three parameters over their whole declared range.  ``defects(case)`` runs the
shift and returns the names of what went wrong (empty: all invariants held).
``benchmarks/fuzz_rates.py`` prints the share of runs with each defect.
"""

from dataclasses import dataclass, field
import json
import math
import pathlib
from typing import Any, Dict, FrozenSet, List, Optional

import numpy as np

from synchro_ros.errors import ConfigError
from synchro_ros.io.config import load_preset
from synchro_ros.model import (InitialState, param_specs, Phase, RampProfile, simulate,
                               StepProfile, VelocityProfile)
from synchro_ros.model.invariants import (ENERGY_TOL, LEDGER_EPS_J, LEDGERS,
                                          phase_step_allowed, SLEEVE_EPS_M)

DEFECTS = ('exception', 'failed', 'not_ended', 'sleeve_travel', 'ledger', 'energy',
           'phase_order', 'sync_time_missing')


@dataclass
class Case:
    """One fuzzed shift: preset, overrides, speeds, command and mesh angle."""

    preset: str
    overrides: Dict[str, Any]
    input_speed: float
    output_speed: float
    knob_force_n: float
    mesh_fraction: float          # mesh angle as a fraction of one dog pitch
    profile: str = 'step'         # step, ramp or velocity
    velocity_m_s: float = 0.1
    duration_s: float = 2.0
    notes: List[str] = field(default_factory=list)

    def cli(self) -> str:
        """Return the case as ``synchro_sim`` options (for a failure message)."""
        sets = ' '.join(f'--set model.{k}={v!r}' for k, v in self.overrides.items())
        return (f'--preset {self.preset} --input-speed {self.input_speed!r} --output-speed '
                f'{self.output_speed!r} --force {self.knob_force_n!r} {sets}')


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _log(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def typical_case(rng: np.random.Generator) -> Case:
    """Draw one shift inside the typical car or truck ranges."""
    truck = rng.random() < 0.35
    u = lambda lo, hi: _u(rng, lo, hi)       # noqa: E731
    lg = lambda lo, hi: _log(rng, lo, hi)    # noqa: E731
    travel = u(0.010, 0.015) if truck else u(0.008, 0.011)
    base = 0.013 if truck else 0.009
    ratio, eff = (18.0, 0.92) if truck else (u(5.0, 8.0), u(0.85, 0.95))
    gamma, mu_d = u(38.0, 52.0), u(0.05, 0.15)
    release = u(100.0, 300.0) if truck else u(50.0, 150.0)
    n_det = 4 if truck else 3
    k_det = release / (n_det * 0.003 * math.tan(math.radians(gamma) + math.atan(mu_d)))
    o: Dict[str, Any] = {
        'cone.half_angle_deg': u(6.0, 7.5) if truck else u(6.0, 7.0),
        'cone.mean_radius_m': u(0.050, 0.080) if truck else u(0.025, 0.045),
        'cone.friction_coefficient': u(0.08, 0.14) if truck else u(0.08, 0.12),
        'cone.oil_film_drag_nms': u(0.0, 0.005) if truck else u(0.0, 0.002),
        'chamfer.ring_pointing_angle_deg': u(100.0, 130.0),
        'chamfer.ring_friction_coefficient': u(0.06, 0.12),
        'chamfer.gear_pointing_angle_deg': u(100.0, 130.0),
        'chamfer.gear_friction_coefficient': u(0.06, 0.12),
        'input.inertia_kgm2': u(0.2, 1.5) if truck else u(0.002, 0.02),
        'input.drag_coulomb_nm': u(2.0, 10.0) if truck else u(0.1, 1.0),
        'input.drag_viscous_nms': u(0.0, 0.02) if truck else u(0.0, 0.002),
        'ring.mass_kg': u(0.2, 0.5) if truck else u(0.03, 0.1),
        'sleeve.mass_kg': u(1.0, 3.0) if truck else u(0.2, 0.6),
        'sleeve.travel_m': travel,
        'sleeve.ring_chamfer_position_m': (0.0030 if truck else 0.0022) * travel / base,
        'sleeve.gear_chamfer_position_m': (0.0070 if truck else 0.0050) * travel / base,
        'gear.dog_teeth': int(rng.integers(40, 61) if truck else rng.integers(27, 41)),
        'detent.ramp_angle_deg': gamma,
        'detent.friction_coefficient': mu_d,
        'detent.spring_stiffness_n_per_m': k_det,
        'linkage.ratio': ratio,
        'linkage.efficiency': eff,
        'linkage.stiffness_n_per_m': lg(3e5, 3e7) if truck else lg(1e5, 1e7),
        'ring.axial_stiffness_n_per_m': 0.0 if rng.random() < 0.5 else lg(1e6, 1e8),
    }
    o['cone.static_friction_coefficient'] = o['cone.friction_coefficient'] * u(1.05, 1.3)
    sleeve_force = u(1000.0, 4000.0) if truck else u(200.0, 800.0)
    w_in = u(80.0, 250.0) if truck else u(100.0, 400.0)
    r = rng.random()
    w_out = w_in if r < 0.1 else w_in * u(0.55, 1.5)
    profile = 'step' if rng.random() < 0.8 else ('ramp' if rng.random() < 0.5 else 'velocity')
    return Case('heavy_truck' if truck else 'passenger_car', o, w_in, w_out,
                sleeve_force / (ratio * eff), float(rng.random()), profile,
                u(0.05, 0.2))


def full_range_case(rng: np.random.Generator, n_params: int = 3) -> Case:
    """Draw a typical case and redraw ``n_params`` numeric parameters over their range."""
    case = typical_case(rng)
    specs = [s for s in param_specs() if not s.choices and not isinstance(s.default, tuple)
             and not s.key.startswith('model.numerics')]
    for i in rng.choice(len(specs), size=n_params, replace=False):
        s = specs[int(i)]
        lo, hi = float(s.min), float(s.max)
        if lo > 0.0 and hi / lo > 100.0:
            v = _log(rng, lo, hi)
        elif lo == 0.0 and hi > 100.0 and rng.random() < 0.7:
            v = _log(rng, 1e-3 * hi if hi > 1e3 else 1e-3, hi)
        else:
            v = _u(rng, lo, hi)
        if isinstance(s.default, int) and not isinstance(s.default, bool):
            v = int(round(v))
        key = s.key[len('model.'):]
        case.overrides[key] = v
        case.notes.append(key)
    return case


@dataclass
class Outcome:
    """What running a case gave: defects found, or why it was not run."""

    defects: FrozenSet[str]
    rejected: Optional[str] = None   # the ConfigError of an invalid case
    detail: str = ''
    report: Optional[dict] = None
    unfinished: bool = False         # did not end but at rest (``at_rest``): no defect


SLOW_FACTOR = 5.0   # a run still moving at its end is run again this much longer


def run_case(case: Case) -> Outcome:
    """
    Run ``case`` and check every invariant on its samples and events.

    A run that did not end within ``case.duration_s`` and is still moving is run again
    ``SLOW_FACTOR`` times longer: if it then ends or comes to rest it was only slow
    (``unfinished``, no defect: a heavy gear, a weak force), else it is ``not_ended``.
    """
    try:
        p = load_preset(case.preset, case.overrides).params
        res = _simulate(case, p, case.duration_s)
        out = judge(res, p.sleeve.travel_m)
        if out.defects == {'not_ended'}:
            longer = judge(_simulate(case, p, SLOW_FACTOR * case.duration_s), p.sleeve.travel_m)
            if not longer.defects:
                return Outcome(frozenset(), detail=f'slow: {longer.detail or "ends later"}',
                               report=longer.report, unfinished=True)
            return longer
        return out
    except ConfigError as err:
        return Outcome(frozenset(), rejected=str(err))
    except Exception as err:   # noqa: B902 - a traceback is the defect we count
        return Outcome(frozenset({'exception'}), detail=f'{type(err).__name__}: {err}')


def _simulate(case: Case, p: Any, duration_s: float) -> Any:
    pitch = 2.0 * math.pi / p.gear.dog_teeth
    mode = 'velocity' if case.profile == 'velocity' else 'force'
    profile = {'step': StepProfile(case.knob_force_n),
               'ramp': RampProfile(case.knob_force_n, 3.0 * case.knob_force_n / 0.1),
               'velocity': VelocityProfile(case.velocity_m_s)}[case.profile]
    return simulate(p, profile, InitialState(case.input_speed, case.output_speed),
                    case.mesh_fraction * pitch * 0.999999, duration_s=duration_s,
                    actuation_mode=mode)


def judge(res: Any, travel_m: float) -> Outcome:
    found, detail = set(), []
    unfinished = False
    if res.status != 'running':
        found.add('failed')
        detail.append(res.message)
    elif res.report is None:
        if at_rest(res):
            unfinished = True   # the force is too weak for this configuration
            detail.append(f'at rest in {Phase(int(res.phase[-1])).public_name}')
        else:
            found.add('not_ended')
    x = res.states['sleeve_position_m']
    finite = np.isfinite(x)
    if np.any((x[finite] < -SLEEVE_EPS_M) | (x[finite] > travel_m + SLEEVE_EPS_M)):
        found.add('sleeve_travel')
        detail.append(f'sleeve in [{np.nanmin(x):.4g}, {np.nanmax(x):.4g}] m')
    for name in LEDGERS:
        e = res.states[name]
        ok = np.isfinite(e)
        e = e[ok]
        drop = e[:-1] - e[1:] - LEDGER_EPS_J - 1e-9 * np.abs(e[:-1])
        if e.size > 1 and np.any(drop > 0.0):
            found.add('ledger')
            detail.append(f'{name} decreased by {float(np.max(drop)):.3g} J')
    for ev in res.events:
        if not phase_step_allowed(ev.from_phase, ev.to_phase):
            found.add('phase_order')
            detail.append(f'{ev.from_phase.public_name} -> {ev.to_phase.public_name}')
    rep = res.report
    if rep is not None:
        if rep['energy_balance_error'] > ENERGY_TOL:
            found.add('energy')
            detail.append(f'energy error {rep["energy_balance_error"]:.3g}')
        if rep['completed'] and rep['sync_time_s'] is None:
            found.add('sync_time_missing')
    return Outcome(frozenset(found), detail='; '.join(detail), report=rep,
                   unfinished=unfinished)


REST_WINDOW_S = 0.5      # a run that did not end is at rest if, over its last 0.5 s,
REST_SPEED_M_S = 1e-4    # no transition happened and the sleeve moved slower than this


def at_rest(res: Any) -> bool:
    """
    Return True if a run that did not end had come to rest (not a defect).

    No transition in its last ``REST_WINDOW_S`` and the sleeve still: the force is too
    weak to go on (below the neutral holding force, held by the detent, or a cone
    torque below the drag keeps the speeds apart), a state the physics allows.
    """
    t_end = res.time_s[-1]
    if t_end < REST_WINDOW_S or any(ev.time_s > t_end - REST_WINDOW_S for ev in res.events):
        return False
    late = res.time_s > t_end - REST_WINDOW_S
    return bool(np.max(np.abs(res.states['sleeve_velocity_m_s'][late])) < REST_SPEED_M_S)


def phase_reached(res: Any, phase: Phase) -> bool:
    """Return True if the run ever entered ``phase``."""
    return any(ev.to_phase == phase for ev in res.events)


REGRESSIONS = pathlib.Path(__file__).resolve().parent / 'fixtures' / 'fuzz_regressions.json'


def regression_case(name: str) -> Case:
    """Return the fuzz shift ``name`` of ``fixtures/fuzz_regressions.json``."""
    return Case(**json.loads(REGRESSIONS.read_text(encoding='utf-8'))[name])
