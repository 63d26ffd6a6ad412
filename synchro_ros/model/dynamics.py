"""
Equations of motion, one compiled function per phase, with its constraints built in.

``rhs(y, dy, P, MU, M, W)`` writes the derivative of the whole state vector into
``dy`` (constrained coordinates follow the bodies they are locked to), the forces of
physics.md section 3 into ``W[:N_FORCES]`` and what the guards read into the other
slots of ``W`` (see ``layout``).  The energy ledger rows integrate input power and
every dissipation, so the balance is checked in every run.  ``P`` holds the
parameters, ``MU`` the cone friction table, ``M`` the modes.
"""

import math

from synchro_ros.model.contact import dog_force
from synchro_ros.model.jit import kernel
from synchro_ros.model.layout import (F_CONE_AXIAL_N, F_CONE_FRICTION_TANGENTIAL_N,  # noqa: I
                                      F_CONE_NORMAL_N, F_CONE_TORQUE_NM, F_DETENT_AXIAL_N,
                                      F_DETENT_FRICTION_N, F_DETENT_SPRING_N,
                                      F_DRIVELINE_TORQUE_NM, F_FRICTION_POWER_W,
                                      F_GEAR_TOOTH_AXIAL_N, F_GEAR_TOOTH_FRICTION_N,
                                      F_GEAR_TOOTH_NORMAL_N, F_HUB_BOOST_FORCE_N,
                                      F_HUB_LUG_NORMAL_N, F_KNOB_FORCE_N,
                                      F_RING_CHAMFER_FRICTION_N, F_RING_CHAMFER_NORMAL_N,
                                      F_SLEEVE_FORCE_N, F_STRUT_LUG_FRICTION_N,
                                      F_STRUT_RING_NORMAL_N, M_INDEX_SIGN, M_KNOB,
                                      M_MESH_OFFSET, M_PHASE, M_RELEASED, M_RETURNING,
                                      M_RING_MODE, M_RING_SLIP_SIGN, M_SLIP_SIGN, M_STUCK,
                                      M_VCMD, M_VELOCITY_MODE, N_FORCES, P_ATAN_GAMMA,
                                      P_ATAN_MU_DETENT, P_BACKLASH_ARC, P_BOOST_TAN, P_C1,
                                      P_C5, P_C_CONTACT, P_C_RING, P_C_SLEEVE, P_CAP, P_CD,
                                      P_COS_DOG, P_COT_RING, P_DOG_PASS, P_ELASTIC, P_FILM,
                                      P_GAIN, P_H_TRANSFER, P_HALF_PITCH_ARC, P_J1, P_JD,
                                      P_JHUB, P_JO, P_JR, P_K_CONTACT, P_KD, P_LAND_HALF,
                                      P_LK_C, P_LK_K, P_LK_M, P_M_CARRIED, P_M_SLEEVE, P_MU0,
                                      P_MU_DETENT, P_MU_GEAR, P_MU_RING, P_MU_SLOPE,
                                      P_MU_STATIC, P_NK, P_PITCH, P_R_GEAR, P_R_RING,
                                      P_R_SUM, P_RESIDUAL, P_RING_AXIAL_PER_NORMAL,
                                      P_SERVO_C, P_SERVO_K, P_SERVO_MAX, P_SIN_ALPHA,
                                      P_SIN_DOG, P_T1, P_T5, P_T_OIL, P_TAN_DOG, P_TAN_GAMMA,
                                      P_TAN_RING, P_X_GEAR_CHAMFER, P_Y0, P_Y_MAX, W_CHAMFER,
                                      W_CONE_REQUIRED, W_CONE_STATIC, W_DRAG_G, W_DRAG_O,
                                      W_DRIVE, W_DRIVE_T, W_FS, W_INDEX_T, W_POWER_AT_SLEEVE)
from synchro_ros.model.state import (E_CONE, E_DAMP, E_DRAG, E_FRIC, E_IN, IMP_KNOB, IMP_SL,
                                     PHI_SR, T_RING, TH_D, TH_G, TH_O, V_FK, V_SL, W_D, W_G,
                                     W_O, W_SR, X_FK, X_REF, X_SD, X_SL, X_SR, Y_SD)

SMOOTH_SPEED_M_S = 0.02      # regularisation of axial Coulomb friction signs
SMOOTH_OMEGA_RAD_S = 0.05    # regularisation of rotational Coulomb drag signs
# Phase numbers (``Phase`` is an IntEnum; the kernel compares plain integers).
NEUTRAL, FIRST_FREE_FLY, PRESYNC, SYNCHRONIZATION, RING_UNBLOCKING = 0, 1, 2, 3, 4
SECOND_FREE_FLY, SECOND_BUMP_START, GEAR_TURNING, LAST_FREE_FLY, ENGAGED, CLASH = range(5, 11)
HUB, FREE, GEAR = 0.0, 1.0, 2.0   # ring modes (``layout.RING_MODES``)


@kernel(inline=True)
def _sgn(x):
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@kernel
def rhs(y, dy, P, MU, M, W):
    """Evaluate the right-hand side of the current phase at ``y``."""
    dy[:] = 0.0
    W[:N_FORCES] = 0.0
    _common(y, dy, P, M, W)
    phase = int(M[M_PHASE])
    if phase == NEUTRAL:
        _free_gear(y, dy, P, MU, M, W)
        W[F_DETENT_SPRING_N] = P[P_NK] * P[P_Y0]
    elif phase == FIRST_FREE_FLY:
        _first_free_fly(y, dy, P, MU, M, W)
    elif phase == PRESYNC:
        _presync(y, dy, P, MU, M, W)
    elif phase == SYNCHRONIZATION:
        _synchronization(y, dy, P, MU, M, W)
    elif phase == RING_UNBLOCKING:
        _ring_unblocking(y, dy, P, M, W)
    elif phase == SECOND_FREE_FLY:
        f_ax = _free_sleeve(y, dy, P, W, 0.0)
        _cone_on_hub(y, dy, P, MU, M, W, f_ax, W[W_DRAG_G], W[W_DRAG_O] - W[W_DRIVE_T],
                     P[P_J1], P[P_JHUB])
    elif phase <= LAST_FREE_FLY:
        _dog(y, dy, P, MU, M, W)
    elif phase == ENGAGED:
        a = (W[W_DRAG_G] + W[W_DRAG_O] - W[W_DRIVE_T]) / (P[P_J1] + P[P_JHUB])
        dy[W_G] = dy[W_O] = dy[W_SR] = a
    else:
        _free_gear(y, dy, P, MU, M, W)


# -------------------------------------------------------------------- shared parts
@kernel(inline=True)
def _common(y, dy, P, M, W):
    wg, wo = y[W_G], y[W_O]
    W[W_DRAG_G] = -P[P_C1] * wg - P[P_T1] * math.tanh(wg / SMOOTH_OMEGA_RAD_S)
    W[W_DRAG_O] = -P[P_C5] * wo - P[P_T5] * math.tanh(wo / SMOOTH_OMEGA_RAD_S)
    t_dr = P[P_KD] * (y[TH_O] - y[TH_D]) + P[P_CD] * (wo - y[W_D])
    W[W_DRIVE_T] = t_dr
    W[F_DRIVELINE_TORQUE_NM] = t_dr
    dy[TH_G], dy[TH_O], dy[TH_D] = wg, wo, y[W_D]
    dy[W_D] = t_dr / P[P_JD]
    dy[E_DRAG] = -(W[W_DRAG_G] * wg + W[W_DRAG_O] * wo)
    dy[E_DAMP] = P[P_CD] * (wo - y[W_D]) ** 2
    # Actuation: force through the linkage, or the velocity servo.
    knob = M[M_KNOB]
    W[F_KNOB_FORCE_N] = knob
    dy[IMP_KNOB] = knob
    if M[M_VELOCITY_MODE] != 0.0:
        vcmd = M[M_VCMD]
        fs = P[P_SERVO_K] * (y[X_REF] - y[X_SL]) + P[P_SERVO_C] * (vcmd - y[V_SL])
        # Conditional integration (anti-windup): the reference waits while the
        # actuator is at its force limit in the commanded direction.
        saturated = abs(fs) >= P[P_SERVO_MAX] and fs * vcmd > 0.0
        dy[X_REF] = 0.0 if saturated else vcmd
        fs = max(-P[P_SERVO_MAX], min(P[P_SERVO_MAX], fs))
        W[W_POWER_AT_SLEEVE] = 1.0
        # Braking to the commanded speed is not a pull-back; a backward command is.
        W[W_DRIVE] = fs if vcmd < 0.0 else max(fs, 0.0)
    elif P[P_ELASTIC] != 0.0:
        fa = P[P_GAIN] * knob
        W[W_DRIVE] = fa
        fs = P[P_LK_K] * (y[X_FK] - y[X_SL]) + P[P_LK_C] * (y[V_FK] - y[V_SL])
        dy[X_FK] = y[V_FK]
        dy[V_FK] = (fa - fs) / P[P_LK_M]
        dy[E_IN] = fa * y[V_FK]
        dy[E_DAMP] += P[P_LK_C] * (y[V_FK] - y[V_SL]) ** 2
        W[W_POWER_AT_SLEEVE] = 0.0
    else:
        fs = P[P_GAIN] * knob
        W[W_DRIVE] = fs
        W[W_POWER_AT_SLEEVE] = 1.0
    W[W_FS] = fs
    W[F_SLEEVE_FORCE_N] = fs
    dy[IMP_SL] = fs
    # Ring heating is filled in by the phase (friction power), cooling here.
    dy[T_RING] = -P[P_H_TRANSFER] * (y[T_RING] - P[P_T_OIL]) / P[P_C_RING]


@kernel(inline=True)
def _sleeve_moves(y, dy, P, W, accel):
    """Integrate a free sleeve; charge input power and viscous drag."""
    v = y[V_SL]
    dy[X_SL], dy[V_SL] = v, accel
    if W[W_POWER_AT_SLEEVE] != 0.0:
        dy[E_IN] = W[W_FS] * v
    dy[E_DRAG] += P[P_C_SLEEVE] * v * v


@kernel(inline=True)
def mu(slip, P, MU):
    """Return the cone friction coefficient at ``slip`` (table, or mu0 + slope*|slip|)."""
    a = abs(slip)
    n = MU.shape[1]
    if n:
        if a <= MU[0, 0]:
            return MU[1, 0]
        for i in range(n - 1):
            s0, s1 = MU[0, i], MU[0, i + 1]
            if a <= s1:
                m0 = MU[1, i]
                return m0 + (MU[1, i + 1] - m0) * (a - s0) / (s1 - s0)
        return MU[1, n - 1]
    return P[P_MU0] + P[P_MU_SLOPE] * a


@kernel(inline=True)
def _boost(mu_, P):
    """Return the factor by which the hub boost surfaces raise the cone force."""
    if P[P_BOOST_TAN]:
        return 1.0 / (1.0 - mu_ * P[P_CAP] * P[P_BOOST_TAN] / P[P_R_RING])
    return 1.0


@kernel(inline=True)
def _cone_on_hub(y, dy, P, MU, M, W, f_axial, t_gear, t_hub, j_gear, j_hub):
    """Gear against a ring locked to the hub: slipping or stuck cone (Karnopp)."""
    wg, wo = y[W_G], y[W_O]
    slip = wg - wo
    t_film = P[P_FILM] * slip
    t_gear -= t_film
    t_hub += t_film
    dy[E_DRAG] += t_film * slip
    mu_ = mu(slip, P, MU)
    f_cone = max(f_axial, 0.0) * _boost(mu_, P)
    if M[M_STUCK] != 0.0:
        a = (t_gear + t_hub) / (j_gear + j_hub)
        t_cone = j_gear * a - t_gear   # torque the cone carries into the gear
        dy[W_G] = dy[W_O] = a
        power = 0.0
    else:
        t_cone = -M[M_SLIP_SIGN] * mu_ * f_cone * P[P_CAP]
        dy[W_G] = (t_gear + t_cone) / j_gear
        dy[W_O] = (t_hub - t_cone) / j_hub
        power = -t_cone * slip
    W[W_CONE_REQUIRED] = t_cone
    W[W_CONE_STATIC] = P[P_MU_STATIC] * f_cone * P[P_CAP]
    _cone_report(dy, P, W, f_cone, t_cone, power)
    # Before unblocking the ring lugs carry the cone torque to the hub; after it,
    # the sleeve tooth flanks between the ring teeth do (their friction, mu_i times
    # a few newtons, is neglected).
    carrier = F_RING_CHAMFER_NORMAL_N if M[M_PHASE] >= SECOND_FREE_FLY else F_HUB_LUG_NORMAL_N
    W[carrier] = abs(t_cone) / P[P_R_RING]
    W[F_HUB_BOOST_FORCE_N] = f_cone - max(f_axial, 0.0)
    dy[W_SR] = dy[W_O]


@kernel(inline=True)
def _cone_report(dy, P, W, f_cone, t_cone, power):
    W[F_CONE_AXIAL_N] = f_cone
    W[F_CONE_NORMAL_N] = f_cone / P[P_SIN_ALPHA]
    W[F_CONE_TORQUE_NM] = t_cone
    W[F_CONE_FRICTION_TANGENTIAL_N] = abs(t_cone) / P[P_R_SUM]
    W[F_FRICTION_POWER_W] = power
    dy[E_CONE] = power
    dy[T_RING] += power / P[P_C_RING]


@kernel(inline=True)
def _free_gear(y, dy, P, MU, M, W):
    """Gear and hub apart, ring on the hub, cone unloaded (film only)."""
    _cone_on_hub(y, dy, P, MU, M, W, 0.0, W[W_DRAG_G], W[W_DRAG_O] - W[W_DRIVE_T], P[P_J1],
                 P[P_JHUB])


# -------------------------------------------------------------------- phases
@kernel(inline=True)
def _first_free_fly(y, dy, P, MU, M, W):
    returning = M[M_RETURNING] != 0.0
    m = P[P_M_SLEEVE] + (0.0 if returning else P[P_M_CARRIED])
    accel = (W[W_FS] - P[P_C_SLEEVE] * y[V_SL]) / m
    _sleeve_moves(y, dy, P, W, accel)
    if not returning:
        dy[X_SR] = dy[X_SD] = y[V_SL]
    _free_gear(y, dy, P, MU, M, W)
    W[F_DETENT_SPRING_N] = P[P_NK] * P[P_Y0]


@kernel(inline=True)
def _detent(y, dy, P, M, W):
    """Return the detent's axial force on the sleeve (pushing the ring) [N]."""
    v = y[V_SL]
    if M[M_RELEASED] != 0.0:
        radial = P[P_NK] * (P[P_Y0] + P[P_Y_MAX])
        force = P[P_MU_DETENT] * radial * math.tanh(v / SMOOTH_SPEED_M_S)
        dy[E_FRIC] += force * v
        W[F_DETENT_FRICTION_N] = abs(force)
    else:
        radial = P[P_NK] * (P[P_Y0] + y[Y_SD])
        gamma_eff = P[P_ATAN_GAMMA] + P[P_ATAN_MU_DETENT] * math.tanh(v / SMOOTH_SPEED_M_S)
        force = radial * math.tan(gamma_eff)
        dy[Y_SD] = v * P[P_TAN_GAMMA]
        dy[E_FRIC] += (force - radial * P[P_TAN_GAMMA]) * v
        W[F_DETENT_FRICTION_N] = abs(force - radial * P[P_TAN_GAMMA])
    W[F_DETENT_AXIAL_N] = force
    W[F_DETENT_SPRING_N] = radial
    W[F_STRUT_RING_NORMAL_N] = max(force, 0.0)
    return force


@kernel(inline=True)
def _presync(y, dy, P, MU, M, W):
    f_det = _detent(y, dy, P, M, W)
    accel = (W[W_FS] - f_det - P[P_C_SLEEVE] * y[V_SL]) / P[P_M_SLEEVE]
    _sleeve_moves(y, dy, P, W, accel)
    f_ax = max(f_det, 0.0)
    ring_mode = M[M_RING_MODE]
    if ring_mode == HUB:
        _cone_on_hub(y, dy, P, MU, M, W, f_ax, W[W_DRAG_G], W[W_DRAG_O] - W[W_DRIVE_T],
                     P[P_J1], P[P_JHUB])
        return
    # Ring turning towards its index position: strut friction on its lugs.
    wg, wr, wo = y[W_G], y[W_SR], y[W_O]
    # The lugs slide on the struts in the direction the cone drags the ring.
    t_lug = P[P_MU_DETENT] * f_ax * P[P_R_RING] * M[M_RING_SLIP_SIGN]
    W[F_STRUT_LUG_FRICTION_N] = abs(t_lug) / P[P_R_RING]
    dy[E_FRIC] += t_lug * (wr - wo)
    dy[PHI_SR] = wr - wo
    dy[W_O] = (W[W_DRAG_O] - W[W_DRIVE_T] + t_lug) / P[P_JO]
    if ring_mode == GEAR:
        j_g = P[P_J1] + P[P_JR]
        dy[W_G] = dy[W_SR] = (W[W_DRAG_G] - t_lug) / j_g
        _cone_report(dy, P, W, f_ax, 0.0, 0.0)
        return
    slip = wg - wr
    t_film = P[P_FILM] * slip
    t_cone = -_sgn(slip) * mu(slip, P, MU) * f_ax * P[P_CAP]
    dy[W_G] = (W[W_DRAG_G] + t_cone - t_film) / P[P_J1]
    dy[W_SR] = (-t_cone + t_film - t_lug) / P[P_JR]
    dy[E_DRAG] += t_film * slip
    _cone_report(dy, P, W, f_ax, t_cone, -t_cone * slip)


@kernel(inline=True)
def _synchronization(y, dy, P, MU, M, W):
    fs = W[W_FS]
    _cone_on_hub(y, dy, P, MU, M, W, fs, W[W_DRAG_G], W[W_DRAG_O] - W[W_DRIVE_T], P[P_J1],
                 P[P_JHUB])
    f_ch = max(fs - P[P_RESIDUAL], 0.0)
    W[W_INDEX_T] = f_ch * P[P_R_RING] * P[P_COT_RING]
    normal = f_ch / P[P_RING_AXIAL_PER_NORMAL]
    W[F_RING_CHAMFER_NORMAL_N] = normal
    W[F_RING_CHAMFER_FRICTION_N] = P[P_MU_RING] * normal
    W[F_STRUT_RING_NORMAL_N] = min(fs, P[P_RESIDUAL])
    W[F_HUB_LUG_NORMAL_N] = max(abs(W[F_CONE_TORQUE_NM]) - W[W_INDEX_T], 0.0) / P[P_R_RING]


@kernel(inline=True)
def _ring_unblocking(y, dy, P, M, W):
    """Sleeve turns the ring (stuck on the gear) back: one degree of freedom."""
    v, sig = y[V_SL], M[M_INDEX_SIGN]
    a_arm = P[P_R_RING] * P[P_COT_RING]
    b_kin = P[P_TAN_RING] / P[P_R_RING]
    j_g = P[P_J1] + P[P_JR]
    j_o = P[P_JO]
    m_s = P[P_M_SLEEVE]
    t_g, t_o = W[W_DRAG_G], W[W_DRAG_O] - W[W_DRIVE_T]
    f_res = P[P_RESIDUAL] * math.tanh(v / SMOOTH_SPEED_M_S)
    f_net = W[W_FS] - P[P_C_SLEEVE] * v - f_res
    f_ch = (sig * (t_g / j_g - t_o / j_o) + b_kin * f_net / m_s) / (
        a_arm * (1.0 / j_g + 1.0 / j_o) + b_kin / m_s)
    W[W_CHAMFER] = f_ch
    _sleeve_moves(y, dy, P, W, (f_net - f_ch) / m_s)
    dy[W_G] = dy[W_SR] = (t_g - sig * f_ch * a_arm) / j_g
    dy[W_O] = (t_o + sig * f_ch * a_arm) / j_o
    dy[PHI_SR] = y[W_G] - y[W_O]
    # Whatever the chamfer does not pass on to the bodies is friction.
    dy[E_FRIC] += f_ch * v + sig * f_ch * a_arm * (y[W_G] - y[W_O]) + f_res * v
    normal = f_ch / P[P_RING_AXIAL_PER_NORMAL]
    W[F_RING_CHAMFER_NORMAL_N] = normal
    W[F_RING_CHAMFER_FRICTION_N] = P[P_MU_RING] * normal
    W[F_CONE_AXIAL_N] = f_ch
    W[F_CONE_NORMAL_N] = f_ch / P[P_SIN_ALPHA]
    W[F_CONE_TORQUE_NM] = -sig * f_ch * a_arm
    W[F_DETENT_FRICTION_N] = abs(f_res)


@kernel(inline=True)
def _free_sleeve(y, dy, P, W, f_contact):
    """Integrate the sleeve off its constraints; return the strut push on the ring."""
    v = y[V_SL]
    f_res = P[P_RESIDUAL] * math.tanh(v / SMOOTH_SPEED_M_S)
    accel = (W[W_FS] - P[P_C_SLEEVE] * v - f_res + f_contact) / P[P_M_SLEEVE]
    _sleeve_moves(y, dy, P, W, accel)
    dy[E_FRIC] += f_res * v
    W[F_DETENT_FRICTION_N] = abs(f_res)
    W[F_STRUT_RING_NORMAL_N] = max(f_res, 0.0)
    return max(f_res, 0.0)


@kernel(inline=True)
def mesh_arc(y, P, M):
    """Return the arc offset of a sleeve tooth from the centre of its gap [m]."""
    pitch = P[P_PITCH]
    angle = (y[TH_O] - y[TH_G] + M[M_MESH_OFFSET] + 0.5 * pitch) % pitch - 0.5 * pitch
    return P[P_R_GEAR] * angle


@kernel(inline=True)
def _dog(y, dy, P, MU, M, W):
    """Phases 6 to 8: penalty contact of the sleeve teeth with the dog teeth."""
    z = y[X_SL] - P[P_X_GEAR_CHAMFER]
    s = mesh_arc(y, P, M)
    r = P[P_R_GEAR]
    sdot = r * (y[W_O] - y[W_G])
    f_ax, f_s, normal, fric, loss, _ = dog_force(
        P[P_HALF_PITCH_ARC], P[P_LAND_HALF], P[P_BACKLASH_ARC], P[P_DOG_PASS], P[P_SIN_DOG],
        P[P_COS_DOG], P[P_TAN_DOG], P[P_K_CONTACT], P[P_C_CONTACT], P[P_MU_GEAR], z, s,
        y[V_SL], sdot)
    f_cone = _free_sleeve(y, dy, P, W, f_ax)
    _cone_on_hub(y, dy, P, MU, M, W, f_cone, W[W_DRAG_G] - r * f_s,
                 W[W_DRAG_O] - W[W_DRIVE_T] + r * f_s, P[P_J1], P[P_JHUB])
    dy[E_FRIC] += loss
    W[F_GEAR_TOOTH_NORMAL_N] = normal
    W[F_GEAR_TOOTH_FRICTION_N] = fric
    W[F_GEAR_TOOTH_AXIAL_N] = -f_ax
