"""
Guards of the transitions, compiled: ``guard(gid, y, P, M, W)`` of guard number ``gid``.

A guard fires when it becomes positive; ``INACTIVE`` keeps it off in the modes where
its event cannot happen.  It reads the state ``y``, the modes ``M`` and what the last
right-hand side evaluation at ``y`` left in ``W``.  Which guards each phase watches,
and what happens when one fires, is the table ``transitions.EVENTS``.
"""

from synchro_ros.model.contact import penetration
from synchro_ros.model.dynamics import HUB, mesh_arc
from synchro_ros.model.jit import kernel
from synchro_ros.model.layout import (F_CONE_TORQUE_NM, M_INDEX_SIGN, M_RELEASED,  # noqa: I
                                      M_RETURNING, M_RING_MODE, M_RING_SLIP_SIGN,
                                      M_SLIP_SIGN, M_STUCK, P_BACKLASH_ARC, P_COS_DOG,
                                      P_DOG_PASS, P_GAP, P_HALF_PITCH_ARC, P_HOLD,
                                      P_INDEX_PLAY, P_LAND_HALF, P_RAMP_TRAVEL, P_SIN_DOG,
                                      P_TAN_DOG, P_TRAVEL, P_X_GEAR_CHAMFER,
                                      P_X_RING_CHAMFER, W_CHAMFER, W_CONE_REQUIRED,
                                      W_CONE_STATIC, W_DRIVE, W_FS, W_INDEX_T)
from synchro_ros.model.state import PHI_SR, V_SL, W_G, W_O, W_SR, X_SD, X_SL

INACTIVE = -1.0

GUARD_NAMES = ('shift_start', 'pull_back', 'ring_contact', 'neutral_reached',
               'detent_release', 'ring_index', 'ring_grip', 'slip_zero', 'unstick',
               'ring_chamfer', 'locked', 'unblocked', 'sleeve_released', 'ring_aligned',
               'chamfer_separation', 'dog_plane', 'contact', 'chamfers_passed', 'end_stop')
(SHIFT_START, PULL_BACK, RING_CONTACT, NEUTRAL_REACHED, DETENT_RELEASE, RING_INDEX, RING_GRIP,
 SLIP_ZERO, UNSTICK, RING_CHAMFER, LOCKED, UNBLOCKED, SLEEVE_RELEASED, RING_ALIGNED,
 CHAMFER_SEPARATION, DOG_PLANE, CONTACT, CHAMFERS_PASSED, END_STOP) = range(len(GUARD_NAMES))


@kernel(inline=True)
def guard(gid, y, P, M, W):  # noqa: C901 - one branch per guard, as a table
    """Return the value of guard ``gid`` at ``y`` (fires when positive)."""
    returning = M[M_RETURNING] != 0.0
    stuck = M[M_STUCK] != 0.0
    hub = M[M_RING_MODE] == HUB
    if gid == SHIFT_START:
        return W[W_FS] - P[P_HOLD]
    if gid == PULL_BACK:
        return INACTIVE if returning else -W[W_DRIVE] - P[P_HOLD]
    if gid == RING_CONTACT:
        return INACTIVE if returning else y[X_SL] - P[P_GAP]
    if gid == NEUTRAL_REACHED:
        return -y[X_SL] if returning else INACTIVE
    if gid == DETENT_RELEASE:
        return INACTIVE if M[M_RELEASED] != 0.0 else y[X_SL] - y[X_SD] - P[P_RAMP_TRAVEL]
    if gid == RING_INDEX:
        return INACTIVE if hub else abs(y[PHI_SR]) - P[P_INDEX_PLAY]
    if gid == RING_GRIP:
        if M[M_RING_MODE] != 1.0:
            return INACTIVE
        return -M[M_RING_SLIP_SIGN] * (y[W_G] - y[W_SR])
    if gid == SLIP_ZERO:
        return -M[M_SLIP_SIGN] * (y[W_G] - y[W_O]) if hub and not stuck else INACTIVE
    if gid == UNSTICK:
        if not hub or not stuck:
            return INACTIVE
        return abs(W[W_CONE_REQUIRED]) - W[W_CONE_STATIC] - 1e-9
    if gid == RING_CHAMFER:
        if y[V_SL] <= 0.0 and W[W_FS] <= 0.0:
            return INACTIVE   # resting on (or leaving) the chamfers: no new impact
        return y[X_SL] - P[P_X_RING_CHAMFER]
    if gid == LOCKED:
        return 1.0 if stuck else INACTIVE
    if gid == UNBLOCKED:
        return INACTIVE if stuck else W[W_INDEX_T] - abs(W[F_CONE_TORQUE_NM]) - 1e-9
    if gid == SLEEVE_RELEASED:
        return -W[W_FS]
    if gid == RING_ALIGNED:
        return -M[M_INDEX_SIGN] * y[PHI_SR]
    if gid == CHAMFER_SEPARATION:
        return -W[W_CHAMFER]
    if gid == DOG_PLANE:
        return y[X_SL] - P[P_X_GEAR_CHAMFER]
    if gid == CONTACT:
        return penetration(P[P_HALF_PITCH_ARC], P[P_LAND_HALF], P[P_BACKLASH_ARC],
                           P[P_DOG_PASS], P[P_SIN_DOG], P[P_COS_DOG], P[P_TAN_DOG],
                           y[X_SL] - P[P_X_GEAR_CHAMFER], mesh_arc(y, P, M))[0]
    if gid == CHAMFERS_PASSED:
        return y[X_SL] - P[P_X_GEAR_CHAMFER] - P[P_DOG_PASS]
    return y[X_SL] - P[P_TRAVEL]   # END_STOP
