"""
The closed forms of the synchronization (physics.md s5), for tests, studies, benchmarks.

They hold under the ideal assumptions: constant sleeve force, no drag, a rigid output
(inertia much larger than the gear's) and constant friction.  The model does not use
them; they are what it is checked against.
"""

import math
from typing import Optional

from synchro_ros.model.params import SynchroParams


def cone_radius_sum_m(params: SynchroParams) -> float:
    """Return the summed mean radius of the cones in series [m]."""
    c = params.cone
    return sum(c.mean_radius_m - k * c.radius_step_m for k in range(c.count))


def sin_alpha(params: SynchroParams) -> float:
    """Return the sine of the cone half angle."""
    return math.sin(math.radians(params.cone.half_angle_deg))


def sync_time_s(params: SynchroParams, sleeve_force_n: float, delta_omega_rad_s: float,
                inertia_kgm2: Optional[float] = None) -> float:
    """Return t_s = J1 * dw0 * sin(alpha) / (mu_c * F_a * R_c) [s] (J1: or ``inertia``)."""
    j = params.input.inertia_kgm2 if inertia_kgm2 is None else inertia_kgm2
    return j * abs(delta_omega_rad_s) * sin_alpha(params) / (
        params.cone.friction_coefficient * sleeve_force_n * cone_radius_sum_m(params))


def friction_work_j(inertia_kgm2: float, delta_omega_rad_s: float) -> float:
    """Return W = J1 * dw0^2 / 2, the cone friction work without drag [J]."""
    return 0.5 * inertia_kgm2 * delta_omega_rad_s ** 2
