"""
Flat arrays the compiled kernel reads: parameters ``P``, modes ``M`` and work ``W``.

The kernel (``dynamics``, ``guards``, ``stepper``) takes plain float64 arrays so numba
compiles it once for every parameter set.  Each array's slots are named here once; the
names become module constants (``P_J1``, ``M_PHASE``, ``W_FS``, ...) that the kernel
indexes with, so a slot is never addressed by a bare number.

- ``P`` (parameters): model values and derived constants, packed by ``pack_params``.
- ``M`` (modes): the discrete state of the hybrid automaton and the shift's peak
  figures; the ``Synchronizer`` exposes them as attributes.
- ``W`` (work): the forces of physics.md section 3 (first ``len(FORCE_NAMES)`` slots,
  in that order) and the intermediate values the guards read, as the last right-hand
  side evaluation left them.
"""

import math
from typing import Any, Callable, Dict

import numpy as np

from synchro_ros.model.state import FORCE_NAMES

# name -> value from (params, derived)
_PARAMS: Dict[str, Callable[[Any, Any], float]] = {
    'J1': lambda p, d: p.input.inertia_kgm2,
    'C1': lambda p, d: p.input.drag_viscous_nms,
    'T1': lambda p, d: p.input.drag_coulomb_nm,
    'JO': lambda p, d: p.output.inertia_kgm2,
    'C5': lambda p, d: p.output.drag_viscous_nms,
    'T5': lambda p, d: p.output.drag_coulomb_nm,
    'JHUB': lambda p, d: p.output.inertia_kgm2 + p.ring.inertia_kgm2,
    'KD': lambda p, d: p.driveline.stiffness_nm_per_rad,
    'CD': lambda p, d: p.driveline.damping_nms_per_rad,
    'JD': lambda p, d: p.driveline.inertia_kgm2,
    'SERVO_K': lambda p, d: p.actuation.servo_stiffness_n_per_m,
    'SERVO_C': lambda p, d: p.actuation.servo_damping_ns_per_m,
    'SERVO_MAX': lambda p, d: p.actuation.max_force_n,
    'LK_K': lambda p, d: p.linkage.stiffness_n_per_m,
    'LK_C': lambda p, d: p.linkage.damping_ns_per_m,
    'LK_M': lambda p, d: p.linkage.mass_kg,
    'ELASTIC': lambda p, d: float(d.elastic_linkage),
    'GAIN': lambda p, d: d.force_gain,
    'H_TRANSFER': lambda p, d: p.thermal.heat_transfer_w_per_k,
    'T_OIL': lambda p, d: p.thermal.oil_temperature_k,
    'C_RING': lambda p, d: d.ring_heat_capacity_j_per_k,
    'C_SLEEVE': lambda p, d: p.sleeve.drag_viscous_ns_per_m,
    'M_SLEEVE': lambda p, d: d.sleeve_mass_kg,
    'M_CARRIED': lambda p, d: d.carried_mass_kg,
    'FILM': lambda p, d: p.cone.oil_film_drag_nms,
    'MU0': lambda p, d: d.mu0,
    'MU_SLOPE': lambda p, d: p.cone.friction_slope_s_per_rad,
    'MU_STATIC': lambda p, d: p.cone.static_friction_coefficient,
    'CAP': lambda p, d: d.cone_capacity_m,
    'BOOST_TAN': lambda p, d: d.boost_tan,
    'SIN_ALPHA': lambda p, d: d.sin_alpha,
    'R_SUM': lambda p, d: d.cone_radius_sum_m,
    'R_RING': lambda p, d: p.chamfer.ring_radius_m,
    'R_GEAR': lambda p, d: p.chamfer.gear_radius_m,
    'MU_RING': lambda p, d: p.chamfer.ring_friction_coefficient,
    'MU_GEAR': lambda p, d: p.chamfer.gear_friction_coefficient,
    'COT_RING': lambda p, d: d.cot_ring,
    'TAN_RING': lambda p, d: d.tan_ring,
    'RING_AXIAL_PER_NORMAL': lambda p, d: d.ring_axial_per_normal,
    'NK': lambda p, d: d.detent_nk,
    'Y0': lambda p, d: p.detent.preload_compression_m,
    'Y_MAX': lambda p, d: p.detent.max_compression_m,
    'MU_DETENT': lambda p, d: p.detent.friction_coefficient,
    'TAN_GAMMA': lambda p, d: d.tan_gamma,
    'ATAN_GAMMA': lambda p, d: math.atan(d.tan_gamma),
    'ATAN_MU_DETENT': lambda p, d: math.atan(p.detent.friction_coefficient),
    'RESIDUAL': lambda p, d: d.detent_residual_n,
    'RAMP_TRAVEL': lambda p, d: d.ramp_travel_m,
    'HOLD': lambda p, d: d.neutral_hold_n,
    'JR': lambda p, d: p.ring.inertia_kgm2,
    'K_RING': lambda p, d: p.ring.axial_stiffness_n_per_m,
    'GAP': lambda p, d: p.ring.axial_gap_m,
    'INDEX_PLAY': lambda p, d: d.index_play_rad,
    'X_RING_CHAMFER': lambda p, d: p.sleeve.ring_chamfer_position_m,
    'X_GEAR_CHAMFER': lambda p, d: p.sleeve.gear_chamfer_position_m,
    'TRAVEL': lambda p, d: p.sleeve.travel_m,
    'DOG_PASS': lambda p, d: d.dog_pass_m,
    'K_CONTACT': lambda p, d: p.gear.contact_stiffness_n_per_m,
    'C_CONTACT': lambda p, d: p.gear.contact_damping_ns_per_m,
    'PITCH': lambda p, d: d.dog_pitch_rad,
    'HALF_PITCH_ARC': lambda p, d: d.half_pitch_arc_m,
    'LAND_HALF': lambda p, d: d.land_half_width_m,
    'BACKLASH_ARC': lambda p, d: d.backlash_arc_m,
    'SIN_DOG': lambda p, d: d.sin_dog,
    'COS_DOG': lambda p, d: d.cos_dog,
    'TAN_DOG': lambda p, d: d.tan_dog,
    'TOL': lambda p, d: p.numerics.event_tolerance_s,
}

_MODES = ('PHASE', 'RETURNING', 'STUCK', 'RELEASED', 'RING_MODE', 'RING_SLIP_SIGN',
          'SLIP_SIGN', 'INDEX_SIGN', 'MESH_OFFSET', 'KNOB', 'VCMD', 'VELOCITY_MODE',
          'BLOCK_POS', 'RING_DEFL', 'TRACKING', 'PEAK_SLEEVE', 'PEAK_KNOB', 'BUMP',
          'PEAK_POWER', 'TEMP_MAX')

_WORK = ('FS', 'DRIVE', 'POWER_AT_SLEEVE', 'DRAG_G', 'DRAG_O', 'DRIVE_T', 'CONE_REQUIRED',
         'CONE_STATIC', 'CHAMFER', 'INDEX_T')

RING_MODES = ('hub', 'free', 'gear')   # values of M[M_RING_MODE]

N_PARAMS, N_MODES = len(_PARAMS), len(_MODES)
N_FORCES = len(FORCE_NAMES)
N_WORK = N_FORCES + len(_WORK)

globals().update({f'P_{name}': i for i, name in enumerate(_PARAMS)})
globals().update({f'M_{name}': i for i, name in enumerate(_MODES)})
globals().update({f'F_{name.upper()}': i for i, name in enumerate(FORCE_NAMES)})
globals().update({f'W_{name}': N_FORCES + i for i, name in enumerate(_WORK)})


def pack_params(p: Any, d: Any) -> np.ndarray:
    """Return the parameter array of ``SynchroParams`` ``p`` and its ``Derived`` ``d``."""
    return np.array([fn(p, d) for fn in _PARAMS.values()], dtype=np.float64)


def mu_table(d: Any) -> np.ndarray:
    """Return the cone friction table as a (2, n) array (slip, mu); n = 0 for none."""
    return np.array([[s for s, _ in d.mu_table], [m for _, m in d.mu_table]],
                    dtype=np.float64).reshape(2, -1)
