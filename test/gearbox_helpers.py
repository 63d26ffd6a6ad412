"""Shared builders for the gearbox tests: ideal gearboxes and a stepping driver."""

from typing import Any, Dict

from synchro_ros.io.gearbox_config import load_gearbox_preset
from synchro_ros.model.gearbox_params import GearboxParams

# The closed forms assume no drag anywhere, a rigid output and a rigid linkage passing
# the knob force unchanged (as test/model_helpers.IDEAL), and an open clutch without drag.
IDEAL_GEARBOX: Dict[str, Any] = {
    'gearbox.input_drag_viscous_nms': 0.0, 'gearbox.input_drag_coulomb_nm': 0.0,
    'gearbox.drag_table_speed_rad_s': [], 'gearbox.drag_table_torque_nm': [],
    'gearbox.drag_table_temperature_k': [], 'clutch.drag_torque_nm': 0.0,
    'output.inertia_kgm2': 1e8, 'output.drag_viscous_nms': 0.0,
    'output.drag_coulomb_nm': 0.0, 'driveline.stiffness_nm_per_rad': 0.0,
    'driveline.damping_nms_per_rad': 0.0, 'cone.oil_film_drag_nms': 0.0,
    'linkage.stiffness_n_per_m': 0.0, 'linkage.ratio': 1.0, 'linkage.efficiency': 1.0,
}


def ideal_gearbox(preset: str = 'passenger_car_6speed', **over: Any) -> GearboxParams:
    """Return a gearbox preset with the closed-form assumptions and ``over`` ('__' = '.')."""
    mapping = dict(IDEAL_GEARBOX)
    mapping.update({k.replace('__', '.'): v for k, v in over.items()})
    return load_gearbox_preset(preset, mapping).params
