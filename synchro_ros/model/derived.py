"""Quantities derived once from the parameters, and the rules that tie groups together."""

import math
from typing import Any, Dict

from synchro_ros.errors import ConfigError
from synchro_ros.model import layout

MIN_RING_STIFFNESS_N_PER_M = 1e6
MIN_STEP_S = 1e-6            # smallest step cap; stiffer parameters are refused
RESOLVED_RATE_STEP = 0.25    # h*|lambda| of a fork transient the held step resolves
SWING_RATE_STEP = 0.5        # h*|lambda| of the actuation's swing after the ring's release
_ACTUATION_MODES = ('model.actuation.servo_*', 'model.linkage.stiffness/damping')
SMOOTH_OMEGA_RAD_S = 0.05    # regularisation of rotational Coulomb drag (as ``dynamics``)


class Derived:
    """
    Plain attributes the hot path reads (radians, metres, newtons; no lookups).

    :param p: a ``SynchroParams``
    """

    def __init__(self, p: Any) -> None:
        self._cone_and_ring(p)
        self._dogs(p)
        self._detent(p)
        self._sleeve_and_friction(p)
        self.ring_heat_capacity_j_per_k = p.ring.mass_kg * p.thermal.specific_heat_j_per_kgk
        self.p = p

    def _cone_and_ring(self, p: Any) -> None:
        c, ch, r = p.cone, p.chamfer, p.ring
        self.sin_alpha = math.sin(math.radians(c.half_angle_deg))
        self.cone_radius_sum_m = sum(c.mean_radius_m - k * c.radius_step_m for k in range(c.count))
        self.cone_capacity_m = self.cone_radius_sum_m / self.sin_alpha  # T = mu * F * this
        self.cone_area_mm2 = sum(
            2.0 * math.pi * (c.mean_radius_m - k * c.radius_step_m) * c.width_m
            / math.cos(math.radians(c.half_angle_deg)) for k in range(c.count)) * 1e6
        self.mu_table = tuple(zip(c.friction_table_slip_rad_s, c.friction_table_mu))
        # Ring chamfers: R*dphi = tan(delta)*dx; index torque T_i = F*R_i*cot(delta + phi_i).
        delta_r = math.radians(ch.ring_pointing_angle_deg) / 2.0
        self.tan_ring = math.tan(delta_r)
        self.cot_ring = 1.0 / math.tan(delta_r + math.atan(ch.ring_friction_coefficient))
        self.index_play_rad = math.radians(r.index_play_deg)
        self.unblock_travel_m = ch.ring_radius_m * self.index_play_rad / self.tan_ring
        self.ring_axial_per_normal = math.sin(delta_r) + ch.ring_friction_coefficient * math.cos(
            delta_r)
        self.boost_tan = math.tan(math.radians(r.boost_angle_deg))

    def _dogs(self, p: Any) -> None:
        ch, g = p.chamfer, p.gear
        delta_d = math.radians(ch.gear_pointing_angle_deg) / 2.0
        self.sin_dog, self.cos_dog, self.tan_dog = math.sin(delta_d), math.cos(delta_d), \
            math.tan(delta_d)
        self.dog_pitch_rad = 2.0 * math.pi / g.dog_teeth
        self.half_pitch_arc_m = ch.gear_radius_m * self.dog_pitch_rad / 2.0
        self.backlash_arc_m = ch.gear_radius_m * math.radians(g.backlash_deg) / 2.0  # per side
        self.tooth_half_width_m = (self.half_pitch_arc_m - self.backlash_arc_m) / 2.0
        self.land_half_width_m = ch.gear_radius_m * math.radians(g.tip_land_deg) / 2.0
        self.dog_pass_m = 2.0 * (self.tooth_half_width_m - self.land_half_width_m) / self.tan_dog

    def _detent(self, p: Any) -> None:
        """Detent: F_axial = n*k*(y0 + y)*tan(gamma +- phi_d) on the ramp."""
        d = p.detent
        gamma = math.radians(d.ramp_angle_deg)
        phi_d = math.atan(d.friction_coefficient)
        self.tan_gamma = math.tan(gamma)
        self.tan_ramp_fwd = math.tan(gamma + phi_d)
        self.tan_ramp_back = math.tan(max(gamma - phi_d, 0.0))
        self.ramp_travel_m = d.max_compression_m / self.tan_gamma
        self.detent_nk = d.count * d.spring_stiffness_n_per_m
        self.release_force_n = self.detent_nk * (d.preload_compression_m + d.max_compression_m) \
            * self.tan_ramp_fwd
        self.detent_residual_n = d.friction_coefficient * self.detent_nk \
            * (d.preload_compression_m + d.max_compression_m)
        breakaway = self.detent_nk * d.preload_compression_m * self.tan_ramp_fwd
        self.neutral_hold_n = d.neutral_hold_force_n if d.kind == 'strut' else breakaway
        self.carried_mass_kg = p.ring.mass_kg + (d.mass_kg if d.kind == 'strut' else 0.0)

    def _sleeve_and_friction(self, p: Any) -> None:
        c, ch, s, lk = p.cone, p.chamfer, p.sleeve, p.linkage
        # Sleeve (plus the linkage mass when the linkage is rigid).
        # A massless spring in series passes the force unchanged: that is a rigid linkage.
        self.elastic_linkage = lk.stiffness_n_per_m > 0.0 and lk.mass_kg > 0.0
        self.sleeve_mass_kg = s.mass_kg + (0.0 if self.elastic_linkage else lk.mass_kg)
        self.force_gain = lk.ratio * lk.efficiency
        self.unblock_end_m = s.ring_chamfer_position_m + self.unblock_travel_m
        self.mu0 = c.friction_coefficient
        table = self.mu_table
        self.mu_slope_max_s_per_rad = max([c.friction_slope_s_per_rad] + [
            abs(m1 - m0) / (s1 - s0) for (s0, m0), (s1, m1) in zip(table, table[1:])
            if s1 > s0])
        self.mu_design = min((m for _, m in self.mu_table), default=self.mu0)
        boost = 1.0 / (1.0 - self.mu_design * self.cone_capacity_m * self.boost_tan
                       / ch.ring_radius_m)
        # T_c / T_i as the model decides a clash: cone torque of the boosted sleeve force
        # against the index torque of what the strut residual leaves on the chamfers.
        self.blocking_margin = self.mu_design * boost * self.cone_capacity_m / (
            ch.ring_radius_m * self.cot_ring)

    def blocking_margin_at(self, force_n: float) -> float:
        """Return T_c / T_i at sleeve force ``force_n`` (strut residual and boost in)."""
        on_chamfers = force_n - self.detent_residual_n
        if on_chamfers <= 0.0:
            return self.blocking_margin   # chamfers not loaded: the force-free limit
        return self.blocking_margin * force_n / on_chamfers

    def steps_s(self, velocity_mode: bool = False) -> tuple:
        """
        Return the largest substeps (smooth phases, dog contact, sleeve held) [s].

        The parameters' ``numerics`` steps, capped at 2/|lambda| of the stiffest term
        (RK4 is stable below about 2.8): elastic linkage, velocity servo, driveline,
        detent ramp, the viscous and Coulomb drags, the oil film and, in contact, the
        tooth contact stiffness and damping.  While the sleeve is held
        (``step_caps.phase_step``) the elastic linkage's spring and damper move the fork
        alone, so its mode has the fork's mass, not the reduced mass of fork and sleeve
        (``_held_step_s``; never below the smooth step).  The slip
        slope of mu is capped by the kernel from the cone force at each substep
        (``step_caps.dynamic_step``).

        :raises ConfigError: when a term needs steps below ``MIN_STEP_S``
        """
        rates = self._rates(velocity_mode)
        m_s, g = self.sleeve_mass_kg, self.p.gear
        rates['model.gear.contact_*'] = max((g.contact_stiffness_n_per_m / m_s) ** 0.5,
                                            g.contact_damping_ns_per_m / m_s)
        name, rate = max(rates.items(), key=lambda kv: kv[1])
        if 2.0 / rate < MIN_STEP_S:
            raise ConfigError(f'{name} needs integration steps of {2.0 / rate:.3g} s, below '
                              f'the {MIN_STEP_S:g} s minimum: too stiff to integrate')
        contact = rates.pop('model.gear.contact_*')
        smooth = min(self.p.numerics.max_step_s, 2.0 / max(rates.values()))
        return smooth, min(self.p.numerics.contact_step_s, smooth, 2.0 / contact), max(
            smooth, self._held_step_s(velocity_mode))

    def _held_step_s(self, velocity_mode: bool) -> float:
        """
        Return the largest substep while the sleeve is held (before the smooth one) [s].

        Stable is not enough for the fork: it runs into the blocked sleeve at every
        blocking, and that transient stepped at 2/|lambda| broke the energy balance (4.6
        to 7.3 % in three full-range fuzz shifts with a stiff linkage damper).  So the
        held step resolves it: at most ``RESOLVED_RATE_STEP`` / |lambda| of the fork's
        mode (the tooth contact has 0.24 at its default step).
        """
        rates = self._rates(velocity_mode, sleeve_held=True)
        fork = rates.pop('model.linkage.stiffness/damping', 0.0)
        return min(self.p.numerics.max_step_s, 2.0 / max(rates.values()),
                   RESOLVED_RATE_STEP / fork if fork > 0.0 else math.inf)

    def swing_step_s(self, velocity_mode: bool = False) -> float:
        """
        Return the substep that resolves the sleeve's mode against its actuation [s].

        ``step_caps.swing_step`` takes it while that mode swings after the ring releases
        the sleeve: ``SWING_RATE_STEP`` / |lambda| of the elastic linkage's mode of fork
        and sleeve (their reduced mass) or, velocity-driven, of the servo's mode (the
        sleeve's mass), where the smooth step keeps it only stable (h*|lambda| <= 2).
        inf without either.
        """
        rates = self._rates(velocity_mode)   # holds at most one of the two modes
        rate = max(rates.get(key, 0.0) for key in _ACTUATION_MODES)
        return SWING_RATE_STEP / rate if rate > 0.0 else math.inf

    def _rates(self, velocity_mode: bool, sleeve_held: bool = False) -> Dict[str, float]:
        """Return the eigenvalue magnitude of each stiff linear term [1/s], by its keys."""
        p = self.p
        lk, act, dl = p.linkage, p.actuation, p.driveline
        m_s = self.sleeve_mass_kg
        j1, jr = p.input.inertia_kgm2, p.ring.inertia_kgm2
        j_hub = p.output.inertia_kgm2 + jr
        modes = {}
        if velocity_mode:
            modes['model.actuation.servo_*'] = (act.servo_stiffness_n_per_m / m_s,
                                                act.servo_damping_ns_per_m / m_s)
        elif self.elastic_linkage:
            m_r = lk.mass_kg if sleeve_held else 1.0 / (1.0 / m_s + 1.0 / lk.mass_kg)
            modes['model.linkage.stiffness/damping'] = (lk.stiffness_n_per_m / m_r,
                                                        lk.damping_ns_per_m / m_r)
        j_inv = 1.0 / j_hub + 1.0 / dl.inertia_kgm2
        modes['model.driveline.stiffness/damping'] = (dl.stiffness_nm_per_rad * j_inv,
                                                      dl.damping_nms_per_rad * j_inv)
        modes['model.detent.spring_stiffness_n_per_m'] = (
            self.detent_nk * self.tan_gamma * self.tan_ramp_fwd / m_s, 0.0)
        rates = {k: max(a ** 0.5, c) for k, (a, c) in modes.items()}
        w_s = SMOOTH_OMEGA_RAD_S
        rates['model.input.drag_*'] = (p.input.drag_viscous_nms
                                       + p.input.drag_coulomb_nm / w_s) / j1
        rates['model.output.drag_*'] = (p.output.drag_viscous_nms
                                        + p.output.drag_coulomb_nm / w_s) / j_hub
        rates['model.cone.oil_film_drag_nms'] = p.cone.oil_film_drag_nms * (1.0 / j1 + 1.0 / jr)
        rates['model.sleeve.drag_viscous_ns_per_m'] = p.sleeve.drag_viscous_ns_per_m / m_s
        return rates


def check_consistency(p: Any) -> None:
    """
    Check the rules that involve more than one field.

    :raises ConfigError: naming the keys and values involved
    """
    _check_self_locking(p)
    d = Derived(p)
    c, s = p.cone, p.sleeve
    k_ring = p.ring.axial_stiffness_n_per_m
    if 0.0 < k_ring < MIN_RING_STIFFNESS_N_PER_M:
        raise ConfigError(f'model.ring.axial_stiffness_n_per_m = {k_ring:g} N/m must be 0 '
                          f'(rigid) or >= {MIN_RING_STIFFNESS_N_PER_M:g} N/m: a softer ring '
                          'would deflect by millimetres under the sleeve force')
    if d.cone_radius_sum_m <= 0.0 or c.mean_radius_m - (c.count - 1) * c.radius_step_m <= 0.0:
        raise ConfigError(f'model.cone.radius_step_m = {c.radius_step_m} m leaves no radius '
                          f'for {c.count} cones of mean radius {c.mean_radius_m} m')
    if c.static_friction_coefficient < c.friction_coefficient:
        raise ConfigError(f'model.cone.static_friction_coefficient = '
                          f'{c.static_friction_coefficient} must be >= '
                          f'model.cone.friction_coefficient = {c.friction_coefficient}')
    slips = c.friction_table_slip_rad_s
    if len(slips) != len(c.friction_table_mu) or len(slips) == 1 or \
            any(b <= a for a, b in zip(slips, slips[1:])):
        raise ConfigError('model.cone.friction_table_slip_rad_s must rise strictly and have as '
                          'many (>= 2) entries as model.cone.friction_table_mu, got '
                          f'{list(slips)} and {list(c.friction_table_mu)}')
    _require_order('model.ring.axial_gap_m + detent ramp travel', p.ring.axial_gap_m
                   + d.ramp_travel_m, 'model.sleeve.ring_chamfer_position_m',
                   s.ring_chamfer_position_m)
    _require_order('model.sleeve.ring_chamfer_position_m + ring unblocking travel',
                   d.unblock_end_m, 'model.sleeve.gear_chamfer_position_m',
                   s.gear_chamfer_position_m)
    _require_order('model.sleeve.gear_chamfer_position_m + dog chamfer depth',
                   s.gear_chamfer_position_m + d.dog_pass_m, 'model.sleeve.travel_m', s.travel_m)
    gain = p.cone.static_friction_coefficient * d.cone_capacity_m * d.boost_tan / \
        p.chamfer.ring_radius_m
    if gain >= 0.9:
        raise ConfigError(f'model.ring.boost_angle_deg = {p.ring.boost_angle_deg} deg makes the '
                          f'cone self-locking (boost gain {gain:.2f} >= 0.9)')
    if d.land_half_width_m >= d.tooth_half_width_m:
        raise ConfigError(f'model.gear.tip_land_deg = {p.gear.tip_land_deg} deg is wider than a '
                          'dog tooth')


def _check_self_locking(p: Any) -> None:
    """Refuse ramps and chamfers whose angle plus friction angle reach 90 deg."""
    ch, d = p.chamfer, p.detent
    pairs = (('model.detent.ramp_angle_deg', d.ramp_angle_deg, 'model.detent.friction_coefficient',
              d.friction_coefficient),
             ('model.chamfer.ring_pointing_angle_deg / 2', ch.ring_pointing_angle_deg / 2.0,
              'model.chamfer.ring_friction_coefficient', ch.ring_friction_coefficient),
             ('model.chamfer.gear_pointing_angle_deg / 2', ch.gear_pointing_angle_deg / 2.0,
              'model.chamfer.gear_friction_coefficient', ch.gear_friction_coefficient))
    for angle_key, angle, mu_key, mu in pairs:
        total = angle + math.degrees(math.atan(mu))
        if total >= 90.0:
            raise ConfigError(f'{angle_key} = {angle:g} deg with {mu_key} = {mu:g} '
                              f'(friction angle {math.degrees(math.atan(mu)):.3g} deg) is '
                              f'self-locking: angle + friction angle = {total:.3g} deg, '
                              'must stay below 90 deg')


def _require_order(lo_name: str, lo: float, hi_name: str, hi: float) -> None:
    if not lo < hi:
        raise ConfigError(f'{hi_name} = {hi:.6g} m must exceed {lo_name} = {lo:.6g} m')


_last_constants = [(None, None, None)]   # (params, velocity mode, constants) of the last model


def model_constants(params: Any, velocity_mode: bool) -> tuple:
    """
    Return (``Derived``, smooth, contact and held substeps, ``P``, ``MU``) of ``params``.

    The parameters are frozen, so models made one after another of the same parameters
    object (a batch over speeds or mesh angles, a twin's resets) reuse what was derived
    for the last one.  Each model gets its own copy of ``P`` (a gearbox writes its drag
    slot); the kernel never writes ``MU``.  The entry is one tuple, read and replaced
    whole (models may be made in several threads).
    """
    last_params, last_mode, constants = _last_constants[0]
    if last_params is not params or last_mode != velocity_mode:
        d = Derived(params)
        constants = (d, *d.steps_s(velocity_mode), layout.pack_params(params, d, velocity_mode),
                     layout.mu_table(d))
        _last_constants[0] = (params, velocity_mode, constants)
    d, h_smooth, h_contact, h_held, packed, mu_table = constants
    return d, h_smooth, h_contact, h_held, packed.copy(), mu_table
