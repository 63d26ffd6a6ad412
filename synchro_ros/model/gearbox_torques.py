"""
The torque laws of the gearbox around the synchronizer: clutch, engine, measured drag.

Each is a function of the state at the start of a coupling step; the gearbox holds
the torque over that step (``model.gearbox.coupling_step_s``).  The measured drag's
magnitude is held too, but it acts in the kernel as its Coulomb drag, whose direction
follows the speed within the step (so its loss only grows).
"""

import bisect
import math

import numpy as np

from synchro_ros.model.gearbox_params import ClutchGroup, EngineGroup, GearboxGroup


def clutch_capacity_nm(c: ClutchGroup, engagement: float) -> float:
    """Return the clutch capacity at ``engagement`` (0 open: the residual drag; 1 closed)."""
    return c.drag_torque_nm + engagement * (c.capacity_nm - c.drag_torque_nm)


class Clutch:
    """
    The clutch disc: a torsional damper in series with the friction facings.

    The damper winds up by the slip between engine and input shaft; the torque,
    k * windup + c * slip, is limited by the capacity, and a wind-up beyond
    capacity / k slips on the facings.  A closed clutch so passes the engine torque at
    once (no slip needed), an open one its residual drag.
    """

    def __init__(self, c: ClutchGroup) -> None:
        self.c, self.windup_rad = c, 0.0

    def torque_nm(self, engagement: float, slip_rad_s: float) -> float:
        """Return the torque from engine to input shaft over the next step [N*m]."""
        c = self.c
        cap = clutch_capacity_nm(c, engagement)
        t = c.damper_stiffness_nm_per_rad * self.windup_rad + \
            c.damper_damping_nms_per_rad * slip_rad_s
        return min(max(t, -cap), cap)

    def advance(self, engagement: float, slip_angle_rad: float) -> float:
        """Wind the damper by ``slip_angle_rad`` (facings slip beyond capacity); return dE [J]."""
        c = self.c
        k = c.damper_stiffness_nm_per_rad
        limit = clutch_capacity_nm(c, engagement) / k
        before = self.windup_rad
        self.windup_rad = min(max(before + slip_angle_rad, -limit), limit)
        return 0.5 * k * (self.windup_rad ** 2 - before ** 2)

    def stored_j(self) -> float:
        """Return the damper's elastic energy [J]."""
        return 0.5 * self.c.damper_stiffness_nm_per_rad * self.windup_rad ** 2


def engine_torque_nm(e: EngineGroup, omega_rad_s: float, throttle_nm: float) -> float:
    """Return governor + throttle torque (at most the maximum) minus motoring friction."""
    governor = e.governor_gain_nms * max(e.idle_speed_rad_s - omega_rad_s, 0.0)
    drive = min(governor + max(throttle_nm, 0.0), e.max_torque_nm)
    return drive - e.friction_nm * math.tanh(omega_rad_s / 0.5)


class DragTable:
    """Measured drag of the input side (torque against speed) at the oil temperature."""

    def __init__(self, g: GearboxGroup, oil_temperature_k: float) -> None:
        self.speeds = np.asarray(g.drag_table_speed_rad_s, dtype=float)
        if not len(self.speeds):
            self.torques = self.speeds
            self._xs, self._ys = [], []
            return
        rows = np.asarray(g.drag_table_torque_nm, dtype=float).reshape(
            max(1, len(g.drag_table_temperature_k)), len(self.speeds))
        temps = g.drag_table_temperature_k
        if len(temps) > 1:
            # Linear between rows, the end rows held beyond them.
            self.torques = np.array([np.interp(oil_temperature_k, temps, rows[:, k])
                                     for k in range(len(self.speeds))])
        else:
            self.torques = rows[0]
        self._xs, self._ys = self.speeds.tolist(), self.torques.tolist()

    @property
    def active(self) -> bool:
        """Return True if a table is given."""
        return bool(len(self.speeds))

    def magnitude_nm(self, omega_rad_s: float) -> float:
        """Return the table's drag torque at speed ``|omega|`` (linear, ends held) [N*m]."""
        xs, ys = self._xs, self._ys
        if not xs:
            return 0.0
        x = abs(omega_rad_s)
        if x <= xs[0]:
            return ys[0]
        k = bisect.bisect_right(xs, x)
        if k >= len(xs):
            return ys[-1]
        return ys[k - 1] + (ys[k] - ys[k - 1]) * (x - xs[k - 1]) / (xs[k] - xs[k - 1])
