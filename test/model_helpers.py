"""Shared builders for the model tests: ideal parameter sets next to their closed forms."""

from typing import Any, Dict, Optional

from synchro_ros.io.config import load_preset
from synchro_ros.model import closed_forms
from synchro_ros.model import Command, InitialState, Phase, simulate, StepProfile, \
    Synchronizer, SynchroParams

# The closed forms of physics.md s5 assume: no drag, rigid output (inertia >> J1),
# a rigid linkage passing the force unchanged, and constant friction.
IDEAL = {
    'input.drag_viscous_nms': 0.0, 'input.drag_coulomb_nm': 0.0,
    'output.inertia_kgm2': 1e8, 'output.drag_viscous_nms': 0.0,
    'output.drag_coulomb_nm': 0.0, 'driveline.stiffness_nm_per_rad': 0.0,
    'driveline.damping_nms_per_rad': 0.0, 'cone.oil_film_drag_nms': 0.0,
    'linkage.stiffness_n_per_m': 0.0, 'linkage.ratio': 1.0, 'linkage.efficiency': 1.0,
}


def ideal_params(preset: str = 'passenger_car', **over: Any) -> SynchroParams:
    """Return a preset with the closed-form assumptions and ``over`` (dotted keys, '__')."""
    mapping: Dict[str, Any] = dict(IDEAL)
    mapping.update({k.replace('__', '.'): v for k, v in over.items()})
    return load_preset(preset, mapping).params


def sync_constants(p: SynchroParams) -> Dict[str, float]:
    """Return sin(alpha) and the summed cone radius of ``p``."""
    return {'sin_alpha': closed_forms.sin_alpha(p), 'radius_m': closed_forms.cone_radius_sum_m(p)}


def closed_form_sync_time(p: SynchroParams, force_n: float, dw0: float,
                          inertia: Optional[float] = None) -> float:
    """t_s = J * dw0 * sin(alpha) / (mu * F * R_c)."""
    return closed_forms.sync_time_s(p, force_n, dw0, inertia)


def run(p: SynchroParams, force_n: float = 400.0, w_in: float = 300.0, w_out: float = 210.0,
        mesh: Optional[float] = 0.0, **kw: Any) -> Any:
    """Simulate one step-force shift (knob force = sleeve force with the ideal linkage)."""
    return simulate(p, StepProfile(force_n), InitialState(w_in, w_out), mesh, **kw)


def run_until(sync: Synchronizer, phase: Phase, force_n: float, dt_s: float = 1e-4,
              limit_s: float = 2.0) -> None:
    """Step ``sync`` under a constant knob force until it reaches ``phase``."""
    while sync.phase != phase:
        sync.step(dt_s, Command(knob_force_n=force_n))
        assert sync.t < limit_s, f'{phase.public_name} not reached (in {sync.phase.public_name})'
