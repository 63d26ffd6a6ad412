"""
Guards of the transitions, compiled: ``guard(gid, y, P, M, F, A)`` of guard ``gid``.

A guard fires when it becomes positive; ``INACTIVE`` keeps it off in the modes where
its event cannot happen.  It reads the state ``y``, the modes ``M`` and what the last
right-hand side evaluation at ``y`` left in ``F`` and ``A``.  Which guards each phase
watches, and what happens when one fires, is the table ``transitions.EVENTS``.
"""

from synchro_ros.model.contact import flank_ahead, mesh_arc, penetration
from synchro_ros.model.jit import kernel
from synchro_ros.model.layout import Aux, Mode, Par, RingMode
from synchro_ros.model.state import Force, PHI_SR, V_SL, W_G, W_O, W_SR, X_SD, X_SL

INACTIVE = -1.0

GUARD_NAMES = ('shift_start', 'pull_back', 'ring_contact', 'neutral_reached',
               'detent_release', 'ring_index', 'ring_grip', 'slip_zero', 'unstick',
               'ring_chamfer', 'locked', 'unblocked', 'sleeve_released', 'ring_aligned',
               'chamfer_separation', 'dog_plane', 'contact', 'chamfers_passed', 'end_stop',
               'ring_reblock', 'return_stop', 'disengage', 'flank')
(SHIFT_START, PULL_BACK, RING_CONTACT, NEUTRAL_REACHED, DETENT_RELEASE, RING_INDEX, RING_GRIP,
 SLIP_ZERO, UNSTICK, RING_CHAMFER, LOCKED, UNBLOCKED, SLEEVE_RELEASED, RING_ALIGNED,
 CHAMFER_SEPARATION, DOG_PLANE, CONTACT, CHAMFERS_PASSED, END_STOP, RING_REBLOCK,
 RETURN_STOP, DISENGAGE, FLANK) = range(len(GUARD_NAMES))


@kernel(inline=True)
def _pulled(P, A):
    """
    Return how far the driver pulls the sleeve back beyond the holding force [N].

    The driver pulls and the linkage passes it on: knob and sleeve force both below
    -holding force.  A linkage rebound alone does not pull back, and neither does a
    knob pulling while the elastic linkage still pushes the sleeve forward (its mass
    carries on).
    """
    return min(-A[Aux.DRIVE], -A[Aux.FS]) - P[Par.HOLD]


@kernel(inline=True)
def guard(gid, y, P, M, F, A):  # noqa: C901 - one branch per guard, as a table
    """Return the value of guard ``gid`` at ``y`` (fires when positive)."""
    returning = M[Mode.RETURNING] != 0.0
    stuck = M[Mode.STUCK] != 0.0
    ring_mode = int(M[Mode.RING_MODE])
    hub = ring_mode == RingMode.HUB
    if gid == SHIFT_START:
        return A[Aux.FS] - P[Par.HOLD]
    if gid == PULL_BACK:
        return INACTIVE if returning else _pulled(P, A)
    if gid == RING_CONTACT:
        return INACTIVE if returning else y[X_SL] - P[Par.GAP]
    if gid == NEUTRAL_REACHED:
        return -y[X_SL]   # the neutral stop, in every phase that watches it
    if gid == DETENT_RELEASE:
        return INACTIVE if M[Mode.RELEASED] != 0.0 else y[X_SL] - y[X_SD] - P[Par.RAMP_TRAVEL]
    if gid == RING_INDEX:
        return INACTIVE if hub else abs(y[PHI_SR]) - P[Par.INDEX_PLAY]
    if gid == RING_GRIP:
        if ring_mode != RingMode.FREE:
            return INACTIVE
        return -M[Mode.RING_SLIP_SIGN] * (y[W_G] - y[W_SR])
    if gid == SLIP_ZERO:
        return -M[Mode.SLIP_SIGN] * (y[W_G] - y[W_O]) if hub and not stuck else INACTIVE
    if gid == UNSTICK:
        if not hub or not stuck:
            return INACTIVE
        return abs(A[Aux.CONE_REQUIRED]) - A[Aux.CONE_STATIC] - 1e-9
    if gid == RING_CHAMFER:
        if y[V_SL] <= 0.0 and A[Aux.FS_BLOCKED] <= 0.0:
            # Resting on (or leaving) the chamfers, and blocked it would not push them:
            # no new impact (on a compliant ring the pair's softer spring decides).
            return INACTIVE
        return y[X_SL] - P[Par.X_RING_CHAMFER]
    if gid == LOCKED:
        return A[Aux.CHAMFER] if stuck else INACTIVE   # net sleeve force at rest
    if gid == UNBLOCKED:
        return INACTIVE if stuck else A[Aux.INDEX_T] - abs(F[Force.CONE_TORQUE_NM]) - 1e-9
    if gid == SLEEVE_RELEASED:
        return -A[Aux.FS]
    if gid == RING_ALIGNED:
        return -M[Mode.INDEX_SIGN] * y[PHI_SR]
    if gid == CHAMFER_SEPARATION:
        return -A[Aux.CHAMFER]
    if gid == DOG_PLANE:
        return y[X_SL] - P[Par.X_GEAR_CHAMFER]
    if gid == CONTACT:
        return penetration(P[Par.HALF_PITCH_ARC], P[Par.LAND_HALF], P[Par.BACKLASH_ARC],
                           P[Par.DOG_PASS], P[Par.SIN_DOG], P[Par.COS_DOG], P[Par.TAN_DOG],
                           y[X_SL] - P[Par.X_GEAR_CHAMFER], mesh_arc(y, P, M))[0]
    if gid == CHAMFERS_PASSED:
        return y[X_SL] - P[Par.X_GEAR_CHAMFER] - P[Par.DOG_PASS]
    if gid == RING_REBLOCK:
        return M[Mode.INDEX_SIGN] * y[PHI_SR] - P[Par.INDEX_PLAY]
    if gid == DISENGAGE:
        return _pulled(P, A)
    if gid == FLANK:   # the contact passes from the chamfer to the flank
        if M[Mode.ON_FLANK] != 0.0:
            return INACTIVE
        return max(flank_ahead(P[Par.HALF_PITCH_ARC], P[Par.LAND_HALF], P[Par.BACKLASH_ARC],
                               P[Par.DOG_PASS], P[Par.COS_DOG], P[Par.TAN_DOG],
                               y[X_SL] - P[Par.X_GEAR_CHAMFER], mesh_arc(y, P, M)), INACTIVE)
    if gid == RETURN_STOP:
        return y[X_SL] - P[Par.TRAVEL] if returning else INACTIVE
    return y[X_SL] - P[Par.TRAVEL]   # END_STOP
