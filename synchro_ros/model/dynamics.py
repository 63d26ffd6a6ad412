"""
Equations of motion, one function per phase, with that phase's constraints built in.

Each phase function writes the derivative of the whole state vector (constrained
coordinates follow the bodies they are locked to) and the forces of physics.md
section 3 into ``self.f``.  The energy ledger rows integrate input power and every
dissipation, so the balance is checked in every run.
"""

import math
from typing import List

from synchro_ros.model import contact
from synchro_ros.model.phases import Phase
from synchro_ros.model.state import (E_CONE, E_DAMP, E_DRAG, E_FRIC, E_IN, FORCE_NAMES,
                                     IMP_KNOB, IMP_SL, N_STATE, PHI_SR, T_RING, TH_D, TH_G,
                                     TH_O, V_FK, V_SL, W_D, W_G, W_O, W_SR, X_FK, X_REF, X_SD,
                                     X_SL, X_SR, Y_SD)

SMOOTH_SPEED_M_S = 0.02      # regularisation of axial Coulomb friction signs
SMOOTH_OMEGA_RAD_S = 0.05    # regularisation of rotational Coulomb drag signs


def _sgn(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


class Dynamics:
    """Mixin of ``Synchronizer``: the right-hand side of every phase."""

    def _rhs(self, y: List[float]) -> List[float]:
        dy = [0.0] * N_STATE
        f = dict.fromkeys(FORCE_NAMES, 0.0)
        self.f = f
        self._common(y, dy, f)
        _RHS[self.phase](self, y, dy, f)
        return dy

    # ---------------------------------------------------------------- shared parts
    def _common(self, y: List[float], dy: List[float], f: dict) -> None:
        p, d = self.p, self.d
        wg, wo = y[W_G], y[W_O]
        self.t_drag_g = -p.input.drag_viscous_nms * wg - p.input.drag_coulomb_nm * math.tanh(
            wg / SMOOTH_OMEGA_RAD_S)
        self.t_drag_o = -p.output.drag_viscous_nms * wo - p.output.drag_coulomb_nm * math.tanh(
            wo / SMOOTH_OMEGA_RAD_S)
        dl = p.driveline
        t_dr = dl.stiffness_nm_per_rad * (y[TH_O] - y[TH_D]) + dl.damping_nms_per_rad * (
            wo - y[W_D])
        self.t_drive = t_dr
        f['driveline_torque_nm'] = t_dr
        dy[TH_G], dy[TH_O], dy[TH_D] = wg, wo, y[W_D]
        dy[W_D] = t_dr / dl.inertia_kgm2
        dy[E_DRAG] = -(self.t_drag_g * wg + self.t_drag_o * wo)
        dy[E_DAMP] = dl.damping_nms_per_rad * (wo - y[W_D]) ** 2
        # Actuation: force through the linkage, or the velocity servo.
        f['knob_force_n'] = self.knob_force_n
        dy[IMP_KNOB] = self.knob_force_n
        if self.velocity_mode:
            act = p.actuation
            fs = act.servo_stiffness_n_per_m * (y[X_REF] - y[X_SL]) + \
                act.servo_damping_ns_per_m * (self.sleeve_velocity_cmd - y[V_SL])
            # Conditional integration (anti-windup): the reference waits while the
            # actuator is at its force limit in the commanded direction.
            saturated = abs(fs) >= act.max_force_n and fs * self.sleeve_velocity_cmd > 0.0
            dy[X_REF] = 0.0 if saturated else self.sleeve_velocity_cmd
            fs = max(-act.max_force_n, min(act.max_force_n, fs))
            self.in_power_at_sleeve = True
            # Braking to the commanded speed is not a pull-back; a backward command is.
            self.drive_force = fs if self.sleeve_velocity_cmd < 0.0 else max(fs, 0.0)
        elif d.elastic_linkage:
            lk = p.linkage
            fa = self.drive_force = d.force_gain * self.knob_force_n
            fs = lk.stiffness_n_per_m * (y[X_FK] - y[X_SL]) + lk.damping_ns_per_m * (
                y[V_FK] - y[V_SL])
            dy[X_FK] = y[V_FK]
            dy[V_FK] = (fa - fs) / lk.mass_kg
            dy[E_IN] = fa * y[V_FK]
            dy[E_DAMP] += lk.damping_ns_per_m * (y[V_FK] - y[V_SL]) ** 2
            self.in_power_at_sleeve = False
        else:
            fs = self.drive_force = d.force_gain * self.knob_force_n
            self.in_power_at_sleeve = True
        self.fs = fs
        f['sleeve_force_n'] = fs
        dy[IMP_SL] = fs
        # Ring heating is filled in by the phase (friction power), cooling here.
        th = p.thermal
        dy[T_RING] = -th.heat_transfer_w_per_k * (y[T_RING] - th.oil_temperature_k) \
            / d.ring_heat_capacity_j_per_k

    def _sleeve_moves(self, y: List[float], dy: List[float], accel: float) -> None:
        """Integrate a free sleeve; charge input power and viscous drag."""
        v = y[V_SL]
        dy[X_SL], dy[V_SL] = v, accel
        if self.in_power_at_sleeve:
            dy[E_IN] = self.fs * v
        dy[E_DRAG] += self.p.sleeve.drag_viscous_ns_per_m * v * v

    def _mu(self, slip: float) -> float:
        table = self.d.mu_table
        a = abs(slip)
        if table:
            if a <= table[0][0]:
                return table[0][1]
            for (s0, m0), (s1, m1) in zip(table, table[1:]):
                if a <= s1:
                    return m0 + (m1 - m0) * (a - s0) / (s1 - s0)
            return table[-1][1]
        return self.d.mu0 + self.p.cone.friction_slope_s_per_rad * a

    def _boost(self, mu: float) -> float:
        """Return the factor by which the hub boost surfaces raise the cone force."""
        return 1.0 / (1.0 - mu * self.d.cone_capacity_m * self.d.boost_tan / self.p.chamfer.
                      ring_radius_m) if self.d.boost_tan else 1.0

    def _cone_on_hub(self, y: List[float], dy: List[float], f: dict, f_axial: float,
                     t_gear: float, t_hub: float, j_gear: float, j_hub: float) -> None:
        """Gear against a ring locked to the hub: slipping or stuck cone (Karnopp)."""
        d = self.d
        wg, wo = y[W_G], y[W_O]
        slip = wg - wo
        t_film = self.p.cone.oil_film_drag_nms * slip
        t_gear -= t_film
        t_hub += t_film
        dy[E_DRAG] += t_film * slip
        mu = self._mu(slip)
        boost = self._boost(mu)
        f_cone = max(f_axial, 0.0) * boost
        if self.cone_stuck:
            a = (t_gear + t_hub) / (j_gear + j_hub)
            t_cone = j_gear * a - t_gear   # torque the cone carries into the gear
            dy[W_G] = dy[W_O] = a
            power = 0.0
        else:
            t_cone = -self.slip_sign * mu * f_cone * d.cone_capacity_m
            dy[W_G] = (t_gear + t_cone) / j_gear
            dy[W_O] = (t_hub - t_cone) / j_hub
            power = -t_cone * slip
        self.t_cone_required = t_cone
        self.cone_static_capacity = self.p.cone.static_friction_coefficient * f_cone * \
            d.cone_capacity_m
        self._cone_report(f, f_cone, t_cone, power, dy)
        # Before unblocking the ring lugs carry the cone torque to the hub; after it,
        # the sleeve tooth flanks between the ring teeth do (their friction, mu_i times
        # a few newtons, is neglected).
        carrier = 'ring_chamfer_normal_n' if self.phase >= Phase.SECOND_FREE_FLY else \
            'hub_lug_normal_n'
        f[carrier] = abs(t_cone) / self.p.chamfer.ring_radius_m
        f['hub_boost_force_n'] = f_cone - max(f_axial, 0.0)
        dy[W_SR] = dy[W_O]

    def _cone_report(self, f: dict, f_cone: float, t_cone: float, power: float,
                     dy: List[float]) -> None:
        f['cone_axial_n'] = f_cone
        f['cone_normal_n'] = f_cone / self.d.sin_alpha
        f['cone_torque_nm'] = t_cone
        f['cone_friction_tangential_n'] = abs(t_cone) / self.d.cone_radius_sum_m
        f['friction_power_w'] = power
        dy[E_CONE] = power
        dy[T_RING] += power / self.d.ring_heat_capacity_j_per_k

    def _free_gear(self, y: List[float], dy: List[float], f: dict) -> None:
        """Gear and hub apart, ring on the hub, cone unloaded (film only)."""
        self._cone_on_hub(y, dy, f, 0.0, self.t_drag_g, self.t_drag_o - self.t_drive,
                          self.p.input.inertia_kgm2, self.j_hub_ring)

    # ---------------------------------------------------------------- phases
    def _rhs_neutral(self, y: List[float], dy: List[float], f: dict) -> None:
        self._free_gear(y, dy, f)
        f['detent_spring_n'] = self.d.detent_nk * self.p.detent.preload_compression_m

    def _rhs_first_free_fly(self, y: List[float], dy: List[float], f: dict) -> None:
        d = self.d
        m = d.sleeve_mass_kg + (0.0 if self.returning else d.carried_mass_kg)
        accel = (self.fs - self.p.sleeve.drag_viscous_ns_per_m * y[V_SL]) / m
        self._sleeve_moves(y, dy, accel)
        if not self.returning:
            dy[X_SR] = dy[X_SD] = y[V_SL]
        self._free_gear(y, dy, f)
        f['detent_spring_n'] = d.detent_nk * self.p.detent.preload_compression_m

    def _detent(self, y: List[float], dy: List[float], f: dict) -> float:
        """Return the detent's axial force on the sleeve (pushing the ring) [N]."""
        d, dp = self.d, self.p.detent
        v = y[V_SL]
        if self.detent_released:
            radial = d.detent_nk * (dp.preload_compression_m + dp.max_compression_m)
            force = dp.friction_coefficient * radial * math.tanh(v / SMOOTH_SPEED_M_S)
            dy[E_FRIC] += force * v
            f['detent_friction_n'] = abs(force)
        else:
            radial = d.detent_nk * (dp.preload_compression_m + y[Y_SD])
            gamma_eff = math.atan(d.tan_gamma) + math.atan(dp.friction_coefficient) * math.tanh(
                v / SMOOTH_SPEED_M_S)
            force = radial * math.tan(gamma_eff)
            dy[Y_SD] = v * d.tan_gamma
            dy[E_FRIC] += (force - radial * d.tan_gamma) * v
            f['detent_friction_n'] = abs(force - radial * d.tan_gamma)
        f['detent_axial_n'] = force
        f['detent_spring_n'] = radial
        f['strut_ring_normal_n'] = max(force, 0.0)
        return force

    def _rhs_presync(self, y: List[float], dy: List[float], f: dict) -> None:
        p, d = self.p, self.d
        f_det = self._detent(y, dy, f)
        accel = (self.fs - f_det - p.sleeve.drag_viscous_ns_per_m * y[V_SL]) / d.sleeve_mass_kg
        self._sleeve_moves(y, dy, accel)
        f_ax = max(f_det, 0.0)
        if self.ring_mode == 'hub':
            self._cone_on_hub(y, dy, f, f_ax, self.t_drag_g, self.t_drag_o - self.t_drive,
                              p.input.inertia_kgm2, self.j_hub_ring)
            return
        # Ring turning towards its index position: strut friction on its lugs.
        wg, wr, wo = y[W_G], y[W_SR], y[W_O]
        # The lugs slide on the struts in the direction the cone drags the ring.
        t_lug = p.detent.friction_coefficient * f_ax * p.chamfer.ring_radius_m * \
            self.ring_slip_sign
        f['strut_lug_friction_n'] = abs(t_lug) / p.chamfer.ring_radius_m
        dy[E_FRIC] += t_lug * (wr - wo)
        dy[PHI_SR] = wr - wo
        dy[W_O] = (self.t_drag_o - self.t_drive + t_lug) / p.output.inertia_kgm2
        if self.ring_mode == 'gear':
            j_g = p.input.inertia_kgm2 + p.ring.inertia_kgm2
            dy[W_G] = dy[W_SR] = (self.t_drag_g - t_lug) / j_g
            self._cone_report(f, f_ax, 0.0, 0.0, dy)
            return
        slip = wg - wr
        t_film = p.cone.oil_film_drag_nms * slip
        t_cone = -_sgn(slip) * self._mu(slip) * f_ax * d.cone_capacity_m
        dy[W_G] = (self.t_drag_g + t_cone - t_film) / p.input.inertia_kgm2
        dy[W_SR] = (-t_cone + t_film - t_lug) / p.ring.inertia_kgm2
        dy[E_DRAG] += t_film * slip
        self._cone_report(f, f_ax, t_cone, -t_cone * slip, dy)

    def _rhs_synchronization(self, y: List[float], dy: List[float], f: dict) -> None:
        p, d = self.p, self.d
        self._cone_on_hub(y, dy, f, self.fs, self.t_drag_g, self.t_drag_o - self.t_drive,
                          p.input.inertia_kgm2, self.j_hub_ring)
        f_ch = max(self.fs - d.detent_residual_n, 0.0)
        self.index_torque = f_ch * p.chamfer.ring_radius_m * d.cot_ring
        normal = f_ch / (d.ring_axial_per_normal)
        f['ring_chamfer_normal_n'] = normal
        f['ring_chamfer_friction_n'] = p.chamfer.ring_friction_coefficient * normal
        f['strut_ring_normal_n'] = min(self.fs, d.detent_residual_n)
        f['hub_lug_normal_n'] = max(abs(f['cone_torque_nm']) - self.index_torque, 0.0) / \
            p.chamfer.ring_radius_m

    def _rhs_ring_unblocking(self, y: List[float], dy: List[float], f: dict) -> None:
        """Sleeve turns the ring (stuck on the gear) back: one degree of freedom."""
        p, d = self.p, self.d
        v, sig = y[V_SL], self.index_sign
        a_arm = p.chamfer.ring_radius_m * d.cot_ring
        b_kin = d.tan_ring / p.chamfer.ring_radius_m
        j_g = p.input.inertia_kgm2 + p.ring.inertia_kgm2
        j_o = p.output.inertia_kgm2
        m_s = d.sleeve_mass_kg
        t_g, t_o = self.t_drag_g, self.t_drag_o - self.t_drive
        f_res = d.detent_residual_n * math.tanh(v / SMOOTH_SPEED_M_S)
        f_net = self.fs - p.sleeve.drag_viscous_ns_per_m * v - f_res
        f_ch = (sig * (t_g / j_g - t_o / j_o) + b_kin * f_net / m_s) / (
            a_arm * (1.0 / j_g + 1.0 / j_o) + b_kin / m_s)
        self.chamfer_force = f_ch
        self._sleeve_moves(y, dy, (f_net - f_ch) / m_s)
        dy[W_G] = dy[W_SR] = (t_g - sig * f_ch * a_arm) / j_g
        dy[W_O] = (t_o + sig * f_ch * a_arm) / j_o
        dy[PHI_SR] = y[W_G] - y[W_O]
        # Whatever the chamfer does not pass on to the bodies is friction.
        dy[E_FRIC] += f_ch * v + sig * f_ch * a_arm * (y[W_G] - y[W_O]) + f_res * v
        normal = f_ch / d.ring_axial_per_normal
        f['ring_chamfer_normal_n'] = normal
        f['ring_chamfer_friction_n'] = p.chamfer.ring_friction_coefficient * normal
        f['cone_axial_n'] = f_ch
        f['cone_normal_n'] = f_ch / d.sin_alpha
        f['cone_torque_nm'] = -sig * f_ch * a_arm
        f['detent_friction_n'] = abs(f_res)

    def _rhs_free_sleeve(self, y: List[float], dy: List[float], f: dict,
                         f_contact: float = 0.0) -> float:
        """Integrate the sleeve off its constraints; return the strut push on the ring."""
        p, d = self.p, self.d
        v = y[V_SL]
        f_res = d.detent_residual_n * math.tanh(v / SMOOTH_SPEED_M_S)
        accel = (self.fs - p.sleeve.drag_viscous_ns_per_m * v - f_res + f_contact) / \
            d.sleeve_mass_kg
        self._sleeve_moves(y, dy, accel)
        dy[E_FRIC] += f_res * v
        f['detent_friction_n'] = abs(f_res)
        f['strut_ring_normal_n'] = max(f_res, 0.0)
        return max(f_res, 0.0)

    def _rhs_second_free_fly(self, y: List[float], dy: List[float], f: dict) -> None:
        f_ax = self._rhs_free_sleeve(y, dy, f)
        self._cone_on_hub(y, dy, f, f_ax, self.t_drag_g, self.t_drag_o - self.t_drive,
                          self.p.input.inertia_kgm2, self.j_hub_ring)

    def _rhs_dog(self, y: List[float], dy: List[float], f: dict) -> None:
        """Phases 6 to 8: penalty contact of the sleeve teeth with the dog teeth."""
        p, d = self.p, self.d
        z = y[X_SL] - p.sleeve.gear_chamfer_position_m
        s = self._mesh_arc(y)
        sdot = p.chamfer.gear_radius_m * (y[W_O] - y[W_G])
        g = p.gear
        f_ax, f_s, normal, fric, loss, _ = contact.dog_force(
            d, g.contact_stiffness_n_per_m, g.contact_damping_ns_per_m,
            p.chamfer.gear_friction_coefficient, z, s, y[V_SL], sdot)
        f_cone = self._rhs_free_sleeve(y, dy, f, f_ax)
        r = p.chamfer.gear_radius_m
        self._cone_on_hub(y, dy, f, f_cone, self.t_drag_g - r * f_s,
                          self.t_drag_o - self.t_drive + r * f_s, p.input.inertia_kgm2,
                          self.j_hub_ring)
        dy[E_FRIC] += loss
        f['gear_tooth_normal_n'] = normal
        f['gear_tooth_friction_n'] = fric
        f['gear_tooth_axial_n'] = -f_ax

    def _rhs_engaged(self, y: List[float], dy: List[float], f: dict) -> None:
        p = self.p
        a = (self.t_drag_g + self.t_drag_o - self.t_drive) / (
            p.input.inertia_kgm2 + self.j_hub_ring)
        dy[W_G] = dy[W_O] = dy[W_SR] = a

    def _rhs_clash(self, y: List[float], dy: List[float], f: dict) -> None:
        self._free_gear(y, dy, f)


_RHS = {
    Phase.NEUTRAL: Dynamics._rhs_neutral,
    Phase.FIRST_FREE_FLY: Dynamics._rhs_first_free_fly,
    Phase.PRESYNC: Dynamics._rhs_presync,
    Phase.SYNCHRONIZATION: Dynamics._rhs_synchronization,
    Phase.RING_UNBLOCKING: Dynamics._rhs_ring_unblocking,
    Phase.SECOND_FREE_FLY: Dynamics._rhs_second_free_fly,
    Phase.SECOND_BUMP_START: Dynamics._rhs_dog,
    Phase.GEAR_TURNING: Dynamics._rhs_dog,
    Phase.LAST_FREE_FLY: Dynamics._rhs_dog,
    Phase.ENGAGED: Dynamics._rhs_engaged,
    Phase.CLASH: Dynamics._rhs_clash,
}
