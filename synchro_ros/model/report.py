"""Shift-quality figures (physics.md section 6), gathered while a shift runs."""

from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Tuple

from synchro_ros.model.layout import Peak
from synchro_ros.model.phases import Phase, SHIFTING
from synchro_ros.model.state import (E_CONE, E_DAMP, E_DRAG, E_FRIC, E_IMPACT, E_IN, IMP_KNOB,
                                     IMP_SL, T_RING, W_G, W_O)

REPORT_KEYS = (
    'completed', 'clash', 'outcome', 'mesh_situation', 'mesh_angle_rad', 'shift_time_s',
    'sync_time_s', 'delta_omega_at_sync_start_rad_s', 'peak_sleeve_force_n',
    'peak_knob_force_n', 'sync_force_n', 'second_bump_peak_n', 'second_bump_ratio',
    'sleeve_impulse_ns',
    'knob_impulse_ns', 'cone_friction_work_j', 'sync_friction_work_j',
    'specific_friction_work_j_mm2',
    'peak_friction_power_w', 'mean_friction_power_w', 'ring_temperature_rise_k',
    'blocking_margin', 'blocking_condition_holds', 'energy_balance_error',
    'final_delta_omega_rad_s', 'shift_start_s')

_LOSSES = (E_CONE, E_DRAG, E_FRIC, E_DAMP, E_IMPACT)
_ENDS = (Phase.ENGAGED, Phase.CLASH)
_ENDS_OF_SYNC = (Phase.RING_UNBLOCKING, Phase.CLASH)   # synchronization is over


class ShiftTracker:
    """Follow one shift from first free fly to its end; build the report."""

    def __init__(self) -> None:
        self.active = False
        self.notes: List[Tuple[float, str]] = []

    def start(self, sync: Any) -> None:
        """Begin a shift at the model's current time and state."""
        self.active = True
        self.t0 = sync.t
        self.y0 = sync.y.tolist()
        self.energy0 = sync.energy_j()
        self.phase_start: Dict[str, float] = {Phase.FIRST_FREE_FLY.public_name: sync.t}
        # The stepper updates the peaks after every substep while tracking.
        sync.PK[[Peak.SLEEVE_N, Peak.KNOB_N, Peak.BUMP_N, Peak.BUMP_LAST_N, Peak.BUMP_PREV_N,
                 Peak.POWER_W]] = 0.0
        sync.PK[Peak.TEMP_MAX_K] = sync.y[T_RING]
        sync.PK[Peak.TRACKING] = 1.0
        self.sync_marks = None    # (cone work, sleeve impulse) at the start of synchronization
        self.sync_totals = None   # their increments over the synchronization
        self.notes = []

    def on_phase(self, sync: Any) -> None:
        """Record the start of the phase just entered."""
        if not self.active:
            return
        phase = sync.phase
        if (phase in SHIFTING and not sync.returning) or phase in _ENDS:
            self.phase_start.setdefault(phase.public_name, sync.t)
        if phase == Phase.SYNCHRONIZATION and self.sync_marks is None:
            self.sync_marks = (float(sync.y[E_CONE]), float(sync.y[IMP_SL]))
        elif phase in _ENDS_OF_SYNC and self.sync_marks and self.sync_totals is None:
            self.sync_totals = (float(sync.y[E_CONE]) - self.sync_marks[0],
                                float(sync.y[IMP_SL]) - self.sync_marks[1])

    def note(self, t: float, reason: str) -> None:
        """Keep a mode change (lock-up, detent release, ...) for the log."""
        if self.active:
            self.notes.append((t, reason))

    def finish(self, sync: Any, outcome: str) -> Dict[str, Any]:
        """Close the shift and return its report (keys of interfaces.md)."""
        self.active = False
        sync.PK[Peak.TRACKING] = 0.0
        y, y0, d, m = sync.y.tolist(), self.y0, sync.d, sync.PK.tolist()
        starts = self.phase_start
        work_in = y[E_IN] - y0[E_IN]
        losses = sum(y[i] - y0[i] for i in _LOSSES)
        residual = work_in - (sync.energy_j() - self.energy0) - losses
        scale = abs(work_in) + losses
        return assemble(ShiftFigures(
            outcome, dict(starts), sync.mesh_situation or 'none', sync.mesh_angle_used_rad,
            sync.delta_omega_sync_start, m[Peak.SLEEVE_N], m[Peak.KNOB_N], m[Peak.BUMP_N],
            self.sync_totals, y[IMP_SL] - y0[IMP_SL], y[IMP_KNOB] - y0[IMP_KNOB],
            y[E_CONE] - y0[E_CONE], d.cone_area_mm2, m[Peak.POWER_W],
            m[Peak.TEMP_MAX_K] - y0[T_RING], d.blocking_margin_at(m[Peak.SLEEVE_N]),
            abs(residual) / scale if scale > 0 else 0.0, y[W_G] - y[W_O]))


@dataclass(frozen=True)
class ShiftFigures:
    """What a shift report is computed from (shared by the single-run and batch models)."""

    outcome: str
    phase_start_s: Dict[str, float]
    mesh_situation: str
    mesh_angle_rad: Optional[float]
    delta_omega_at_sync_start_rad_s: Optional[float]
    peak_sleeve_force_n: float
    peak_knob_force_n: float
    second_bump_peak_n: float
    sync_totals: Optional[Tuple[float, float]]   # cone work [J], sleeve impulse [N*s]
    sleeve_impulse_ns: float
    knob_impulse_ns: float
    cone_friction_work_j: float
    cone_area_mm2: float
    peak_friction_power_w: float
    ring_temperature_rise_k: float
    blocking_margin: float
    energy_balance_error: float
    final_delta_omega_rad_s: float


def assemble(f: ShiftFigures) -> Dict[str, Any]:
    """Return the shift report (keys of interfaces.md, then ``phase_start_s.*``)."""
    starts = f.phase_start_s
    t_sync = _duration(starts, 'synchronization', 'ring_unblocking')
    if t_sync is None and f.outcome == 'engaged' and 'synchronization' not in starts:
        t_sync = 0.0   # the sleeve passed the ring unblocked: no synchronization needed
    sync_work, sync_force = None, None
    if f.sync_totals is not None and t_sync:
        sync_work, sync_force = f.sync_totals[0], f.sync_totals[1] / t_sync
    report = {
        'completed': f.outcome == 'engaged',
        'clash': f.outcome == 'clash',
        'outcome': f.outcome,
        'mesh_situation': f.mesh_situation,
        'mesh_angle_rad': f.mesh_angle_rad,
        'shift_time_s': _duration(starts, 'first_free_fly', 'engaged'),
        'sync_time_s': t_sync,
        'delta_omega_at_sync_start_rad_s': f.delta_omega_at_sync_start_rad_s,
        'peak_sleeve_force_n': f.peak_sleeve_force_n,
        'peak_knob_force_n': f.peak_knob_force_n,
        'sync_force_n': sync_force,
        'second_bump_peak_n': f.second_bump_peak_n,
        'second_bump_ratio': f.second_bump_peak_n / sync_force if sync_force else None,
        'sleeve_impulse_ns': f.sleeve_impulse_ns,
        'knob_impulse_ns': f.knob_impulse_ns,
        'cone_friction_work_j': f.cone_friction_work_j,
        'sync_friction_work_j': sync_work,
        'specific_friction_work_j_mm2': f.cone_friction_work_j / f.cone_area_mm2,
        'peak_friction_power_w': f.peak_friction_power_w,
        'mean_friction_power_w': sync_work / t_sync if sync_work and t_sync else None,
        'ring_temperature_rise_k': f.ring_temperature_rise_k,
        'blocking_margin': f.blocking_margin,
        'blocking_condition_holds': f.blocking_margin >= 1.0,
        'energy_balance_error': f.energy_balance_error,
        'final_delta_omega_rad_s': f.final_delta_omega_rad_s,
    }
    # Phase starts relative to the shift's start; the start itself in run time.
    t0 = starts.get('first_free_fly', 0.0)
    report['shift_start_s'] = t0
    for name, t in starts.items():
        report[f'phase_start_s.{name}'] = t - t0
    return report


def _duration(starts: Dict[str, float], first: str, last: str) -> Optional[float]:
    if first in starts and last in starts:
        return starts[last] - starts[first]
    return None
