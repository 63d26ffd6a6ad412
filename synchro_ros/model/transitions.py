"""
Transitions as data: per phase, the events (compiled guards) and what they do.

A guard (``guards.guard``) fires when it becomes positive.  The stepper locates the
crossing inside the step (so transition times do not depend on the step size) and
then calls the handler, which switches phase or mode and applies impacts (plastic,
their kinetic energy loss booked in the ledger).
"""

from typing import Callable, Dict, Optional, Protocol, Tuple

import numpy as np

from synchro_ros.model import guards as G
from synchro_ros.model.phases import Phase
from synchro_ros.model.signs import direction
from synchro_ros.model.state import E_IMPACT, PHI_SR, V_SL, W_G, W_O, W_SR, X_SD, X_SL, X_SR, Y_SD


class Host(Protocol):
    """
    What the event handlers use of the model they act on (``Synchronizer``).

    They change the state ``y`` in place and the modes, and call back for the
    bookkeeping of phases and of the shift report.
    """

    y: np.ndarray
    phase: Phase
    ring_mode: str
    returning: bool
    cone_stuck: bool
    detent_released: bool
    on_flank: bool                 # the dog contact has passed to the flank
    slip_sign: float
    ring_slip_sign: float
    index_sign: float
    block_position_m: float
    ring_deflection_m: float
    delta_omega_sync_start: Optional[float]
    mesh_situation: Optional[str]
    shift_active: bool             # a shift is being tracked for its report
    t_cone_required: float         # of the last evaluation (``evaluate``)
    cone_static_capacity: float

    def enter(self, phase: Phase, reason: str) -> None:
        """Switch to ``phase`` (logged with ``reason``)."""

    def note(self, reason: str) -> None:
        """Log a mode change inside a phase."""

    def start_shift(self) -> None:
        """Begin tracking a shift for its report."""

    def finish_shift(self, outcome: str) -> None:
        """End the tracked shift with ``outcome`` and make its report."""

    def evaluate(self) -> None:
        """Evaluate the right-hand side at ``y`` (forces and guard inputs)."""

    def set_mesh_angle(self) -> None:
        """Fix the sleeve-to-gap angle at the dog plane."""

    def contact_energy_j(self, y: np.ndarray) -> float:
        """Return the elastic energy in the dog tooth contact at ``y`` [J]."""


class Transitions:
    """
    The event handlers: what each transition does to the model ``host``.

    :param host: the model the handlers act on (its interface: ``Host``)
    :param params: its ``SynchroParams``
    :param derived: its ``Derived`` values
    :param j_hub_ring: inertia of the hub with the ring locked to it [kg*m^2]
    """

    def __init__(self, host: Host, params: object, derived: object,
                 j_hub_ring: float) -> None:
        self.host, self.p, self.d, self.j_hub_ring = host, params, derived, j_hub_ring

    # ---------------------------------------------------------------- handlers
    def _impact(self, joule: float) -> None:
        h = self.host
        h.y[E_IMPACT] += max(joule, 0.0)

    def _stop_sleeve(self) -> None:
        h = self.host
        self._impact(0.5 * self.d.sleeve_mass_kg * h.y[V_SL] ** 2)
        h.y[V_SL] = 0.0

    def _ring_to_hub(self, phi: float) -> None:
        """Lock the ring to the hub at angle ``phi`` (plastic lug impact)."""
        h = self.host
        y, jr, jh = h.y, self.p.ring.inertia_kgm2, self.p.output.inertia_kgm2
        w = (jr * y[W_SR] + jh * y[W_O]) / (jr + jh)
        self._impact(0.5 * jr * jh / (jr + jh) * (y[W_SR] - y[W_O]) ** 2)
        y[W_SR] = y[W_O] = w
        y[PHI_SR] = phi
        h.ring_mode = 'hub'
        h.cone_stuck = False
        h.slip_sign = direction(y[W_G] - y[W_O])

    def _merge_gear_hub(self) -> None:
        """Give gear and hub their common speed, conserving momentum."""
        h = self.host
        y, j1, jh = h.y, self.p.input.inertia_kgm2, self.j_hub_ring
        w = (j1 * y[W_G] + jh * y[W_O]) / (j1 + jh)
        self._impact(0.5 * j1 * jh / (j1 + jh) * (y[W_G] - y[W_O]) ** 2)
        y[W_G] = y[W_O] = y[W_SR] = w

    def _h_shift_start(self) -> None:
        h = self.host
        h.enter(Phase.FIRST_FREE_FLY, 'shift force above the neutral holding force')
        h.start_shift()

    def _h_pull_back(self) -> None:
        h = self.host
        if h.phase == Phase.RING_UNBLOCKING or h.ring_mode != 'hub':
            self._ring_to_hub(0.0)
        self._release_ring_deflection()
        h.cone_stuck = False
        h.slip_sign = direction(h.y[W_G] - h.y[W_O])
        h.returning = True
        h.enter(Phase.FIRST_FREE_FLY, 'pulled back towards neutral')

    def _h_ring_contact(self) -> None:
        h = self.host
        y = h.y
        self._impact(0.5 * self.d.carried_mass_kg * y[V_SL] ** 2)
        y[X_SR] = y[X_SD] = self.p.ring.axial_gap_m
        h.ring_slip_sign = direction(y[W_G] - y[W_O])
        if abs(y[PHI_SR]) < self.d.index_play_rad:
            h.ring_mode = 'free'   # not indexed yet: the cone torque turns it
        else:
            h.slip_sign = h.ring_slip_sign
        h.enter(Phase.PRESYNC, 'ring touches the cone')

    def _h_neutral_reached(self) -> None:
        h = self.host
        y, dp = h.y, self.p.detent
        self._stop_sleeve()
        nk = self.d.detent_nk
        self._impact(0.5 * nk * ((dp.preload_compression_m + y[Y_SD]) ** 2
                                 - dp.preload_compression_m ** 2))
        y[X_SL] = y[X_SR] = y[X_SD] = y[Y_SD] = 0.0
        h.returning = False
        h.detent_released = False
        h.enter(Phase.NEUTRAL, 'sleeve back in neutral')
        if h.shift_active:
            h.finish_shift('aborted')

    def _h_detent_release(self) -> None:
        h = self.host
        h.detent_released = True
        h.y[Y_SD] = self.p.detent.max_compression_m
        h.note('detent released')

    def _h_ring_index(self) -> None:
        h = self.host
        y = h.y
        h.index_sign = direction(y[PHI_SR])
        self._ring_to_hub(h.index_sign * self.d.index_play_rad)
        h.note('ring at its index position')

    def _h_ring_grip(self) -> None:
        h = self.host
        y, j1, jr = h.y, self.p.input.inertia_kgm2, self.p.ring.inertia_kgm2
        w = (j1 * y[W_G] + jr * y[W_SR]) / (j1 + jr)
        self._impact(0.5 * j1 * jr / (j1 + jr) * (y[W_G] - y[W_SR]) ** 2)
        y[W_G] = y[W_SR] = w
        h.ring_mode = 'gear'
        h.note('ring sticks to the cone before indexing')

    def _h_slip_zero(self) -> None:
        """Karnopp test at zero slip: lock if the static friction can hold."""
        h = self.host
        self._merge_gear_hub()
        h.cone_stuck = True
        h.evaluate()
        if abs(h.t_cone_required) <= h.cone_static_capacity:
            h.note('cone locked')
            return
        h.cone_stuck = False
        h.slip_sign = direction(-h.t_cone_required)
        h.note('slip reverses (static friction exceeded)')

    def _h_unstick(self) -> None:
        h = self.host
        h.cone_stuck = False
        h.slip_sign = direction(-h.t_cone_required)
        h.note('cone breaks loose')

    def _h_ring_chamfer(self) -> None:
        h = self.host
        if h.ring_mode != 'hub':
            self._ring_to_hub(0.0)
            h.enter(Phase.SECOND_FREE_FLY, 'ring not indexed: sleeve passes unblocked')
            return
        self._stop_sleeve()
        h.block_position_m = h.y[X_SL] = self.p.sleeve.ring_chamfer_position_m
        h.delta_omega_sync_start = float(h.y[W_G] - h.y[W_O])
        h.enter(Phase.SYNCHRONIZATION, 'sleeve on the ring chamfers')

    def _h_locked(self) -> None:
        h = self.host
        h.enter(Phase.RING_UNBLOCKING, 'speeds equal and the cone holds')
        h.ring_mode = 'gear'

    def _h_unblocked(self) -> None:
        h = self.host
        slip = h.y[W_G] - h.y[W_O]
        if abs(slip) > self.p.gear.clash_speed_threshold_rad_s:
            self._clash(f'blocking lost at slip {slip:.3g} rad/s')
            return
        self._merge_gear_hub()
        h.cone_stuck = True
        self._h_locked()

    def _h_sleeve_released(self) -> None:
        h = self.host
        self._release_ring_deflection()
        h.enter(Phase.PRESYNC, 'sleeve force gone: sleeve leaves the chamfers')

    def _h_ring_aligned(self) -> None:
        h = self.host
        # The sleeve teeth hold the aligned ring on the hub (plastic lug impact).  The
        # gear keeps its speed: the cone, now pressed by the strut residual alone, has
        # no impulse to stop it.  It sticks only at zero slip if its static capacity
        # holds (Karnopp); else the gear slips on and meets the dogs slipping.
        self._ring_to_hub(0.0)
        self._release_ring_deflection()
        h.enter(Phase.SECOND_FREE_FLY, 'sleeve past the ring teeth')
        if h.y[W_G] == h.y[W_O]:
            self._h_slip_zero()

    def _h_chamfer_open(self) -> None:
        """Go on freely: the ring turned off the sleeve chamfers by itself."""
        self._h_ring_aligned()

    def _h_ring_reblock(self) -> None:
        """Block the sleeve again: the ring turned back to its index position."""
        h = self.host
        self._stop_sleeve()
        self._ring_to_hub(h.index_sign * self.d.index_play_rad)
        h.enter(Phase.SYNCHRONIZATION, 'ring back at its index position: blocked again')

    def _h_return_stop(self) -> None:
        """Stop a returning sleeve pushed forward again at its end stop."""
        h = self.host
        h.returning = False
        h.y[X_SL] = self.p.sleeve.travel_m   # held at the stop, not past it
        slip = h.y[W_G] - h.y[W_O]
        if abs(slip) > self.p.gear.clash_speed_threshold_rad_s:
            self._clash(f'end stop reached at slip {slip:.3g} rad/s')
            return
        self._h_end_stop()

    def _h_dog_plane(self) -> None:
        h = self.host
        y = h.y
        slip = y[W_G] - y[W_O]
        if self._dogs_ratchet(slip, y[V_SL]):
            self._clash(f'dog chamfers ratchet at slip {slip:.3g} rad/s')
            return
        h.set_mesh_angle()
        h.enter(Phase.SECOND_BUMP_START, f'dog chamfers reached ({h.mesh_situation})')

    def _dogs_ratchet(self, slip: float, v_m_s: float) -> bool:
        """
        Return True if a slipping gear's dogs pass under the sleeve teeth (a clash).

        The sleeve needs ``dog_pass_m / v`` to cross the dog chamfers; in that time the
        gear turns ``|slip| * R_d * dog_pass_m / v`` of arc relative to the hub.  Less
        than one dog pitch: the chamfer the sleeve tooth meets catches the gear and its
        contact turns it into the gap (indexing, simulated by the tooth contact with
        the relative rotation); one pitch or more: the next dog arrives first and the
        teeth ratchet over each other.
        """
        d = self.d
        arc = abs(slip) * self.p.chamfer.gear_radius_m * d.dog_pass_m
        return arc > max(v_m_s, 0.0) * 2.0 * d.half_pitch_arc_m

    def _h_contact(self) -> None:
        h = self.host
        h.enter(Phase.GEAR_TURNING, 'sleeve meets the dog chamfers')

    def _h_chamfers_passed(self) -> None:
        h = self.host
        h.on_flank = False
        h.enter(Phase.LAST_FREE_FLY, 'dog chamfers passed')

    def _h_flank(self) -> None:
        h = self.host
        h.on_flank = True
        h.note('dog contact on the flank')

    def _h_end_stop(self) -> None:
        h = self.host
        self._impact(h.contact_energy_j(h.y))
        self._stop_sleeve()
        h.y[X_SL] = self.p.sleeve.travel_m
        self._merge_gear_hub()
        h.enter(Phase.ENGAGED, 'sleeve at its end stop')
        h.finish_shift('engaged')

    def _clash(self, reason: str) -> None:
        h = self.host
        self._stop_sleeve()
        h.enter(Phase.CLASH, reason)
        h.finish_shift('clash')

    def _release_ring_deflection(self) -> None:
        h = self.host
        if h.ring_deflection_m:
            k = self.p.ring.axial_stiffness_n_per_m
            self._impact(0.5 * k * h.ring_deflection_m ** 2)
            h.ring_deflection_m = 0.0


Handler = Callable[[Transitions], None]
T = Transitions
_SLIP = (('slip_zero', G.SLIP_ZERO, T._h_slip_zero), ('unstick', G.UNSTICK, T._h_unstick))
_PULL = (('pull_back', G.PULL_BACK, T._h_pull_back),)
_STOP = (('neutral_reached', G.NEUTRAL_REACHED, T._h_neutral_reached),)

EVENTS: Dict[Phase, Tuple[Tuple[str, int, Handler], ...]] = {
    Phase.NEUTRAL: (('shift_start', G.SHIFT_START, T._h_shift_start),),
    Phase.FIRST_FREE_FLY: (('ring_contact', G.RING_CONTACT, T._h_ring_contact),
                           ('neutral_reached', G.NEUTRAL_REACHED, T._h_neutral_reached),
                           ('return_stop', G.RETURN_STOP, T._h_return_stop),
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
                            ('chamfer_separation', G.CHAMFER_SEPARATION, T._h_chamfer_open),
                            ('ring_reblock', G.RING_REBLOCK, T._h_ring_reblock),
                            ) + _PULL,
    Phase.SECOND_FREE_FLY: (('dog_plane', G.DOG_PLANE, T._h_dog_plane),) + _SLIP + _PULL
    + _STOP,
    Phase.SECOND_BUMP_START: (('contact', G.CONTACT, T._h_contact),
                              ('chamfers_passed', G.CHAMFERS_PASSED, T._h_chamfers_passed),
                              ) + _SLIP + _PULL + _STOP,
    Phase.GEAR_TURNING: (('chamfers_passed', G.CHAMFERS_PASSED, T._h_chamfers_passed),
                         ) + _SLIP + _PULL + _STOP,
    Phase.LAST_FREE_FLY: (('end_stop', G.END_STOP, T._h_end_stop), ('flank', G.FLANK, T._h_flank),
                          ) + _SLIP + _PULL + _STOP,
    Phase.ENGAGED: (('disengage', G.DISENGAGE, T._h_pull_back),),
    Phase.CLASH: (('disengage', G.DISENGAGE, T._h_pull_back),),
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
