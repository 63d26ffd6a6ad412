"""
Pulling the sleeve out of an engaged gear, and on to neutral.

The sleeve (with the linkage mass reflected to it, rigid) is pulled against the
engaged rail's detent and the loaded dogs, T_dog / R_dog * tan(beta + phi) (beta the
back taper, mu = tan(phi) the flank friction; mu * T_dog / R_dog without taper), where
T_dog is the torque the dogs carry: small with the clutch open, the engine's (times
the ratio) with it closed and driving.  Coulomb friction, semi-implicit: a sleeve at
rest stays while the pull does not exceed the resistance.
"""

import math

from synchro_ros.model.layout import Aux, Par
from synchro_ros.model.params import SynchroParams

# Plain int slots (indexing numpy with an IntEnum member is slow).
_DRAG_G, _DRAG_O, _DRIVE_T = int(Aux.DRAG_G), int(Aux.DRAG_O), int(Aux.DRIVE_T)
_J1, _JHUB = int(Par.J1), int(Par.JHUB)


def resistance_n(g, side: SynchroParams, t_dog_nm: float) -> float:
    """
    Return what holds the sleeve in: the rail detent plus the loaded dogs.

    The dog flanks, back-tapered by beta with friction mu = tan(phi), resist a pull with
    |T_dog| / R_dog * tan(beta + phi).
    """
    phi = math.atan(side.chamfer.gear_friction_coefficient)
    beta = math.radians(g.dog_back_taper_deg)
    return g.engaged_detent_force_n + abs(t_dog_nm) / side.chamfer.gear_radius_m * \
        math.tan(beta + phi)


def dog_torque_nm(sync) -> float:
    """Return the torque the dogs carry in the kernel's engaged phase (gear side) [N*m]."""
    A, P = sync.A, sync.P
    drag_g = float(A[_DRAG_G])
    a = (drag_g + float(A[_DRAG_O]) - float(A[_DRIVE_T])) / (float(P[_J1]) + float(P[_JHUB]))
    return float(P[_J1]) * a - drag_g


class PullOut:
    """The pulled sleeve: distance from neutral towards the engaged side, and speed."""

    def __init__(self) -> None:
        self.position_m, self.velocity_m_s, self.resistance_n = 0.0, 0.0, 0.0

    def engage(self, travel_m: float) -> None:
        """Put the sleeve at the end stop of an engaged gear, at rest."""
        self.position_m, self.velocity_m_s = travel_m, 0.0

    @staticmethod
    def mass_kg(s: SynchroParams) -> float:
        """Return the mass moved: sleeve plus the linkage reflected to it."""
        return s.sleeve.mass_kg + s.linkage.mass_kg

    def kinetic_j(self, s: SynchroParams) -> float:
        """Return the kinetic energy of the pulled sleeve [J]."""
        return 0.5 * self.mass_kg(s) * self.velocity_m_s ** 2

    def step(self, h: float, pull_n: float, resist_n: float, s: SynchroParams) -> tuple:
        """
        Move for ``h`` under the pull towards neutral against ``resist_n``.

        :return: (work of the pull, friction loss, impact loss at the stops) [J]
        """
        m, u0, v0 = self.mass_kg(s), self.position_m, self.velocity_m_s
        v = v0 - h * pull_n / m
        dv = h * resist_n / m
        v = min(0.0, v + dv) if v < 0.0 else max(0.0, v - dv)
        u = u0 + h * v
        ke0, ke1 = 0.5 * m * v0 * v0, 0.5 * m * v * v
        impact = 0.0
        travel = s.sleeve.travel_m
        if u <= 0.0 or u >= travel:   # the neutral notch or the end stop: plastic
            u, impact, v = min(max(u, 0.0), travel), ke1, 0.0
        work = pull_n * (u0 - u)
        self.position_m, self.velocity_m_s = u, v
        return work, work - (ke1 - ke0), impact
