"""
The substep caps of the compiled stepper: per phase, and from the state.

``phase_step`` is the largest substep of a phase (smooth, dog contact, or sleeve held:
``Derived.steps_s``); ``dynamic_step`` caps it further where a stiff term depends on
the state (the slip slope of mu, a ring or gear closing its slip on the cone, the
detent in ``presync``).  ``stepper.advance`` takes the smaller of the two.
"""

import math

from synchro_ros.model.derived import MIN_STEP_S
from synchro_ros.model.dynamics import in_dog_contact, NOTCH_ROUND_M, notch_side, SMOOTH_SPEED_M_S
from synchro_ros.model.jit import kernel
from synchro_ros.model.layout import Mode, Par, RingMode
from synchro_ros.model.phases import Phase
from synchro_ros.model.state import Force, V_SL, W_G, W_O, W_SR, X_SD, X_SL


@kernel(inline=True)
def dynamic_step(y, P, M, F):
    """
    Return the step cap of the state-dependent stiff terms [s] (never below MIN_STEP_S).

    The slip slope of mu at the cone force; a free ring (far lighter than the gear) or
    the gear on the hub closing its slip on the cone: the step resolves that closing
    time, so the zero slip is located, not chattered across or stepped over and back.
    """
    cap = math.inf
    ring_free = int(M[Mode.RING_MODE]) == RingMode.FREE
    if P[Par.MU_SLOPE_MAX] != 0.0 and M[Mode.STUCK] == 0.0:
        j_inv = 1.0 / P[Par.J1] + 1.0 / (P[Par.JR] if ring_free else P[Par.JHUB])
        rate = P[Par.MU_SLOPE_MAX] * abs(F[Force.CONE_AXIAL_N]) * P[Par.CAP] * j_inv
        if rate > 0.0:
            cap = 2.0 / rate
    if int(M[Mode.RING_MODE]) == RingMode.HUB and M[Mode.STUCK] == 0.0:
        # Twice the cone's time to close the slip on a (light) hub: ends past the zero.
        torque = abs(F[Force.CONE_TORQUE_NM])
        if torque > 0.0:
            j_red = 1.0 / (1.0 / P[Par.J1] + 1.0 / P[Par.JHUB])
            cap = min(cap, 2.0 * j_red * abs(y[W_G] - y[W_O]) / torque)
    if int(M[Mode.PHASE]) == Phase.PRESYNC:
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
    return max(cap, MIN_STEP_S)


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
