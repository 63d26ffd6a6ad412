"""Per-run parameter table of the batch engine: model values and derived constants."""

import math
from typing import Tuple

from synchro_ros.model.derived import Derived

# Per-run parameters: name -> function of (params, derived).
_PARAMS = {
    'j1': lambda p, d: p.input.inertia_kgm2, 'c1': lambda p, d: p.input.drag_viscous_nms,
    'cc1': lambda p, d: p.input.drag_coulomb_nm, 'j5': lambda p, d: p.output.inertia_kgm2,
    'c5': lambda p, d: p.output.drag_viscous_nms, 'cc5': lambda p, d: p.output.drag_coulomb_nm,
    'jd': lambda p, d: p.driveline.inertia_kgm2,
    'kd': lambda p, d: p.driveline.stiffness_nm_per_rad,
    'cd': lambda p, d: p.driveline.damping_nms_per_rad,
    'mu1': lambda p, d: p.cone.friction_slope_s_per_rad,
    'mus': lambda p, d: p.cone.static_friction_coefficient,
    'film': lambda p, d: p.cone.oil_film_drag_nms, 'ri': lambda p, d: p.chamfer.ring_radius_m,
    'mug': lambda p, d: p.chamfer.gear_friction_coefficient,
    'rd': lambda p, d: p.chamfer.gear_radius_m,
    'kc': lambda p, d: p.gear.contact_stiffness_n_per_m,
    'cc': lambda p, d: p.gear.contact_damping_ns_per_m,
    'clash': lambda p, d: p.gear.clash_speed_threshold_rad_s,
    'jsr': lambda p, d: p.ring.inertia_kgm2, 'gap': lambda p, d: p.ring.axial_gap_m,
    'kr': lambda p, d: p.ring.axial_stiffness_n_per_m,
    'csl': lambda p, d: p.sleeve.drag_viscous_ns_per_m,
    'xrc': lambda p, d: p.sleeve.ring_chamfer_position_m,
    'xgc': lambda p, d: p.sleeve.gear_chamfer_position_m, 'travel': lambda p, d: p.sleeve.travel_m,
    'y0': lambda p, d: p.detent.preload_compression_m,
    'ymax': lambda p, d: p.detent.max_compression_m,
    'kl': lambda p, d: p.linkage.stiffness_n_per_m, 'cl': lambda p, d: p.linkage.damping_ns_per_m,
    'ml': lambda p, d: p.linkage.mass_kg, 'hth': lambda p, d: p.thermal.heat_transfer_w_per_k,
    'toil': lambda p, d: p.thermal.oil_temperature_k, 'hmax': lambda p, d: d.steps_s()[0],
    'hcon': lambda p, d: d.steps_s()[1],
    'tol': lambda p, d: p.numerics.event_tolerance_s,
    'sin_alpha': lambda p, d: d.sin_alpha, 'cap': lambda p, d: d.cone_capacity_m,
    'area': lambda p, d: d.cone_area_mm2, 'cot_ring': lambda p, d: d.cot_ring,
    'iplay': lambda p, d: d.index_play_rad, 'btan': lambda p, d: d.boost_tan,
    'sin_dog': lambda p, d: d.sin_dog, 'cos_dog': lambda p, d: d.cos_dog,
    'tan_dog': lambda p, d: d.tan_dog, 'pitch': lambda p, d: d.dog_pitch_rad,
    'bl': lambda p, d: d.backlash_arc_m, 'dpass': lambda p, d: d.dog_pass_m,
    'tan_gamma': lambda p, d: d.tan_gamma, 'ramp': lambda p, d: d.ramp_travel_m,
    'nk': lambda p, d: d.detent_nk, 'resid': lambda p, d: d.detent_residual_n,
    'hold': lambda p, d: d.neutral_hold_n, 'carried': lambda p, d: d.carried_mass_kg,
    'msl': lambda p, d: d.sleeve_mass_kg, 'gain': lambda p, d: d.force_gain,
    'mu0': lambda p, d: d.mu0, 'margin': lambda p, d: d.blocking_margin,
    'cth': lambda p, d: d.ring_heat_capacity_j_per_k,
    # Combinations the single-run model forms on the fly (same operands, same result).
    'jhub': lambda p, d: p.output.inertia_kgm2 + p.ring.inertia_kgm2,
    'jsum': lambda p, d: p.input.inertia_kgm2 + (p.output.inertia_kgm2 + p.ring.inertia_kgm2),
    'mff': lambda p, d: d.sleeve_mass_kg + d.carried_mass_kg,
    'atan_g': lambda p, d: math.atan(d.tan_gamma),
    'atan_mu': lambda p, d: math.atan(p.detent.friction_coefficient),
    'mud_rad': lambda p, d: p.detent.friction_coefficient * (d.detent_nk * (
        p.detent.preload_compression_m + p.detent.max_compression_m)),
    'rad_rel': lambda p, d: d.detent_nk * (p.detent.preload_compression_m
                                           + p.detent.max_compression_m),
    'a_arm': lambda p, d: p.chamfer.ring_radius_m * d.cot_ring,
    'b_kin': lambda p, d: d.tan_ring / p.chamfer.ring_radius_m,
    'jg4': lambda p, d: p.input.inertia_kgm2 + p.ring.inertia_kgm2,
    'ru_den': lambda p, d: p.chamfer.ring_radius_m * d.cot_ring * (
        1.0 / (p.input.inertia_kgm2 + p.ring.inertia_kgm2) + 1.0 / p.output.inertia_kgm2)
    + d.tan_ring / p.chamfer.ring_radius_m / d.sleeve_mass_kg,
    'edge': lambda p, d: d.half_pitch_arc_m - 2.0 * d.land_half_width_m,
    'half_pitch': lambda p, d: 0.5 * d.dog_pitch_rad,
}


def param_row(p: object, d: Derived, table_len: int) -> Tuple[float, ...]:
    """
    Return the per-run parameter values of one parameter set, in ``param_names`` order.

    :param p: a ``SynchroParams``
    :param d: its ``Derived``
    :param table_len: length of the friction tables of the batch group
    :return: the values, then the friction table slips and mus
    """
    base = tuple(float(f(p, d)) for f in _PARAMS.values())
    slips = tuple(float(s) for s, _ in d.mu_table)
    mus = tuple(float(m) for _, m in d.mu_table)
    return base + slips + mus if table_len else base


def param_names(table_len: int) -> Tuple[str, ...]:
    """Return the names of ``param_row``'s values for tables of ``table_len`` points."""
    return tuple(_PARAMS) + tuple(f'ts{j}' for j in range(table_len)) + tuple(
        f'tm{j}' for j in range(table_len))
