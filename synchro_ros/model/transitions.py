"""
Transitions as data: per phase, the events (compiled guards) and what they do.

A guard (``guards.guard``) fires when it becomes positive.  The stepper locates the
crossing inside the step (so transition times do not depend on the step size) and
then calls the handler, which switches phase or mode and applies impacts (plastic,
their kinetic energy loss booked in the ledger).
"""

from typing import Callable, Dict, Tuple

import numpy as np

from synchro_ros.model import guards as G
from synchro_ros.model.phases import Phase
from synchro_ros.model.state import E_IMPACT, PHI_SR, V_SL, W_G, W_O, W_SR, X_SD, X_SL, X_SR, Y_SD


def _sgn(x: float) -> float:
    return 1.0 if x >= 0.0 else -1.0


class Transitions:
    """Mixin of ``Synchronizer``: the event handlers."""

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
        self.delta_omega_sync_start = float(self.y[W_G] - self.y[W_O])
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


Handler = Callable[[Transitions], None]
T = Transitions
_SLIP = (('slip_zero', G.SLIP_ZERO, T._h_slip_zero), ('unstick', G.UNSTICK, T._h_unstick))
_PULL = (('pull_back', G.PULL_BACK, T._h_pull_back),)

EVENTS: Dict[Phase, Tuple[Tuple[str, int, Handler], ...]] = {
    Phase.NEUTRAL: (('shift_start', G.SHIFT_START, T._h_shift_start),),
    Phase.FIRST_FREE_FLY: (('ring_contact', G.RING_CONTACT, T._h_ring_contact),
                           ('neutral_reached', G.NEUTRAL_REACHED, T._h_neutral_reached),
                           ) + _PULL,
    Phase.PRESYNC: (('detent_release', G.DETENT_RELEASE, T._h_detent_release),
                    ('ring_index', G.RING_INDEX, T._h_ring_index),
                    ('ring_grip', G.RING_GRIP, T._h_ring_grip),
                    ('ring_chamfer', G.RING_CHAMFER, T._h_ring_chamfer)) + _SLIP + _PULL,
    Phase.SYNCHRONIZATION: (('locked', G.LOCKED, T._h_locked),
                            ('unblocked', G.UNBLOCKED, T._h_unblocked),
                            ('sleeve_released', G.SLEEVE_RELEASED, T._h_sleeve_released),
                            ) + _SLIP,
    Phase.RING_UNBLOCKING: (('ring_aligned', G.RING_ALIGNED, T._h_ring_aligned),
                            ('chamfer_separation', G.CHAMFER_SEPARATION, T._h_pull_back),
                            ) + _PULL,
    Phase.SECOND_FREE_FLY: (('dog_plane', G.DOG_PLANE, T._h_dog_plane),) + _SLIP + _PULL,
    Phase.SECOND_BUMP_START: (('contact', G.CONTACT, T._h_contact),
                              ('chamfers_passed', G.CHAMFERS_PASSED, T._h_chamfers_passed),
                              ) + _SLIP + _PULL,
    Phase.GEAR_TURNING: (('chamfers_passed', G.CHAMFERS_PASSED, T._h_chamfers_passed),
                         ) + _SLIP + _PULL,
    Phase.LAST_FREE_FLY: (('end_stop', G.END_STOP, T._h_end_stop),) + _SLIP + _PULL,
    Phase.ENGAGED: (('disengage', G.PULL_BACK, T._h_pull_back),),
    Phase.CLASH: (('disengage', G.PULL_BACK, T._h_pull_back),),
}

# The guards each phase watches, for the compiled stepper (rows padded with -1).
GUARD_TABLE = np.full((len(Phase), max(map(len, EVENTS.values()))), -1, dtype=np.int64)
for _phase, _events in EVENTS.items():
    GUARD_TABLE[_phase, :len(_events)] = [gid for _, gid, _ in _events]

MESH_SITUATIONS = ('straight', 'flank_forward', 'flank_backward', 'tip_to_tip')


def classify_mesh(d: object, arc_m: float) -> str:
    """Return Liu & Tseng's mesh situation for a sleeve tooth at arc offset ``arc_m``."""
    a = abs(arc_m)
    if a <= d.backlash_arc_m:
        return 'straight'
    if a > d.half_pitch_arc_m - 2.0 * d.land_half_width_m:
        return 'tip_to_tip'
    return 'flank_forward' if arc_m > 0.0 else 'flank_backward'
