"""
Batch simulation: many shifts at once, the same model over arrays of runs.

``simulate_batch`` gives every run the report that ``simulate`` gives it alone.  Runs
are grouped by their structural choices (rigid or elastic linkage; friction table
length) and each group is stepped in lockstep by ``BatchEngine``, which
follows the single-run substep sequence per run.  A run that takes a branch the batch
engine does not vectorize is run by the single-run model instead (same model, same
result): a negative or non-finite knob force, equal initial speeds (ring not indexed at
ring contact), a pull-back (chamfer separation in ring unblocking), a non-finite state
or a transition cascade, the ``driver`` profile, and sample steps below 1e-9 s.
"""

import math
import random
from typing import Any, Dict, List, Optional, Sequence, Union

import numpy as np

from synchro_ros.errors import ConfigError
from synchro_ros.model.batch_engine import BatchEngine
from synchro_ros.model.batch_events import MESH_NAMES
from synchro_ros.model.batch_params import param_names, param_row
from synchro_ros.model.derived import Derived
from synchro_ros.model.params import SynchroParams
from synchro_ros.model.phases import PHASE_NAMES
from synchro_ros.model.report import assemble, REPORT_KEYS, ShiftFigures
from synchro_ros.model.simulate import make_profile, simulate
from synchro_ros.model.state import (E_CONE, E_DAMP, E_DRAG, E_FRIC, E_IMPACT, E_IN, IMP_KNOB,
                                     IMP_SL, InitialState, T_RING, W_G, W_O)

__all__ = ['simulate_batch', 'REPORT_KEYS']

_LOSSES = (E_CONE, E_DRAG, E_FRIC, E_DAMP, E_IMPACT)


def _broadcast(value: Any, n: int, scalar_types: tuple, name: str) -> list:
    if value is None or isinstance(value, scalar_types):
        return [value] * n
    seq = list(value)
    if len(seq) == 1:
        return seq * n
    if len(seq) != n:
        raise ConfigError(f'{name} has {len(seq)} entries, expected 1 or {n}')
    return seq


def _length(*values: Any) -> int:
    lengths = {len(v) for v in values
               if v is not None and not isinstance(v, (SynchroParams, InitialState, float, int,
                                                       str))}
    lengths.discard(1)
    if len(lengths) > 1:
        raise ConfigError(f'batch inputs have different lengths {sorted(lengths)}')
    return lengths.pop() if lengths else 1


def simulate_batch(params: Union[SynchroParams, Sequence[SynchroParams]],
                   knob_force_n: Union[float, Sequence[float]],
                   initial: Union[InitialState, Sequence[InitialState], None],
                   mesh_angle_rad: Union[float, Sequence[Optional[float]], None],
                   profile: str = 'step',
                   ramp_rate_n_per_s: Union[float, Sequence[float]] = 2000.0,
                   duration_s: float = 2.0, sample_s: float = 1e-3,
                   settle_s: float = 0.02) -> List[Optional[dict]]:
    """
    Run many shifts and return each one's report, as ``simulate`` would alone.

    Every argument is a sequence over the runs or a scalar broadcast to all of them.

    :param params: model parameters of each run (any numeric field may differ)
    :param knob_force_n: knob force of each run [N] (``StepProfile``/``RampProfile``)
    :param initial: initial speeds of each run (None: the ``InitialState`` defaults)
    :param mesh_angle_rad: mesh angle at the dog plane [rad] in [0, 2*pi/N); None or NaN
        draws it as ``simulate(..., seed=0)`` does
    :param profile: ``step``, ``ramp`` (force min(rate*t, force)) or ``driver``
        (single-run model for every run)
    :param ramp_rate_n_per_s: ramp rate of each run [N/s] (``ramp`` only)
    :param duration_s: simulated time limit of each run [s]
    :param sample_s: step length of the caller [s] (the model substeps inside)
    :param settle_s: time simulated after the report (passed on; the report is final)
    :return: one report dict per run (keys of ``REPORT_KEYS`` plus ``phase_start_s.*``),
        None where the shift did not end within ``duration_s``
    :raises ConfigError: for an unknown profile, bad lengths, times or mesh angles
    """
    if profile not in ('step', 'ramp', 'driver'):
        raise ConfigError(f'profile {profile!r} is not one of [step, ramp, driver]')
    for name, value in (('duration_s', duration_s), ('sample_s', sample_s)):
        if not (math.isfinite(value) and value > 0.0):
            raise ConfigError(f'{name} = {value!r} must be a positive finite number')
    n = _length(params, knob_force_n, initial, mesh_angle_rad, ramp_rate_n_per_s)
    runs = {
        'params': _broadcast(params, n, (SynchroParams,), 'params'),
        'force': [float(f) for f in _broadcast(knob_force_n, n, (float, int), 'knob_force_n')],
        'initial': [i if i is not None else InitialState()
                    for i in _broadcast(initial, n, (InitialState,), 'initial')],
        'mesh': _broadcast(mesh_angle_rad, n, (float, int), 'mesh_angle_rad'),
        'rate': [float(r) for r in _broadcast(ramp_rate_n_per_s, n, (float, int),
                                              'ramp_rate_n_per_s')],
    }
    derived: Dict[int, tuple] = {}
    groups: Dict[tuple, List[int]] = {}
    fallback = []
    angles = []
    for i in range(n):
        p = runs['params'][i]
        if id(p) not in derived:
            derived[id(p)] = (p, Derived(p))
        d = derived[id(p)][1]
        angles.append(_mesh_angle(runs['mesh'][i], d))
        ini = runs['initial'][i]
        force = runs['force'][i]
        if profile == 'driver' or sample_s < 1e-9 or not (math.isfinite(force) and force >= 0.0) \
                or ini.input_speed_rad_s == ini.output_speed_rad_s \
                or (profile == 'ramp' and not math.isfinite(runs['rate'][i])):
            fallback.append(i)
            continue
        groups.setdefault((d.elastic_linkage, len(d.mu_table)), []).append(i)
    n_steps = int(math.ceil(duration_s / sample_s))
    results: List[Optional[dict]] = [None] * n
    for (link, table_len), members in groups.items():
        eng = _engine(runs, members, derived, angles, link, table_len, profile, sample_s,
                      n_steps)
        eng.run_all()
        for local, rep in eng.results.items():
            results[members[local]] = rep
        fallback.extend(members[local] for local in eng.fallback)
    for i in sorted(fallback):
        ini = runs['initial'][i]
        prof = make_profile(profile, runs['force'][i], runs['rate'][i])
        results[i] = simulate(runs['params'][i], prof, ini, runs['mesh'][i],
                              duration_s=duration_s, sample_s=sample_s,
                              settle_s=settle_s).report
    return results


def _mesh_angle(angle: Optional[float], d: Derived) -> float:
    """Return the angle the single-run model uses at the dog plane (validated)."""
    pitch = d.dog_pitch_rad
    if angle is not None and math.isfinite(angle):
        if not 0.0 <= angle < pitch:
            raise ConfigError(f'mesh_angle_rad = {angle} is out of range '
                              f'[0, {pitch:.6g}) (one dog pitch)')
        return float(angle)
    return random.Random(0).uniform(0.0, pitch)


def _engine(runs: dict, members: List[int], derived: Dict[int, tuple], angles: List[float],
            link: object, table_len: int, profile: str, sample_s: float,
            n_steps: int) -> BatchEngine:
    cache: Dict[int, tuple] = {}
    rows = []
    for i in members:
        p = runs['params'][i]
        if id(p) not in cache:
            cache[id(p)] = param_row(p, derived[id(p)][1], table_len)
        rows.append(cache[id(p)])
    inis = [runs['initial'][i] for i in members]
    t_ring = [ini.ring_temperature_k if ini.ring_temperature_k is not None
              else runs['params'][i].thermal.oil_temperature_k for i, ini in zip(members, inis)]
    rate = np.array([runs['rate'][i] for i in members]) if profile == 'ramp' else None
    return BatchEngine(
        np.array(rows, dtype=float), param_names(table_len), link, table_len,
        np.array([ini.input_speed_rad_s for ini in inis], dtype=float),
        np.array([ini.output_speed_rad_s for ini in inis], dtype=float),
        np.array(t_ring, dtype=float), np.array([angles[i] for i in members]),
        np.array([runs['force'][i] for i in members]), rate, sample_s, n_steps, _reports)


def _reports(eng: BatchEngine, r: np.ndarray, outcome: str,
             energy_j: np.ndarray) -> List[dict]:
    """Build the reports of runs ``r`` that just ended (``ShiftTracker.finish``)."""
    y, y0 = eng.y[:, r], eng.y0[:, r]
    cone_work = y[E_CONE] - y0[E_CONE]
    work_in = y[E_IN] - y0[E_IN]
    losses = 0.0
    for i in _LOSSES:
        losses = losses + (y[i] - y0[i])
    residual = work_in - (energy_j - eng.en0[r]) - losses
    scale = np.abs(work_in) + losses
    with np.errstate(all='ignore'):
        balance = np.where(scale > 0, np.abs(residual) / scale, 0.0)
    cols = {
        'cone_work': cone_work, 'balance': balance, 'imp_sl': y[IMP_SL] - y0[IMP_SL],
        'imp_knob': y[IMP_KNOB] - y0[IMP_KNOB], 'dw': y[W_G] - y[W_O],
        'trise': eng.tmax[r] - y0[T_RING], 'area': eng.pv('area', r) * np.ones(r.size),
        'margin': eng.pv('margin', r) * np.ones(r.size), 'peak_s': eng.peak_s[r],
        'peak_k': eng.peak_k[r], 'bump': eng.bump[r], 'ppow': eng.ppow[r],
        'dws': eng.dws[r], 'mesh_used': eng.mesh_used[r], 'mesh_sit': eng.mesh_sit[r],
        'tot0': eng.totals[0, r], 'tot1': eng.totals[1, r]}
    cols = {k: v.tolist() for k, v in cols.items()}
    pstart = eng.pstart[:, r].T.tolist()
    out = []
    for k in range(r.size):
        c = {name: col[k] for name, col in cols.items()}
        starts = {PHASE_NAMES[j]: t for j, t in enumerate(pstart[k]) if not math.isnan(t)}
        out.append(_report(c, starts, outcome))
    return out


def _report(c: Dict[str, float], starts: Dict[str, float], outcome: str) -> dict:
    def opt(x: float) -> Optional[float]:
        return None if math.isnan(x) else x
    totals = None if math.isnan(c['tot0']) else (c['tot0'], c['tot1'])
    return assemble(ShiftFigures(
        outcome, starts, MESH_NAMES[c['mesh_sit']] if c['mesh_sit'] >= 0 else 'none',
        opt(c['mesh_used']), opt(c['dws']), c['peak_s'], c['peak_k'], c['bump'], totals,
        c['imp_sl'], c['imp_knob'], c['cone_work'], c['area'], c['ppow'], c['trise'],
        c['margin'], c['balance'], c['dw']))
