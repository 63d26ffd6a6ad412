"""
The substep caps of the compiled stepper: per phase, and from the state.

``phase_step`` is the largest substep of a phase (smooth, dog contact, or sleeve held:
``Derived.steps_s``); ``dynamic_step`` caps it further where a stiff term depends on
the state (the elastic linkage or the servo swinging after the ring releases the
sleeve, the slip slope of mu, a ring or gear closing its slip on the cone, the detent
in ``presync``).
``stepper.advance`` takes the smaller of the two.
"""

import math

from synchro_ros.model.contact import FRICTION_SPEED_M_S
from synchro_ros.model.derived import MIN_STEP_S, RESOLVED_RATE_STEP
from synchro_ros.model.dynamics import (elastic_linkage, in_dog_contact, NOTCH_ROUND_M,
                                        notch_side, SMOOTH_SPEED_M_S)
from synchro_ros.model.jit import kernel
from synchro_ros.model.layout import Aux, Mode, Par, RingMode
from synchro_ros.model.phases import Phase
from synchro_ros.model.state import Force, V_FK, V_SL, W_G, W_O, W_SR, X_REF, X_SD, X_SL

# The actuation's swing is resolved while its energy exceeds this share of the energy
# its spring stores at the force it carries (docs/model.md "Numerics and the energy ledger").
SWING_ENERGY_SHARE = 1e-2


@kernel(inline=True)
def released(phase):
    """Return True from the ring's release of the sleeve to the engagement (phases 4 to 8)."""
    return Phase.RING_UNBLOCKING <= phase <= Phase.LAST_FREE_FLY


@kernel(inline=True)
def swing_step(y, dy, P, F, A):
    """
    Return the substep cap of the actuation while it swings [s] (inf while it does not).

    The swing of the actuation's spring k and damper c against the sleeve, a mode of
    the mass m_r, about its quasi-static motion (sleeve and driving end accelerating
    alike): the elastic linkage's fork, m_r the reduced mass of fork and sleeve, or the
    velocity servo's reference point, which moves at the commanded speed without
    accelerating, m_r the sleeve's mass (no mode while the servo is at its force limit,
    a constant force).  Its energy is m_r*dv^2/2 + (f - f_qs)^2/(2k), dv the driving
    end's speed against the sleeve, where the spring's deviation from its quasi-static
    force, f - f_qs, is m_r*(a_sleeve - a_end) less the damper's c*dv (``dy`` holds
    the accelerations at ``y``).  While that energy exceeds ``SWING_ENERGY_SHARE`` of
    F^2/(2k), the energy the spring stores at the force it carries (F: the drive's push
    or the sleeve force, the larger), the substep resolves the mode
    (``Par.SWING_STEP``: ``Derived.swing_step_s``).  With the sleeve's own mass: in
    ``ring_unblocking`` the chamfers add the gear's inertia, so there the mode is
    slower than that step assumes and its energy is underestimated.
    """
    m_s = P[Par.M_SLEEVE]
    if P[Par.VELOCITY_MODE] != 0.0:
        if abs(F[Force.SLEEVE_FORCE_N]) >= P[Par.SERVO_MAX]:
            return math.inf
        m_r, k, c = m_s, P[Par.SERVO_K], P[Par.SERVO_C]
        dv, a_rel = dy[X_REF] - y[V_SL], dy[V_SL]
    else:
        m_f = P[Par.LK_M]
        m_r, k, c = m_f * m_s / (m_f + m_s), P[Par.LK_K], P[Par.LK_C]
        dv, a_rel = y[V_FK] - y[V_SL], dy[V_SL] - dy[V_FK]
    spring = m_r * a_rel - c * dv
    ref = max(abs(A[Aux.DRIVE]), abs(F[Force.SLEEVE_FORCE_N]))
    if spring * spring + k * m_r * dv * dv > SWING_ENERGY_SHARE * ref * ref:
        return P[Par.SWING_STEP]
    return math.inf


@kernel(inline=True)
def dynamic_step(y, dy, P, M, F, A):
    """
    Return the step cap of the state-dependent stiff terms [s] (never below MIN_STEP_S).

    The linkage or servo swinging after the ring releases the sleeve (``swing_step``);
    the slip slope of mu at the cone force; a free ring (far lighter than the gear) or
    the gear on the hub closing its slip on the cone: the step resolves that closing
    time, so the zero slip is located, not chattered across or stepped over and back;
    the dog tooth friction's regularisation near sticking.
    """
    cap = math.inf
    if (elastic_linkage(P) or P[Par.VELOCITY_MODE] != 0.0) and released(int(M[Mode.PHASE])):
        cap = swing_step(y, dy, P, F, A)
    ring_free = int(M[Mode.RING_MODE]) == RingMode.FREE
    if P[Par.MU_SLOPE_MAX] != 0.0 and M[Mode.STUCK] == 0.0:
        j_inv = 1.0 / P[Par.J1] + 1.0 / (P[Par.JR] if ring_free else P[Par.JHUB])
        rate = P[Par.MU_SLOPE_MAX] * abs(F[Force.CONE_AXIAL_N]) * P[Par.CAP] * j_inv
        if rate > 0.0:
            cap = min(cap, 2.0 / rate)
    if int(M[Mode.RING_MODE]) == RingMode.HUB and M[Mode.STUCK] == 0.0:
        # Twice the cone's time to close the slip on a (light) hub: ends past the zero.
        torque = abs(F[Force.CONE_TORQUE_NM])
        if torque > 0.0:
            j_red = 1.0 / (1.0 / P[Par.J1] + 1.0 / P[Par.JHUB])
            cap = min(cap, 2.0 * j_red * abs(y[W_G] - y[W_O]) / torque)
    if in_dog_contact(int(M[Mode.PHASE])):
        cap = min(cap, _tooth_friction_step(P, F))
    if int(M[Mode.PHASE]) == Phase.PRESYNC:
        cap = min(cap, _presync_step(y, P, M, F, ring_free))
    return max(cap, MIN_STEP_S)


@kernel(inline=True)
def _tooth_friction_step(P, F):
    """
    Return the cap of the dog tooth friction's regularisation in contact [s].

    tanh(slide/0.05 m/s) is a stiff damper on the sleeve near sticking (mu*N/0.05
    m/s): resolved, as the held step resolves the fork (a truck's flank friction was
    2.7 % off its peak at the 1e-4 s contact step).
    """
    normal = F[Force.GEAR_TOOTH_NORMAL_N]
    if normal > 0.0:
        th = F[Force.GEAR_TOOTH_FRICTION_N] / (P[Par.MU_GEAR] * normal)
        damp = P[Par.MU_GEAR] * normal * (1.0 - th * th) / FRICTION_SPEED_M_S
        if damp > 0.0:
            return RESOLVED_RATE_STEP * P[Par.M_SLEEVE] / damp
    return math.inf


@kernel(inline=True)
def _presync_step(y, P, M, F, ring_free):
    """Return the caps of ``presync`` [s]: a free ring's grip, the detent's friction and seat."""
    cap = math.inf
    if ring_free:
        torque = P[Par.MU0] * abs(F[Force.CONE_AXIAL_N]) * P[Par.CAP]
        if torque > 0.0:
            cap = min(cap, 0.5 * P[Par.JR] * abs(y[W_G] - y[W_SR]) / torque)
    # The detent friction's regularisation (tanh(v/0.02 m/s)) is a stiff damper on
    # a sleeve that the detent holds near rest: resolve it there.
    th = math.tanh(y[V_SL] / SMOOTH_SPEED_M_S)
    t_fwd = math.tan(P[Par.ATAN_GAMMA] + P[Par.ATAN_MU_DETENT])
    slope = max(P[Par.ATAN_MU_DETENT] * (1.0 + t_fwd * t_fwd), P[Par.MU_DETENT])
    damp = F[Force.DETENT_SPRING_N] * slope * (1.0 - th * th) / SMOOTH_SPEED_M_S
    if damp > 0.0:
        cap = min(cap, 2.0 * P[Par.M_SLEEVE] / damp)
    if M[Mode.RELEASED] == 0.0:
        # The rounded bottom of the detent notch is stiff within a few roundings of
        # the seat; a sleeve moving or driven towards the seat does not step over it.
        side = notch_side(y)
        k = F[Force.DETENT_SPRING_N] * P[Par.TAN_GAMMA] * (1.0 - side * side) / NOTCH_ROUND_M
        if k > 0.0:
            cap = min(cap, 2.0 * math.sqrt(P[Par.M_SLEEVE] / k))
        gap, v = y[X_SL] - y[X_SD], y[V_SL]
        a = (F[Force.SLEEVE_FORCE_N] - F[Force.DETENT_AXIAL_N]) / P[Par.M_SLEEVE]
        reach = abs(gap) + NOTCH_ROUND_M
        if gap * v < 0.0:
            cap = min(cap, reach / abs(v))
        if gap * a < 0.0:
            cap = min(cap, math.sqrt(2.0 * reach / abs(a)))
    return cap


@kernel(inline=True)
def phase_step(phase, h_smooth, h_contact, h_held):
    """
    Return the largest substep of ``phase`` (``Derived.steps_s``) [s].

    The dog contact phases take the contact step; the phases that hold the sleeve
    (neutral, synchronization, engaged, clash: it has no equation of motion there)
    the held step, whose elastic linkage moves the fork alone.
    """
    if in_dog_contact(phase):
        return h_contact
    if phase == Phase.NEUTRAL or phase == Phase.SYNCHRONIZATION or phase >= Phase.ENGAGED:
        return h_held
    return h_smooth
