"""The gearbox shift report: every key of the synchronizer's report plus the gearbox's."""

from dataclasses import dataclass
from typing import Any, Dict, Optional

from synchro_ros.model.report import REPORT_KEYS

GEARBOX_KEYS = ('from_gear', 'to_gear', 'synchronizer', 'side', 'pull_out_force_n',
                'pull_out_time_s', 'neutral_crossing_time_s', 'select_time_s',
                'total_shift_time_s', 'delta_omega_at_engage_start_rad_s',
                'gearbox_energy_balance_error')
GEARBOX_REPORT_KEYS = REPORT_KEYS + GEARBOX_KEYS


@dataclass
class ShiftRecord:
    """One gearbox shift from its first pull (or push, from neutral) to its end."""

    t_start: float
    from_gear: Optional[int]
    totals0: tuple
    t_disengaged: Optional[float] = None
    t_neutral: Optional[float] = None
    t_engage: Optional[float] = None
    pull_out_force_n: Optional[float] = None
    delta_omega_engage: Optional[float] = None   # idler minus output as the sleeve leaves neutral

    def finish(self, t: float, outcome: str, kernel: Optional[Dict[str, Any]],
               kernel_t0: float, to_gear: int, rail: Any, totals: tuple) -> Dict[str, Any]:
        """Return the report (``kernel``: the synchronizer's, None if it made none)."""
        report: Dict[str, Any] = dict.fromkeys(REPORT_KEYS)
        report.update(completed=False, clash=outcome == 'clash', outcome=outcome)
        phases = {}
        if kernel is not None:
            # The kernel's phase starts are relative to its shift's start, on its clock
            # (which starts at its reset, kernel_t0); this shift's start from the pull.
            kernel_start = kernel_t0 + kernel['shift_start_s'] - self.t_start
            for key, value in kernel.items():
                if key.startswith('phase_start_s.'):
                    phases[key] = value + kernel_start
                else:
                    report[key] = value
        report.update(
            from_gear=self.from_gear, to_gear=to_gear, synchronizer=rail.name,
            side=rail.side, pull_out_force_n=self.pull_out_force_n,
            pull_out_time_s=_span(self.t_start, self.t_disengaged)
            if self.from_gear is not None else None,
            neutral_crossing_time_s=_span(self.t_disengaged, self.t_neutral),
            select_time_s=_span(self.t_neutral, self.t_engage),
            total_shift_time_s=t - self.t_start,
            delta_omega_at_engage_start_rad_s=self.delta_omega_engage,
            gearbox_energy_balance_error=_balance(self.totals0, totals))
        report.update(phases)
        report['shift_start_s'] = self.t_start   # on the gearbox's clock
        return report


def _span(a: Optional[float], b: Optional[float]) -> Optional[float]:
    return b - a if a is not None and b is not None else None


def _balance(before: tuple, after: tuple) -> float:
    work, losses = after[0] - before[0], after[1] - before[1]
    residual = work - (after[2] - before[2]) - losses
    scale = abs(work) + abs(losses)
    return abs(residual) / scale if scale > 0 else 0.0
