"""
Figures of one shift from sampled traces: synchronization window, Δω, peak force, μ.

Pure arithmetic on arrays (numpy), applied in the same way to a measured shift and to
the model's prediction of it, so that their residuals compare like with like.

The synchronization window comes from the slip Δω = ω_gear − ω_output: a straight line
is fitted to the slip where it has fallen from 80 % to 20 % of its value at the shift
start; the synchronization starts where that line leaves the slip level at the start
and ends where it reaches zero (constant cone torque gives a straight line, so on
noise-free data this is the model's own ``sync_time_s``). The cone friction
coefficient is estimated over the same part of the shift, either from the measured cone
torque T_c (the ``clutch_gear`` effort) and sleeve force F,
μ = Σ|T_c| / Σ(C·F + k·|T_c|), or, without a torque, from the gear's deceleration and
the model's input inertia and drag, T_c = J1·dω_g/dt − T_drag; C is the cone capacity
(Σ R_c / sin α) and k = C·tan β / R_i the hub boost term (0 without boost).
"""

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np

from synchro_ros.model.derived import Derived, SMOOTH_OMEGA_RAD_S

FIT_HIGH, FIT_LOW = 0.8, 0.2     # the part of the slip the line is fitted to
MIN_SLIP_RAD_S = 2.0             # a smaller slip at the start needs no synchronization
MIN_FIT_SAMPLES = 4
BLOCK_TOLERANCE_M = 1e-4        # sync starts when the sleeve is this near its blocked place
LEVEL_WINDOW_S = 0.003           # Δω at sync start: mean slip over this before the start


@dataclass(frozen=True)
class Trace:
    """
    One shift's samples (numpy arrays of equal length, time rising).

    :param t_s: sample times [s].
    :param gear_speed_rad_s: clutch gear speed.
    :param output_speed_rad_s: output shaft speed.
    :param sleeve_position_m: sleeve position.
    :param sleeve_force_n: axial force on the sleeve.
    :param cone_torque_nm: cone torque on the gear, None when not measured.
    """

    t_s: np.ndarray
    gear_speed_rad_s: np.ndarray
    output_speed_rad_s: np.ndarray
    sleeve_position_m: np.ndarray
    sleeve_force_n: np.ndarray
    cone_torque_nm: Optional[np.ndarray] = None


@dataclass(frozen=True)
class ShiftFigures:
    """
    What :func:`shift_figures` finds; sync figures None when there was no synchronization.

    :param sync_start_s: start of synchronization (time of the trace).
    :param sync_time_s: its duration.
    :param delta_omega_at_sync_start_rad_s: slip at its start.
    :param peak_sleeve_force_n: largest sleeve force of the trace.
    :param friction_coefficient: cone μ over the fitted part; None if not estimable.
    :param friction_source: ``cone_torque`` or ``deceleration`` (empty when None).
    """

    sync_start_s: Optional[float]
    sync_time_s: Optional[float]
    delta_omega_at_sync_start_rad_s: Optional[float]
    peak_sleeve_force_n: float
    friction_coefficient: Optional[float]
    friction_source: str = ''


def _fit(t: np.ndarray, y: np.ndarray) -> tuple:
    """Return (intercept, slope) of the least-squares line through (t, y)."""
    tm = t.mean()
    dt = t - tm
    slope = float(np.dot(dt, y - y.mean()) / np.dot(dt, dt))
    return float(y.mean() - slope * tm), slope


def _window(slip: np.ndarray, level: float) -> Optional[slice]:
    """Return the samples where the slip first falls from FIT_HIGH to FIT_LOW of ``level``."""
    below_high = np.flatnonzero(slip <= FIT_HIGH * level)
    if not below_high.size:
        return None
    first = int(below_high[0])
    below_low = np.flatnonzero(slip[first:] <= FIT_LOW * level)
    if not below_low.size:
        return None
    last = first + int(below_low[0])
    return slice(first, last + 1) if last + 1 - first >= MIN_FIT_SAMPLES else None


def friction_from_torque(torque: np.ndarray, force: np.ndarray, d: Derived) -> Optional[float]:
    """
    Return μ from cone torque and sleeve force samples of the synchronization.

    :param torque: cone torque [N·m] (either sign).
    :param force: sleeve force [N].
    :param d: the model's derived constants (cone capacity, boost).
    """
    k = d.cone_capacity_m * d.boost_tan / d.p.chamfer.ring_radius_m
    load = float(np.sum(d.cone_capacity_m * force + k * np.abs(torque)))
    return float(np.sum(np.abs(torque))) / load if load > 0.0 else None


def friction_from_deceleration(t: np.ndarray, gear: np.ndarray, output: np.ndarray,
                               force: np.ndarray, d: Derived) -> Optional[float]:
    """
    Return μ from the gear's deceleration, the model's input inertia and drag.

    :param t: times [s]; ``gear``, ``output`` speeds [rad/s]; ``force`` sleeve force [N].
    :param d: the model's derived constants and parameters.
    """
    p = d.p
    _, accel = _fit(t, gear)
    drag = float(np.mean(-p.input.drag_viscous_nms * gear
                         - p.input.drag_coulomb_nm * np.tanh(gear / SMOOTH_OMEGA_RAD_S)
                         - p.cone.oil_film_drag_nms * (gear - output)))
    torque = abs(p.input.inertia_kgm2 * accel - drag)
    k = d.cone_capacity_m * d.boost_tan / p.chamfer.ring_radius_m
    load = d.cone_capacity_m * float(np.mean(force)) + k * torque
    return torque / load if load > 0.0 else None


def shift_figures(trace: Trace, initial_slip_rad_s: float, d: Derived) -> ShiftFigures:
    """
    Return the figures of one shift.

    :param trace: the shift's samples from its start.
    :param initial_slip_rad_s: Δω at the shift start (gear minus output).
    :param d: the model's derived constants (for μ).
    """
    peak = float(np.max(trace.sleeve_force_n)) if len(trace.t_s) else math.nan
    sign = 1.0 if initial_slip_rad_s >= 0.0 else -1.0
    level = sign * initial_slip_rad_s
    none = ShiftFigures(None, None, None, peak, None)
    if level < MIN_SLIP_RAD_S or len(trace.t_s) < MIN_FIT_SAMPLES:
        return none
    t = trace.t_s
    slip = sign * (trace.gear_speed_rad_s - trace.output_speed_rad_s)
    window = _window(slip, level)
    if window is None:
        return none
    a, b = _fit(t[window], slip[window])
    if not b < 0.0:
        return none
    end = -a / b
    blocked = float(np.median(trace.sleeve_position_m[window]))
    reached = np.flatnonzero(trace.sleeve_position_m >= blocked - BLOCK_TOLERANCE_M)
    start = float(t[reached[0]]) if reached.size else (level - a) / b
    before = (t >= start - LEVEL_WINDOW_S) & (t <= start)
    delta = sign * float(np.mean(slip[before])) if before.any() else sign * level
    if trace.cone_torque_nm is not None:
        mu, source = friction_from_torque(trace.cone_torque_nm[window],
                                          trace.sleeve_force_n[window], d), 'cone_torque'
    else:
        mu, source = friction_from_deceleration(
            t[window], trace.gear_speed_rad_s[window], trace.output_speed_rad_s[window],
            trace.sleeve_force_n[window], d), 'deceleration'
    return ShiftFigures(start, end - start, delta, peak, mu, source if mu is not None else '')
