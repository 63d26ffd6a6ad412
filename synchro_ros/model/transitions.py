"""
Transitions as data: per phase, the events (guard functions) and what they do.

A guard ``g(y)`` fires when it becomes positive.  The stepper locates the crossing
inside the step (so transition times do not depend on the step size) and then calls
the handler, which switches phase or mode and applies impacts (plastic, their kinetic
energy loss booked in the ledger).
"""

from typing import Callable, Dict, List, Tuple

from synchro_ros.model import contact
from synchro_ros.model.phases import Phase
from synchro_ros.model.state import (E_IMPACT, PHI_SR, V_SL, W_G, W_O, W_SR, X_SD, X_SL,
                                     X_SR, Y_SD)

INACTIVE = -1.0


def _sgn(x: float) -> float:
    return 1.0 if x >= 0.0 else -1.0


class Transitions:
    """Mixin of ``Synchronizer``: guards and handlers."""

    # ---------------------------------------------------------------- guards
    def _g_shift_start(self, y: List[float]) -> float:
        return self.fs - self.d.neutral_hold_n

    def _g_pull_back(self, y: List[float]) -> float:
        if self.returning:
            return INACTIVE
        return -self.drive_force - self.d.neutral_hold_n

    def _g_ring_contact(self, y: List[float]) -> float:
        return INACTIVE if self.returning else y[X_SL] - self.p.ring.axial_gap_m

    def _g_neutral_reached(self, y: List[float]) -> float:
        return -y[X_SL] if self.returning else INACTIVE

    def _g_detent_release(self, y: List[float]) -> float:
        if self.detent_released:
            return INACTIVE
        return y[X_SL] - y[X_SD] - self.d.ramp_travel_m

    def _g_ring_index(self, y: List[float]) -> float:
        if self.ring_mode == 'hub':
            return INACTIVE
        return abs(y[PHI_SR]) - self.d.index_play_rad

    def _g_ring_grip(self, y: List[float]) -> float:
        if self.ring_mode != 'free':
            return INACTIVE
        return -self.ring_slip_sign * (y[W_G] - y[W_SR])

    def _g_slip_zero(self, y: List[float]) -> float:
        if self.ring_mode != 'hub' or self.cone_stuck:
            return INACTIVE
        return -self.slip_sign * (y[W_G] - y[W_O])

    def _g_unstick(self, y: List[float]) -> float:
        if self.ring_mode != 'hub' or not self.cone_stuck:
            return INACTIVE
        return abs(self.t_cone_required) - self.cone_static_capacity - 1e-9

    def _g_ring_chamfer(self, y: List[float]) -> float:
        if y[V_SL] <= 0.0 and self.fs <= 0.0:
            return INACTIVE   # resting on (or leaving) the chamfers: no new impact
        return y[X_SL] - self.p.sleeve.ring_chamfer_position_m

    def _g_locked(self, y: List[float]) -> float:
        return 1.0 if self.cone_stuck else INACTIVE

    def _g_unblocked(self, y: List[float]) -> float:
        if self.cone_stuck:
            return INACTIVE
        return self.index_torque - abs(self.f['cone_torque_nm']) - 1e-9

    def _g_sleeve_released(self, y: List[float]) -> float:
        return -self.fs

    def _g_ring_aligned(self, y: List[float]) -> float:
        return -self.index_sign * y[PHI_SR]

    def _g_chamfer_separation(self, y: List[float]) -> float:
        return -self.chamfer_force

    def _g_dog_plane(self, y: List[float]) -> float:
        return y[X_SL] - self.p.sleeve.gear_chamfer_position_m

    def _g_contact(self, y: List[float]) -> float:
        return contact.penetration(self.d, y[X_SL] - self.p.sleeve.gear_chamfer_position_m,
                                   self._mesh_arc(y))[0]

    def _g_chamfers_passed(self, y: List[float]) -> float:
        return y[X_SL] - self.p.sleeve.gear_chamfer_position_m - self.d.dog_pass_m

    def _g_end_stop(self, y: List[float]) -> float:
        return y[X_SL] - self.p.sleeve.travel_m

    # ---------------------------------------------------------------- handlers
    def _impact(self, joule: float) -> None:
        self.y[E_IMPACT] += max(joule, 0.0)

    def _stop_sleeve(self) -> None:
        self._impact(0.5 * self.d.sleeve_mass_kg * self.y[V_SL] ** 2)
        self.y[V_SL] = 0.0

    def _ring_to_hub(self, phi: float) -> None:
        """Lock the ring to the hub at angle ``phi`` (plastic lug impact)."""
        y, jr, jh = self.y, self.p.ring.inertia_kgm2, self.p.output.inertia_kgm2
        w = (jr * y[W_SR] + jh * y[W_O]) / (jr + jh)
        self._impact(0.5 * jr * jh / (jr + jh) * (y[W_SR] - y[W_O]) ** 2)
        y[W_SR] = y[W_O] = w
        y[PHI_SR] = phi
        self.ring_mode = 'hub'
        self.cone_stuck = False
        self.slip_sign = _sgn(y[W_G] - y[W_O])

    def _merge_gear_hub(self) -> None:
        """Give gear and hub their common speed, conserving momentum."""
        y, j1, jh = self.y, self.p.input.inertia_kgm2, self.j_hub_ring
        w = (j1 * y[W_G] + jh * y[W_O]) / (j1 + jh)
        self._impact(0.5 * j1 * jh / (j1 + jh) * (y[W_G] - y[W_O]) ** 2)
        y[W_G] = y[W_O] = y[W_SR] = w

    def _h_shift_start(self) -> None:
        self._enter(Phase.FIRST_FREE_FLY, 'shift force above the neutral holding force')
        self.tracker.start(self)

    def _h_pull_back(self) -> None:
        if self.phase == Phase.RING_UNBLOCKING or self.ring_mode != 'hub':
            self._ring_to_hub(0.0)
        self._release_ring_deflection()
        self.cone_stuck = False
        self.slip_sign = _sgn(self.y[W_G] - self.y[W_O])
        self.returning = True
        self._enter(Phase.FIRST_FREE_FLY, 'pulled back towards neutral')

    def _h_ring_contact(self) -> None:
        y = self.y
        self._impact(0.5 * self.d.carried_mass_kg * y[V_SL] ** 2)
        y[X_SR] = y[X_SD] = self.p.ring.axial_gap_m
        self.ring_slip_sign = _sgn(y[W_G] - y[W_O])
        if abs(y[PHI_SR]) < self.d.index_play_rad:
            self.ring_mode = 'free'   # not indexed yet: the cone torque turns it
        else:
            self.slip_sign = self.ring_slip_sign
        self._enter(Phase.PRESYNC, 'ring touches the cone')

    def _h_neutral_reached(self) -> None:
        y, dp = self.y, self.p.detent
        self._stop_sleeve()
        nk = self.d.detent_nk
        self._impact(0.5 * nk * ((dp.preload_compression_m + y[Y_SD]) ** 2
                                 - dp.preload_compression_m ** 2))
        y[X_SL] = y[X_SR] = y[X_SD] = y[Y_SD] = 0.0
        self.returning = False
        self.detent_released = False
        self._enter(Phase.NEUTRAL, 'sleeve back in neutral')
        if self.tracker.active:
            self._finish_shift('aborted')

    def _h_detent_release(self) -> None:
        self.detent_released = True
        self.y[Y_SD] = self.p.detent.max_compression_m
        self._note('detent released')

    def _h_ring_index(self) -> None:
        y = self.y
        self.index_sign = _sgn(y[PHI_SR])
        self._ring_to_hub(self.index_sign * self.d.index_play_rad)
        self._note('ring at its index position')

    def _h_ring_grip(self) -> None:
        y, j1, jr = self.y, self.p.input.inertia_kgm2, self.p.ring.inertia_kgm2
        w = (j1 * y[W_G] + jr * y[W_SR]) / (j1 + jr)
        self._impact(0.5 * j1 * jr / (j1 + jr) * (y[W_G] - y[W_SR]) ** 2)
        y[W_G] = y[W_SR] = w
        self.ring_mode = 'gear'
        self._note('ring sticks to the cone before indexing')

    def _h_slip_zero(self) -> None:
        """Karnopp test at zero slip: lock if the static friction can hold."""
        self._merge_gear_hub()
        self.cone_stuck = True
        self._eval(self.y)
        if abs(self.t_cone_required) <= self.cone_static_capacity:
            self._note('cone locked')
            return
        self.cone_stuck = False
        self.slip_sign = _sgn(-self.t_cone_required)
        self._note('slip reverses (static friction exceeded)')

    def _h_unstick(self) -> None:
        self.cone_stuck = False
        self.slip_sign = _sgn(-self.t_cone_required)
        self._note('cone breaks loose')

    def _h_ring_chamfer(self) -> None:
        if self.ring_mode != 'hub':
            self._ring_to_hub(0.0)
            self._enter(Phase.SECOND_FREE_FLY, 'ring not indexed: sleeve passes unblocked')
            return
        self._stop_sleeve()
        self.block_position_m = self.y[X_SL] = self.p.sleeve.ring_chamfer_position_m
        self.delta_omega_sync_start = self.y[W_G] - self.y[W_O]
        self._enter(Phase.SYNCHRONIZATION, 'sleeve on the ring chamfers')

    def _h_locked(self) -> None:
        self._enter(Phase.RING_UNBLOCKING, 'speeds equal and the cone holds')
        self.ring_mode = 'gear'

    def _h_unblocked(self) -> None:
        slip = self.y[W_G] - self.y[W_O]
        if abs(slip) > self.p.gear.clash_speed_threshold_rad_s:
            self._clash(f'blocking lost at slip {slip:.3g} rad/s')
            return
        self._merge_gear_hub()
        self.cone_stuck = True
        self._h_locked()

    def _h_sleeve_released(self) -> None:
        self._release_ring_deflection()
        self._enter(Phase.PRESYNC, 'sleeve force gone: sleeve leaves the chamfers')

    def _h_ring_aligned(self) -> None:
        # The aligned ring is held by the sleeve teeth and still stuck on the cone: it
        # stops the gear's turning relative to the hub (plastic), then the cone unloads
        # and only drag can re-open a slip (Karnopp test against the residual force).
        self._ring_to_hub(0.0)
        self._merge_gear_hub()
        self.cone_stuck = True
        self._release_ring_deflection()
        self._enter(Phase.SECOND_FREE_FLY, 'sleeve past the ring teeth')

    def _h_dog_plane(self) -> None:
        y = self.y
        slip = y[W_G] - y[W_O]
        if abs(slip) > self.p.gear.clash_speed_threshold_rad_s:
            self._clash(f'dog teeth met at slip {slip:.3g} rad/s')
            return
        self._set_mesh_angle()
        self._enter(Phase.SECOND_BUMP_START, f'dog chamfers reached ({self.mesh_situation})')

    def _h_contact(self) -> None:
        self._enter(Phase.GEAR_TURNING, 'sleeve meets the dog chamfers')

    def _h_chamfers_passed(self) -> None:
        self._enter(Phase.LAST_FREE_FLY, 'dog chamfers passed')

    def _h_end_stop(self) -> None:
        self._impact(self.contact_energy_j(self.y))
        self._stop_sleeve()
        self.y[X_SL] = self.p.sleeve.travel_m
        self._merge_gear_hub()
        self._enter(Phase.ENGAGED, 'sleeve at its end stop')
        self._finish_shift('engaged')

    def _clash(self, reason: str) -> None:
        self._stop_sleeve()
        self._enter(Phase.CLASH, reason)
        self._finish_shift('clash')

    def _release_ring_deflection(self) -> None:
        if self.ring_deflection_m:
            k = self.p.ring.axial_stiffness_n_per_m
            self._impact(0.5 * k * self.ring_deflection_m ** 2)
            self.ring_deflection_m = 0.0


Guard = Callable[[Transitions, List[float]], float]
Handler = Callable[[Transitions], None]
T = Transitions
_SLIP = (('slip_zero', T._g_slip_zero, T._h_slip_zero),
         ('unstick', T._g_unstick, T._h_unstick))
_PULL = (('pull_back', T._g_pull_back, T._h_pull_back),)

EVENTS: Dict[Phase, Tuple[Tuple[str, Guard, Handler], ...]] = {
    Phase.NEUTRAL: (('shift_start', T._g_shift_start, T._h_shift_start),),
    Phase.FIRST_FREE_FLY: (('ring_contact', T._g_ring_contact, T._h_ring_contact),
                           ('neutral_reached', T._g_neutral_reached, T._h_neutral_reached),
                           ) + _PULL,
    Phase.PRESYNC: (('detent_release', T._g_detent_release, T._h_detent_release),
                    ('ring_index', T._g_ring_index, T._h_ring_index),
                    ('ring_grip', T._g_ring_grip, T._h_ring_grip),
                    ('ring_chamfer', T._g_ring_chamfer, T._h_ring_chamfer)) + _SLIP + _PULL,
    Phase.SYNCHRONIZATION: (('locked', T._g_locked, T._h_locked),
                            ('unblocked', T._g_unblocked, T._h_unblocked),
                            ('sleeve_released', T._g_sleeve_released, T._h_sleeve_released),
                            ) + _SLIP,
    Phase.RING_UNBLOCKING: (('ring_aligned', T._g_ring_aligned, T._h_ring_aligned),
                            ('chamfer_separation', T._g_chamfer_separation, T._h_pull_back),
                            ) + _PULL,
    Phase.SECOND_FREE_FLY: (('dog_plane', T._g_dog_plane, T._h_dog_plane),) + _SLIP + _PULL,
    Phase.SECOND_BUMP_START: (('contact', T._g_contact, T._h_contact),
                              ('chamfers_passed', T._g_chamfers_passed, T._h_chamfers_passed),
                              ) + _SLIP + _PULL,
    Phase.GEAR_TURNING: (('chamfers_passed', T._g_chamfers_passed, T._h_chamfers_passed),
                         ) + _SLIP + _PULL,
    Phase.LAST_FREE_FLY: (('end_stop', T._g_end_stop, T._h_end_stop),) + _SLIP + _PULL,
    Phase.ENGAGED: (('disengage', T._g_pull_back, T._h_pull_back),),
    Phase.CLASH: (('disengage', T._g_pull_back, T._h_pull_back),),
}

MESH_SITUATIONS = ('straight', 'flank_forward', 'flank_backward', 'tip_to_tip')


def classify_mesh(d: object, arc_m: float) -> str:
    """Return Liu & Tseng's mesh situation for a sleeve tooth at arc offset ``arc_m``."""
    a = abs(arc_m)
    if a <= d.backlash_arc_m:
        return 'straight'
    if a > d.half_pitch_arc_m - 2.0 * d.land_half_width_m:
        return 'tip_to_tip'
    return 'flank_forward' if arc_m > 0.0 else 'flank_backward'


def wrap_angle(angle: float, pitch: float) -> float:
    """Wrap ``angle`` to [-pitch/2, pitch/2)."""
    return (angle + 0.5 * pitch) % pitch - 0.5 * pitch
