"""
Shadow mode: the model run beside a measured synchronizer, shift by shift.

:class:`ShadowFollower` takes measured samples one by one. At each shift start found
by :class:`~synchro_ros.model.shift_watch.ShiftWatch` it builds a fresh model at the
measured speeds and steps it on the measured force (zero-order hold between samples)
to each sample's time, so the prediction keeps pace with the measurement. At the
measured end of the shift it finishes the model on the last force held (at most
``FINISH_S`` of simulated time), works out the figures of both traces with
:func:`~synchro_ros.model.shadow_estimate.shift_figures` and returns the comparison.
Pure: no clock, no I/O.
"""

from collections import deque
from dataclasses import dataclass, field
import math
from typing import Any, Callable, Deque, Dict, List, Optional, Tuple

import numpy as np

from synchro_ros.model.derived import Derived
from synchro_ros.model.layout import Peak
from synchro_ros.model.params import SynchroParams
from synchro_ros.model.shadow_estimate import shift_figures, ShiftFigures, Trace
from synchro_ros.model.shift_watch import Sample, ShiftWatch, Start, WatchLimits
from synchro_ros.model.state import (Command, InitialState, StepResult, W_G, W_O, X_SL)
from synchro_ros.model.synchronizer import Synchronizer

FINISH_S = 1.0           # simulated time the model may run on after the measured end
FINISH_STEP_S = 1e-3
SLEEVE_DRIVE = {'model.linkage.ratio': 1.0, 'model.linkage.efficiency': 1.0,
                'model.linkage.stiffness_n_per_m': 0.0, 'model.linkage.mass_kg': 0.0}


def driven_params(params: SynchroParams, drive: str) -> SynchroParams:
    """
    Return the parameters the shadow's model runs with.

    :param params: the twin's model parameters.
    :param drive: ``sleeve_force`` (the measured force acts on the sleeve itself: a rigid,
        massless linkage of ratio 1) or ``knob_force`` (through the model's linkage).
    """
    if drive == 'knob_force':
        return params
    return SynchroParams.from_mapping(SLEEVE_DRIVE, base=params)


def watch_limits(params: SynchroParams) -> WatchLimits:
    """Return the shift detection thresholds for a synchronizer of ``params``."""
    d = Derived(params)
    return WatchLimits(start_force_n=max(0.5 * d.neutral_hold_n, 5.0),
                       start_position_m=0.25 * params.sleeve.ring_chamfer_position_m,
                       engaged_position_m=0.95 * params.sleeve.travel_m)


@dataclass(frozen=True)
class ShadowConfig:
    """
    How the shadow compares.

    :param sync_time_tolerance: relative sync-time residual beyond which it warns.
    :param min_friction_coefficient: a friction estimate below this warns.
    :param use_cone_torque: estimate μ from the measured cone torque (else deceleration).
    :param drive: ``sleeve_force`` or ``knob_force`` (see :func:`driven_params`).
    :param history: shifts kept for the estimate's trend.
    """

    sync_time_tolerance: float = 0.15
    min_friction_coefficient: float = 0.0
    use_cone_torque: bool = True
    drive: str = 'sleeve_force'
    history: int = 10


@dataclass
class _Shift:
    start: Start
    model: Synchronizer
    measured: List[Sample] = field(default_factory=list)
    predicted: List[Sample] = field(default_factory=list)
    reports: List[Tuple[dict, float]] = field(default_factory=list)
    last_drive: float = 0.0
    held: Optional[StepResult] = None


@dataclass
class Step:
    """What one measured sample produced (each list may be empty)."""

    predictions: List[Tuple[float, StepResult]] = field(default_factory=list)
    model_reports: List[Tuple[dict, float]] = field(default_factory=list)  # (report, peak K)
    comparison: Optional[Dict[str, Any]] = None
    events: List[str] = field(default_factory=list)   # shift starts and ends, as text


def _trace(samples: List[Sample], torque: bool) -> Trace:
    a = np.asarray(samples, dtype=float).reshape(-1, 6)
    return Trace(a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4], a[:, 5] if torque else None)


class ShadowFollower:
    """
    Follow measured shifts with the model; see the module text.

    :param params: the twin's model parameters (the shadow runs :func:`driven_params`).
    :param make_model: builds a model of the given parameters at the given speeds.
    :param config: how to compare.
    """

    def __init__(self, params: SynchroParams,
                 make_model: Callable[[SynchroParams, InitialState], Synchronizer],
                 config: ShadowConfig) -> None:
        self.params = params
        self.run_params = driven_params(params, config.drive)
        self.derived = Derived(params)
        self.config = config
        self._make_model = make_model
        self.watch = ShiftWatch(watch_limits(params))
        self.shift: Optional[_Shift] = None
        self.followed = 0
        self.lost = 0
        self.estimates: Deque[float] = deque(maxlen=config.history)
        self.last: Optional[Dict[str, Any]] = None

    def offer(self, sample: Sample, drive: float) -> Step:
        """
        Take one measured sample and the force that drives the model at it.

        :param sample: (t_s, gear speed, output speed, sleeve position, sleeve force,
            cone torque or NaN), times rising.
        :param drive: the sleeve force [N] or knob force [N] (``config.drive``).
        """
        out = Step()
        start, outcome = self.watch.offer(sample)
        shift = self.shift
        if shift is not None:
            self._advance(shift, sample, drive, out)
            if outcome is not None:
                out.events.append(f'measured shift end at {sample[0]:.6f} s: {outcome}')
                self.shift = None
                if outcome == 'lost':
                    self.lost += 1
                elif outcome != 'false_start':
                    out.comparison = self._finish(shift, outcome, out)
        if start is not None:
            out.events.append(f'measured shift start at {start.t_s:.6f} s')
            model = self._make_model(self.run_params, InitialState(start.gear_speed_rad_s,
                                                                   start.output_speed_rad_s))
            shift = self.shift = _Shift(start, model)
            first = start.samples[0]
            shift.measured.append(first)
            shift.predicted.append(_predicted(first[0], model.y, 0.0, math.nan))
            sleeve = self.config.drive == 'sleeve_force'
            shift.last_drive = first[4] if sleeve else drive
            for s in start.samples[1:]:   # the samples since the start: caught up at once
                self._advance(shift, s, s[4] if sleeve else drive, out)
        return out

    def _advance(self, shift: _Shift, sample: Sample, drive: float, out: Step) -> None:
        """
        Step the model to the sample's time on the force held since the last one.

        Once the model's shift has ended (its first report) it is held there: its
        prediction of this shift is complete.
        """
        dt = sample[0] - shift.measured[-1][0]
        shift.measured.append(sample)
        if shift.reports or shift.model.status != 'running':
            result = shift.held
        else:
            result = shift.held = self._step(shift, dt, shift.last_drive, out)
            shift.predicted.append(_from_result(sample[0], result))
        shift.last_drive = drive
        out.predictions.append((sample[0], result))

    def _step(self, shift: _Shift, dt: float, drive: float, out: Step) -> StepResult:
        model = shift.model
        result = model.step(dt, Command(knob_force_n=drive))
        for report in result.reports:
            entry = (report, float(model.PK[Peak.TEMP_MAX_K]))
            shift.reports.append(entry)
            out.model_reports.append(entry)
        return result

    def _finish(self, shift: _Shift, outcome: str, out: Step) -> Dict[str, Any]:
        """Run the model out on the last force, then compare both traces."""
        t = shift.measured[-1][0]
        steps = int(FINISH_S / FINISH_STEP_S)
        while not shift.reports and steps > 0 and shift.model.status == 'running':
            t += FINISH_STEP_S
            result = self._step(shift, FINISH_STEP_S, shift.last_drive, out)
            shift.predicted.append(_from_result(t, result))
            steps -= 1
        start = shift.start
        slip0 = start.gear_speed_rad_s - start.output_speed_rad_s
        torque = self.config.use_cone_torque and all(
            math.isfinite(s[5]) for s in shift.measured)
        measured = shift_figures(_trace(shift.measured, torque), slip0, self.derived)
        predicted = shift_figures(_trace(shift.predicted, False), slip0, self.derived)
        self.followed += 1
        model_outcome = shift.reports[0][0].get('outcome') if shift.reports else 'none'
        self.last = self._compare(start.t_s, outcome, model_outcome, measured, predicted)
        return self.last

    def _compare(self, t0: float, outcome: str, model_outcome: str,
                 m: ShiftFigures, p: ShiftFigures) -> Dict[str, Any]:
        cfg = self.config
        mu = m.friction_coefficient
        if mu is not None:
            self.estimates.append(mu)
        rel = None
        if m.sync_time_s and p.sync_time_s is not None:
            rel = (p.sync_time_s - m.sync_time_s) / m.sync_time_s
        problems = []
        if rel is not None and abs(rel) > cfg.sync_time_tolerance:
            problems.append(f'sync time {rel * 100:+.1f} % off the measurement '
                            f'(band +-{cfg.sync_time_tolerance * 100:g} %)')
        if m.sync_time_s and p.sync_time_s is None:
            problems.append('the model did not synchronize')
        if mu is not None and mu < cfg.min_friction_coefficient:
            problems.append(f'friction estimate {mu:.4f} below '
                            f'{cfg.min_friction_coefficient:g}')
        return comparison(self.followed, t0, outcome, model_outcome, m, p, rel,
                          self.params.cone.friction_coefficient, self.trend(), problems)

    def trend(self) -> Dict[str, Optional[float]]:
        """Return mean and slope per shift of the last friction estimates."""
        values = list(self.estimates)
        if not values:
            return {'mean': None, 'slope_per_shift': None}
        slope = None
        if len(values) >= 2:
            x = np.arange(len(values), dtype=float)
            slope = float(np.polyfit(x, np.asarray(values), 1)[0])
        return {'mean': float(np.mean(values)), 'slope_per_shift': slope}


def _predicted(t: float, y: Any, force: float, torque: float) -> Sample:
    return (t, float(y[W_G]), float(y[W_O]), float(y[X_SL]), force, torque)


def _from_result(t: float, result: StepResult) -> Sample:
    forces = result.forces
    return _predicted(t, result.state, forces['sleeve_force_n'], forces['cone_torque_nm'])


def _diff(a: Optional[float], b: Optional[float]) -> Optional[float]:
    return None if a is None or b is None else a - b


def comparison(index: int, t0: float, outcome: str, model_outcome: str, m: ShiftFigures,
               p: ShiftFigures, rel: Optional[float], model_mu: float,
               trend: Dict[str, Optional[float]], problems: List[str]) -> Dict[str, Any]:
    """Return the keys and values of ``shadow/report`` for one shift, in order."""
    return {
        'shift': index, 'start_time_s': t0, 'outcome': outcome, 'model_outcome': model_outcome,
        'measured_sync_time_s': m.sync_time_s, 'predicted_sync_time_s': p.sync_time_s,
        'sync_time_residual_s': _diff(p.sync_time_s, m.sync_time_s),
        'sync_time_residual_rel': rel,
        'measured_delta_omega_at_sync_start_rad_s': m.delta_omega_at_sync_start_rad_s,
        'predicted_delta_omega_at_sync_start_rad_s': p.delta_omega_at_sync_start_rad_s,
        'delta_omega_residual_rad_s': _diff(p.delta_omega_at_sync_start_rad_s,
                                            m.delta_omega_at_sync_start_rad_s),
        'measured_peak_sleeve_force_n': m.peak_sleeve_force_n,
        'predicted_peak_sleeve_force_n': p.peak_sleeve_force_n,
        'peak_sleeve_force_residual_n': _diff(p.peak_sleeve_force_n, m.peak_sleeve_force_n),
        'cone_friction_coefficient_estimate': m.friction_coefficient,
        'friction_estimate_source': m.friction_source,
        'model_friction_coefficient': model_mu,
        'friction_estimate_mean': trend['mean'],
        'friction_estimate_trend_per_shift': trend['slope_per_shift'],
        'in_band': not problems,
        'problems': '; '.join(problems),
    }
