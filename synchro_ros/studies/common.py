"""Shared pieces of the studies: the study result, closed forms, ideal parameters, CSV."""

import csv
from dataclasses import dataclass, field
import math
from typing import Any, Dict, List, Mapping, Optional, Sequence

from synchro_ros.errors import OutputError
from synchro_ros.io.config import load_preset, Preset
from synchro_ros.model import SynchroParams

# The closed forms of physics.md s5 assume no drag, a rigid output with an inertia far
# above J1, a rigid linkage passing the force unchanged and constant friction.
IDEAL_OVERRIDES: Dict[str, Any] = {
    'input.drag_viscous_nms': 0.0, 'input.drag_coulomb_nm': 0.0,
    'output.inertia_kgm2': 1e8, 'output.drag_viscous_nms': 0.0,
    'output.drag_coulomb_nm': 0.0, 'driveline.stiffness_nm_per_rad': 0.0,
    'driveline.damping_nms_per_rad': 0.0, 'cone.oil_film_drag_nms': 0.0,
    'linkage.stiffness_n_per_m': 0.0, 'linkage.ratio': 1.0, 'linkage.efficiency': 1.0,
    'cone.friction_slope_s_per_rad': 0.0, 'cone.friction_table_slip_rad_s': [],
    'cone.friction_table_mu': [],
}


@dataclass
class StudyResult:
    """
    What a study computed: one row per point (the CSV) and what the figure needs.

    ``columns`` fixes the CSV column order; ``meta`` holds constants for the figure.
    """

    name: str
    title: str
    rows: List[Dict[str, Any]]
    columns: List[str]
    meta: Dict[str, Any] = field(default_factory=dict)

    def select(self, **match: Any) -> List[Dict[str, Any]]:
        """Return the rows whose fields equal ``match``."""
        return [r for r in self.rows if all(r.get(k) == v for k, v in match.items())]


def load(preset: str, overrides: Optional[Mapping[str, Any]] = None) -> Preset:
    """
    Load a preset (name or YAML path) with ``overrides``.

    :raises ConfigError: for an unknown preset or a bad override
    """
    return load_preset(preset, dict(overrides or {}))


def ideal(preset: str) -> Preset:
    """Return ``preset`` with the closed-form assumptions (:data:`IDEAL_OVERRIDES`)."""
    return load(preset, IDEAL_OVERRIDES)


def sleeve_force_gain(params: SynchroParams) -> float:
    """Return eta * i: sleeve force per knob force."""
    return params.linkage.ratio * params.linkage.efficiency


def spread(base: float, factors: Sequence[float]) -> List[float]:
    """Return ``base`` times each factor (study ranges relative to the preset)."""
    return [base * f for f in factors]


def csv_cell(value: Any) -> str:
    """Return a CSV cell: '' for None, true/false, floats to 9 significant digits."""
    if value is None:
        return ''
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return f'{value:.9g}'
    return str(value)


def write_csv(result: StudyResult, path: str) -> None:
    """
    Write the study rows to ``path`` in ``result.columns`` order.

    :raises OutputError: if the file cannot be written
    """
    try:
        with open(path, 'w', newline='') as out:
            writer = csv.writer(out)
            writer.writerow(result.columns)
            for row in result.rows:
                writer.writerow([csv_cell(row.get(c)) for c in result.columns])
    except OSError as err:
        raise OutputError(f'cannot write {path!r}: {err.strerror}') from None


def report_value(report: Optional[Mapping[str, Any]], key: str) -> Optional[float]:
    """Return a finite numeric report value, or None."""
    if not report:
        return None
    value = report.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value) if math.isfinite(value) else None
