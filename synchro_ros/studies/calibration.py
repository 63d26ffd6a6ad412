"""
Calibrate model parameters to measured shifts by least squares (``synchro_fit``).

Each measured shift (:class:`~synchro_ros.io.fit_data.MeasuredShift`) is re-simulated
from neutral with the measured knob force, from initial speeds that are fitted with the
parameters (two nuisance parameters per shift, started at the measured speeds: a
single noisy sample would bias everything after it). The residuals are the measured
minus the simulated clutch-gear and output speeds, sleeve position and cone torque (the
``clutch_gear`` effort) where measured, each divided by its noise level: first an
estimate from the data (differences of neighbouring samples), then, for a second pass,
the RMS of that signal's residuals after the first, so that no signal's units or model
misfit dominates. ``scipy.optimize.least_squares`` (trust region, finite-difference
Jacobian) minimises them within the parameters' ranges.

Confidence intervals (95 %) come from the Jacobian at the solution:
``cov = s^2 (J^T J)^-1`` with ``s^2`` the residual variance, inflated by
``(1 + rho) / (1 - rho)`` for the lag-1 autocorrelation ``rho`` of the residuals
(neighbouring samples are not independent: quantization, latency, model misfit). A
key whose interval is wider than ``MAX_RELATIVE_CI`` of its value, or that does not
move the traces at all, is refused as not identifiable from the data.
"""

from dataclasses import dataclass, field
import math
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
from synchro_ros.errors import ConfigError
from synchro_ros.io.fit_data import MeasuredShift
from synchro_ros.model import InitialState, param_specs, Scenario, SynchroParams
from synchro_ros.model.state import Force, TH_G, TH_O, W_G, W_O, X_SL

SIGNALS = ('gear_speed', 'output_speed', 'sleeve_position', 'gear_torque')
UNITS = {'gear_speed': 'rad/s', 'output_speed': 'rad/s', 'sleeve_position': 'm',
         'gear_torque': 'N*m'}
MAX_RELATIVE_CI = 0.25        # half-width of the 95 % interval / |value|
Z95 = 1.959963984540054
NUISANCE_RAD_S = 50.0         # how far a fitted initial speed may leave the measured one
BAD_RESIDUAL = 1e3            # residual of a parameter set the model refuses
DIFF_STEP = 1e-4              # relative step of the finite-difference Jacobian


class NotIdentifiable(ConfigError):
    """A key the data cannot determine."""


def fittable_keys() -> List[str]:
    """Return the ``model.*`` keys a fit may estimate (real-valued, not tables)."""
    return [s.key for s in param_specs() if isinstance(s.default, float) and not s.choices
            and not s.key.startswith('model.numerics.')]


def check_keys(keys: Sequence[str]) -> None:
    """
    Check that every key exists and can be fitted; no repeats.

    :raises ConfigError: naming the first bad key
    """
    specs = {s.key: s for s in param_specs()}
    fit = set(fittable_keys())
    if not keys:
        raise ConfigError('--fit needs at least one model.<group>.<name> key')
    for key in keys:
        if key not in specs:
            raise ConfigError(f'unknown key {key!r} (see docs/model.md for the model.* keys)')
        if key not in fit:
            raise ConfigError(f'{key} is not a real-valued physical parameter: it cannot be '
                              'fitted')
    if len(set(keys)) != len(keys):
        raise ConfigError(f'--fit names a key twice: {",".join(keys)}')


@dataclass(frozen=True)
class Estimate:
    """One fitted parameter: start, value and 95 % confidence interval."""

    key: str
    start: float
    value: float
    ci95: Tuple[float, float]

    @property
    def relative_half_width(self) -> float:
        """Return the interval's half-width over the value's magnitude."""
        return (self.ci95[1] - self.ci95[0]) / 2.0 / max(abs(self.value), 1e-300)


@dataclass
class FitResult:
    """What a calibration found; RMS per signal in its unit (:data:`UNITS`)."""

    estimates: List[Estimate]
    params: SynchroParams
    rms_before: Dict[str, float]
    rms_after: Dict[str, float]
    shifts: int
    samples: int
    evaluations: int
    autocorrelation: float
    traces: List[Dict[str, np.ndarray]] = field(default_factory=list)


def predict(params: SynchroParams, shift: MeasuredShift, w_in: float, w_out: float,
            n: Optional[int] = None) -> Dict[str, np.ndarray]:
    """
    Re-simulate one shift from neutral; return the traces at its sample times.

    Speeds are the mean over each sample interval (angle difference) when the
    measurement's speeds come from encoder counts, else the values at the sample.

    :raises ConfigError: if ``params`` cannot build a model
    """
    n = shift.n_fit if n is None else n
    t, force = shift.t, shift.force_n
    sync = Scenario(InitialState(w_in, w_out)).model(params)
    if t[0] > 0.0:          # from a reset to the first sample
        sync.advance(float(t[0]), shift.force0_n)
    y, f = sync.y, sync.F
    rows = np.empty((n, 6))
    cone = int(Force.CONE_TORQUE_NM)
    rows[0] = (y[W_G], y[W_O], y[X_SL], f[cone], y[TH_G], y[TH_O])
    for k in range(1, n):
        if sync.status == 'running':
            sync.advance(t[k] - t[k - 1], float(force[k - 1]))
            y, f = sync.y, sync.F
        rows[k] = (y[W_G], y[W_O], y[X_SL], f[cone], y[TH_G], y[TH_O])
    out = {'gear_speed': rows[:, 0], 'output_speed': rows[:, 1],
           'sleeve_position': rows[:, 2], 'gear_torque': rows[:, 3]}
    if shift.encoder_speed and n > 1:
        dt = np.diff(t[:n])
        out['gear_speed'] = np.concatenate(([rows[0, 0]], np.diff(rows[:, 4]) / dt))
        out['output_speed'] = np.concatenate(([rows[0, 1]], np.diff(rows[:, 5]) / dt))
    return out


def measured(shift: MeasuredShift) -> Dict[str, np.ndarray]:
    """Return the shift's measured traces that exist, cut to the fitted samples."""
    n = shift.n_fit
    out = {'gear_speed': shift.gear_speed[:n], 'output_speed': shift.output_speed[:n]}
    if shift.sleeve_position is not None:
        out['sleeve_position'] = shift.sleeve_position[:n]
    if shift.gear_torque is not None:
        out['gear_torque'] = shift.gear_torque[:n]
    return out


def noise_level(values: np.ndarray) -> float:
    """Estimate white noise from neighbouring differences (robust: median based)."""
    if len(values) < 3:
        return 0.0
    d = np.diff(values)
    return float(np.median(np.abs(d - np.median(d))) * 1.4826 / math.sqrt(2.0))


class _Problem:
    """The residual function over all shifts and its bookkeeping."""

    def __init__(self, shifts: Sequence[MeasuredShift], base: SynchroParams,
                 keys: Sequence[str]) -> None:
        self.shifts, self.base, self.keys = list(shifts), base, list(keys)
        mapping = base.to_mapping()
        specs = {s.key: s for s in param_specs()}
        self.start = np.array([float(mapping[k]) for k in keys])
        # x = value / scale: the start value, or a thousandth of the range if it is 0.
        self.scale = np.array([abs(v) if v else 1e-3 * (specs[k].max - specs[k].min)
                               for k, v in zip(keys, self.start)])
        self.meas = [measured(s) for s in self.shifts]
        self.w0 = [(_at_start(s.t, s.gear_speed), _at_start(s.t, s.output_speed))
                   for s in self.shifts]
        self.sigma = {name: self._noise(name) for name in SIGNALS}
        self.evaluations = 0

    def _noise(self, name: str) -> float:
        parts = [m[name] for m in self.meas if name in m]
        if not parts:
            return 1.0
        spread = max(float(np.ptp(np.concatenate(parts))), 1e-12)
        noise = float(np.median([noise_level(p) for p in parts]))
        return max(noise, 1e-3 * spread)

    def bounds(self) -> Tuple[np.ndarray, np.ndarray]:
        specs = {s.key: s for s in param_specs()}
        lo = [specs[k].min / v for k, v in zip(self.keys, self.scale)]
        hi = [specs[k].max / v for k, v in zip(self.keys, self.scale)]
        nuis = [NUISANCE_RAD_S] * (2 * len(self.shifts))
        return np.array(lo + [-n for n in nuis]), np.array(hi + nuis)

    def x0(self) -> np.ndarray:
        return np.concatenate((self.start / self.scale, np.zeros(2 * len(self.shifts))))

    def params(self, x: np.ndarray) -> SynchroParams:
        values = {k: float(v * s) for k, v, s in zip(self.keys, x, self.scale)}
        return SynchroParams.from_mapping(values, base=self.base)

    def traces(self, x: np.ndarray, full: bool = False) -> List[Dict[str, np.ndarray]]:
        params = self.params(x)
        nk = len(self.keys)
        out = []
        for i, (shift, (wi, wo)) in enumerate(zip(self.shifts, self.w0)):
            dw = x[nk + 2 * i: nk + 2 * i + 2]
            out.append(predict(params, shift, wi + dw[0], wo + dw[1],
                               len(shift.t) if full else None))
        return out

    def block(self, params: SynchroParams, x: np.ndarray, i: int) -> np.ndarray:
        """Return the weighted residuals of shift ``i``."""
        nk = len(self.keys)
        (wi, wo), meas = self.w0[i], self.meas[i]
        sim = predict(params, self.shifts[i], wi + x[nk + 2 * i], wo + x[nk + 2 * i + 1])
        r = np.concatenate([(sim[name] - meas[name]) / self.sigma[name]
                            for name in SIGNALS if name in meas])
        return np.where(np.isfinite(r), r, BAD_RESIDUAL)

    def _blocks(self, x: np.ndarray) -> Optional[List[np.ndarray]]:
        try:
            params = self.params(x)
            return [self.block(params, x, i) for i in range(len(self.shifts))]
        except ConfigError:
            return None    # a combination the model refuses

    def residuals(self, x: np.ndarray) -> np.ndarray:
        self.evaluations += 1
        blocks = self._blocks(x)
        return np.full(self.size(), BAD_RESIDUAL) if blocks is None else np.concatenate(blocks)

    def jacobian(self, x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """
        Return the forward-difference Jacobian, shift by shift.

        A shift's initial speeds move only its own residuals, so they cost one
        re-simulation of that shift each, not of all.
        """
        base = self._blocks(x)
        if base is None:
            return np.zeros((self.size(), len(x)))
        rows = np.cumsum([0] + [len(b) for b in base])
        jac = np.zeros((rows[-1], len(x)))
        nk = len(self.keys)
        for j in range(len(x)):
            h = DIFF_STEP * max(abs(x[j]), 1.0)
            h = -h if x[j] + h > hi[j] else h
            xp = x.copy()
            xp[j] += h
            if j < nk:
                blocks = self._blocks(xp)
                if blocks is not None:
                    jac[:, j] = (np.concatenate(blocks) - np.concatenate(base)) / h
            else:
                i = (j - nk) // 2
                jac[rows[i]:rows[i + 1], j] = (self.block(self.params(x), xp, i) - base[i]) / h
        self.evaluations += 1
        return jac

    def size(self) -> int:
        return sum(len(m[name]) for m in self.meas for name in SIGNALS if name in m)

    def rms(self, x: np.ndarray) -> Dict[str, float]:
        sims = self.traces(x)
        out = {}
        for name in SIGNALS:
            diffs = [sim[name] - meas[name] for sim, meas in zip(sims, self.meas)
                     if name in meas]
            if diffs:
                out[name] = float(np.sqrt(np.mean(np.concatenate(diffs) ** 2)))
        return out


def _at_start(t: np.ndarray, values: np.ndarray) -> float:
    """Return a line through the first samples, evaluated at the model's start (t = 0)."""
    n = min(10, len(t))
    if n < 2:
        return float(values[0])
    slope, offset = np.polyfit(t[:n], values[:n], 1)
    return float(offset)


def fit(shifts: Sequence[MeasuredShift], base: SynchroParams, keys: Sequence[str]
        ) -> FitResult:
    """
    Estimate ``keys`` from the shifts, starting at ``base``.

    :raises ConfigError: without shifts or for a bad key
    :raises NotIdentifiable: for a key the data cannot determine
    """
    check_keys(keys)
    if not shifts:
        raise ConfigError('no shifts to fit')
    try:
        from scipy.optimize import least_squares
    except ImportError:
        raise ConfigError("fitting needs scipy: pip install 'synchro_ros[fit]' "
                          '(or pip install scipy)') from None
    problem = _Problem(shifts, base, keys)
    x0 = problem.x0()
    rms_before = problem.rms(x0)
    lo, hi = problem.bounds()

    def jac(x: np.ndarray) -> np.ndarray:
        return problem.jacobian(x, lo, hi)

    first = least_squares(problem.residuals, x0, jac=jac, bounds=(lo, hi), x_scale='jac',
                          max_nfev=60)
    problem.sigma = {k: max(v, 1e-12) for k, v in problem.rms(first.x).items()}
    second = least_squares(problem.residuals, first.x, jac=jac, bounds=(lo, hi),
                           x_scale='jac', max_nfev=40)
    estimates, rho = _intervals(problem, second)
    return FitResult(estimates, problem.params(second.x), rms_before, problem.rms(second.x),
                     len(shifts), problem.size(), problem.evaluations, rho,
                     _plot_traces(problem, x0, second.x))


def _intervals(problem: _Problem, res) -> Tuple[List[Estimate], float]:
    jac, r = np.asarray(res.jac), res.fun
    m, n = jac.shape
    nk = len(problem.keys)
    norms = np.linalg.norm(jac, axis=0)
    still = [key for i, key in enumerate(problem.keys)
             if norms[i] <= 1e-9 * max(norms.max(), 1e-300)]
    if still:
        raise NotIdentifiable(f'{", ".join(still)} cannot be identified from these data: '
                              'changing it does not change the measured traces')
    rho = max(0.0, _lag1(problem, r))
    s2 = float(r @ r) / max(m - n, 1) * (1.0 + rho) / (1.0 - min(rho, 0.99))
    scaled = jac / np.where(norms > 0, norms, 1.0)
    cov = np.linalg.pinv(scaled.T @ scaled) / np.outer(norms, norms) * s2
    estimates = []
    for i, key in enumerate(problem.keys):
        value = float(res.x[i] * problem.scale[i])
        half = Z95 * math.sqrt(max(cov[i, i], 0.0)) * problem.scale[i]
        estimates.append(Estimate(key, float(problem.start[i]), value,
                                  (float(value - half), float(value + half))))
    wide = [e for e in estimates if not e.relative_half_width <= MAX_RELATIVE_CI]
    if wide:
        raise NotIdentifiable(
            ', '.join(f'{e.key} (95 % interval +-{100 * e.relative_half_width:.0f} %)'
                      for e in wide) + ' cannot be identified from these data: the interval '
            f'is wider than +-{100 * MAX_RELATIVE_CI:.0f} % of the value'
            + (' (it trades off against the other keys; fit fewer)' if nk > 1 else ''))
    return estimates, rho


def _lag1(problem: _Problem, r: np.ndarray) -> float:
    """Return the lag-1 autocorrelation of the residuals, pooled over each trace."""
    num = den = 0.0
    pos = 0
    for meas in problem.meas:
        for name in SIGNALS:
            if name in meas:
                seg = r[pos:pos + len(meas[name])]
                pos += len(meas[name])
                seg = seg - seg.mean()
                num += float(seg[1:] @ seg[:-1])
                den += float(seg @ seg)
    return num / den if den > 0 else 0.0


def _plot_traces(problem: _Problem, x0: np.ndarray, x: np.ndarray
                 ) -> List[Dict[str, np.ndarray]]:
    before, after = problem.traces(x0), problem.traces(x)
    return [{'t': s.t[:s.n_fit], 'measured': meas, 'before': b, 'after': a}
            for s, meas, b, a in zip(problem.shifts, problem.meas, before, after)]
