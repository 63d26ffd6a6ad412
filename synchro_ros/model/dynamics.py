"""
Equations of motion, one compiled function per phase, with its constraints built in.

``rhs(y, dy, P, MU, M, C, F, A)`` writes the derivative of the whole state into ``dy``
(constrained coordinates follow the bodies they are locked to), the forces of
docs/physics.md section 3 into ``F`` and what the guards read into ``A``; the energy
ledger rows integrate input power and every dissipation.  ``P``: parameters, ``MU``:
cone friction table, ``M``: modes, ``C``: command (slots: ``layout``).
``elastic_linkage``, ``moving_sleeve_mass`` and ``in_dog_contact`` are the rules the
stored energy (``energy.stored_j``) shares with the equations of motion.
"""

import math

from synchro_ros.model.contact import dog_force, mesh_arc
from synchro_ros.model.derived import SMOOTH_OMEGA_RAD_S
from synchro_ros.model.jit import kernel
from synchro_ros.model.layout import Aux, Cmd, Mode, N_FORCES, Par, RingMode
from synchro_ros.model.phases import Phase
from synchro_ros.model.signs import signum
from synchro_ros.model.state import (E_CONE, E_DAMP, E_DRAG, E_FRIC, E_IN, Force, IMP_KNOB,
                                     IMP_SL, PHI_SR, T_RING, TH_D, TH_G, TH_O, V_FK, V_SL, W_D,
                                     W_G, W_O, W_SR, X_FK, X_REF, X_SD, X_SL, X_SR, Y_SD)

SMOOTH_SPEED_M_S = 0.02      # regularisation of axial Coulomb friction signs
NOTCH_ROUND_M = 2e-5         # rounding of the detent notch's bottom (seat)


@kernel(inline=True)
def elastic_linkage(P):
    """Return True if the knob force reaches the sleeve through the elastic linkage."""
    return P[Par.ELASTIC_LINKAGE] != 0.0


@kernel(inline=True)
def moving_sleeve_mass(P, M):
    """Return the mass moving with the sleeve [kg]: struts and ring too in a first free fly."""
    carried = int(M[Mode.PHASE]) == Phase.FIRST_FREE_FLY and M[Mode.RETURNING] == 0.0
    return P[Par.M_SLEEVE] + (P[Par.M_CARRIED] if carried else 0.0)


@kernel(inline=True)
def in_dog_contact(phase):
    """Return True in the phases where the sleeve teeth can touch the dog teeth (6 to 8)."""
    return Phase.SECOND_BUMP_START <= phase <= Phase.LAST_FREE_FLY


@kernel
def rhs(y, dy, P, MU, M, C, F, A):
    """Evaluate the right-hand side of the current phase at ``y``."""
    dy[:] = 0.0
    F[:N_FORCES] = 0.0   # a constant length: compiled to a fixed fill
    _common(y, dy, P, M, C, F, A)
    phase = int(M[Mode.PHASE])
    if phase == Phase.NEUTRAL:
        _free_gear(y, dy, P, MU, M, F, A)
        F[Force.DETENT_SPRING_N] = P[Par.NK] * P[Par.Y0]
    elif phase == Phase.FIRST_FREE_FLY:
        _first_free_fly(y, dy, P, MU, M, F, A)
    elif phase == Phase.PRESYNC:
        _presync(y, dy, P, MU, M, F, A)
    elif phase == Phase.SYNCHRONIZATION:
        _synchronization(y, dy, P, MU, M, F, A)
    elif phase == Phase.RING_UNBLOCKING:
        _ring_unblocking(y, dy, P, M, F, A)
    elif phase == Phase.SECOND_FREE_FLY:
        f_ax = _free_sleeve(y, dy, P, F, A, 0.0)
        _cone_loaded(y, dy, P, MU, M, F, A, f_ax)
    elif in_dog_contact(phase):
        _dog(y, dy, P, MU, M, F, A)
    elif phase == Phase.ENGAGED:
        a = (A[Aux.DRAG_G] + A[Aux.DRAG_O] - A[Aux.DRIVE_T]) / (P[Par.J1] + P[Par.JHUB])
        dy[W_G] = dy[W_O] = dy[W_SR] = a
    else:
        _free_gear(y, dy, P, MU, M, F, A)
    dy[E_IN] += C[Cmd.INPUT_TORQUE_NM] * y[W_G] + C[Cmd.OUTPUT_TORQUE_NM] * y[W_O]


# -------------------------------------------------------------------- shared parts
@kernel(inline=True)
def _common(y, dy, P, M, C, F, A):
    wg, wo = y[W_G], y[W_O]
    drag_g = -P[Par.C1] * wg - P[Par.T1] * math.tanh(wg / SMOOTH_OMEGA_RAD_S)
    drag_o = -P[Par.C5] * wo - P[Par.T5] * math.tanh(wo / SMOOTH_OMEGA_RAD_S)
    # External torques (0 for a lone synchronizer) act with the drag; their work is input.
    A[Aux.DRAG_G] = drag_g + C[Cmd.INPUT_TORQUE_NM]
    A[Aux.DRAG_O] = drag_o + C[Cmd.OUTPUT_TORQUE_NM]
    t_dr = P[Par.KD] * (y[TH_O] - y[TH_D]) + P[Par.CD] * (wo - y[W_D])
    A[Aux.DRIVE_T] = t_dr
    F[Force.DRIVELINE_TORQUE_NM] = t_dr
    dy[TH_G], dy[TH_O], dy[TH_D] = wg, wo, y[W_D]
    dy[W_D] = t_dr / P[Par.JD]
    dy[E_DRAG] = -(drag_g * wg + drag_o * wo)
    dy[E_DAMP] = P[Par.CD] * (wo - y[W_D]) ** 2
    # Actuation: force through the linkage, or the velocity servo.
    knob = C[Cmd.KNOB_N]
    F[Force.KNOB_FORCE_N] = knob
    dy[IMP_KNOB] = knob
    if P[Par.VELOCITY_MODE] != 0.0:
        vcmd = C[Cmd.VELOCITY_M_S]
        fs = P[Par.SERVO_K] * (y[X_REF] - y[X_SL]) + P[Par.SERVO_C] * (vcmd - y[V_SL])
        # Conditional integration (anti-windup): the reference waits while the
        # actuator is at its force limit in the commanded direction.
        saturated = abs(fs) >= P[Par.SERVO_MAX] and fs * vcmd > 0.0
        dy[X_REF] = 0.0 if saturated else vcmd
        fs = max(-P[Par.SERVO_MAX], min(P[Par.SERVO_MAX], fs))
        # Braking to the commanded speed is not a pull-back; a backward command is.
        A[Aux.DRIVE] = fs if vcmd < 0.0 else max(fs, 0.0)
        A[Aux.FS_BLOCKED] = fs
    elif elastic_linkage(P):
        fa = P[Par.GAIN] * knob
        A[Aux.DRIVE] = fa
        k_l, x_sl = P[Par.LK_K], y[X_SL]
        if P[Par.K_RING] > 0.0 and int(M[Mode.PHASE]) == Phase.SYNCHRONIZATION:
            # Blocked on a compliant ring: linkage and ring springs in series.
            k_l, x_sl = k_l * P[Par.K_RING] / (k_l + P[Par.K_RING]), M[Mode.BLOCK_POS]
        fs = k_l * (y[X_FK] - x_sl) + P[Par.LK_C] * (y[V_FK] - y[V_SL])
        if P[Par.K_RING] > 0.0 and int(M[Mode.PHASE]) == Phase.PRESYNC:
            # What the series pair would push the stopped sleeve onto the chamfers with
            # (``ring_chamfer``): the force ``synchronization`` would start from.
            k_b = k_l * P[Par.K_RING] / (k_l + P[Par.K_RING])
            A[Aux.FS_BLOCKED] = k_b * (y[X_FK] - P[Par.X_RING_CHAMFER]) + P[Par.LK_C] * y[V_FK]
        else:
            A[Aux.FS_BLOCKED] = fs
        dy[X_FK] = y[V_FK]
        dy[V_FK] = (fa - fs) / P[Par.LK_M]
        dy[E_IN] = fa * y[V_FK]
        dy[E_DAMP] += P[Par.LK_C] * (y[V_FK] - y[V_SL]) ** 2
    else:
        fs = P[Par.GAIN] * knob
        A[Aux.DRIVE] = fs
        A[Aux.FS_BLOCKED] = fs
    A[Aux.FS] = fs
    F[Force.SLEEVE_FORCE_N] = fs
    dy[IMP_SL] = fs
    # Ring heating is filled in by the phase (friction power), cooling here.
    dy[T_RING] = -P[Par.H_TRANSFER] * (y[T_RING] - P[Par.T_OIL]) / P[Par.C_RING]


@kernel(inline=True)
def _sleeve_moves(y, dy, P, F, A, accel):
    """Integrate a free sleeve; charge input power and viscous drag."""
    v = y[V_SL]
    dy[X_SL], dy[V_SL] = v, accel
    if not elastic_linkage(P):   # else the input power enters at the fork
        dy[E_IN] = A[Aux.FS] * v
    dy[E_DRAG] += P[Par.C_SLEEVE] * v * v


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
    return P[Par.MU0] + P[Par.MU_SLOPE] * a


@kernel(inline=True)
def _boost(mu_, P):
    """Return the factor by which the hub boost surfaces raise the cone force."""
    if P[Par.BOOST_TAN]:
        return 1.0 / (1.0 - mu_ * P[Par.CAP] * P[Par.BOOST_TAN] / P[Par.R_RING])
    return 1.0


@kernel(inline=True)
def _cone_on_hub(y, dy, P, MU, M, F, A, f_axial, t_gear, t_hub, j_gear, j_hub):
    """Gear against a ring locked to the hub: slipping or stuck cone (Karnopp)."""
    wg, wo = y[W_G], y[W_O]
    slip = wg - wo
    t_film = P[Par.FILM] * slip
    t_gear -= t_film
    t_hub += t_film
    dy[E_DRAG] += t_film * slip
    mu_ = mu(slip, P, MU)
    f_cone = max(f_axial, 0.0) * _boost(mu_, P)
    if M[Mode.STUCK] != 0.0:
        a = (t_gear + t_hub) / (j_gear + j_hub)
        t_cone = j_gear * a - t_gear   # torque the cone carries into the gear
        dy[W_G] = dy[W_O] = a
        power = 0.0
    else:
        t_cone = -M[Mode.SLIP_SIGN] * mu_ * f_cone * P[Par.CAP]
        dy[W_G] = (t_gear + t_cone) / j_gear
        dy[W_O] = (t_hub - t_cone) / j_hub
        power = -t_cone * slip
    A[Aux.CONE_REQUIRED] = t_cone
    A[Aux.CONE_STATIC] = P[Par.MU_STATIC] * f_cone * P[Par.CAP]
    _cone_report(dy, P, F, A, f_cone, t_cone, power)
    # Before unblocking the ring lugs carry the cone torque to the hub; after it,
    # the sleeve tooth flanks between the ring teeth do (their friction, mu_i times
    # a few newtons, is neglected).
    after = int(M[Mode.PHASE]) >= Phase.SECOND_FREE_FLY
    carrier = Force.RING_CHAMFER_NORMAL_N if after else Force.HUB_LUG_NORMAL_N
    F[carrier] = abs(t_cone) / P[Par.R_RING]
    F[Force.HUB_BOOST_FORCE_N] = f_cone - max(f_axial, 0.0)
    dy[W_SR] = dy[W_O]


@kernel(inline=True)
def _cone_loaded(y, dy, P, MU, M, F, A, f_axial):
    """``_cone_on_hub`` under drag and driveline torques alone, gear and hub inertias."""
    _cone_on_hub(y, dy, P, MU, M, F, A, f_axial, A[Aux.DRAG_G], A[Aux.DRAG_O] - A[Aux.DRIVE_T],
                 P[Par.J1], P[Par.JHUB])


@kernel(inline=True)
def _cone_report(dy, P, F, A, f_cone, t_cone, power):
    F[Force.CONE_AXIAL_N] = f_cone
    F[Force.CONE_NORMAL_N] = f_cone / P[Par.SIN_ALPHA]
    F[Force.CONE_TORQUE_NM] = t_cone
    F[Force.CONE_FRICTION_TANGENTIAL_N] = abs(t_cone) / P[Par.R_SUM]
    F[Force.FRICTION_POWER_W] = power
    dy[E_CONE] = power
    dy[T_RING] += power / P[Par.C_RING]


@kernel(inline=True)
def _free_gear(y, dy, P, MU, M, F, A):
    """Gear and hub apart, ring on the hub, cone unloaded (film only)."""
    _cone_loaded(y, dy, P, MU, M, F, A, 0.0)


# -------------------------------------------------------------------- phases
@kernel(inline=True)
def _first_free_fly(y, dy, P, MU, M, F, A):
    returning = M[Mode.RETURNING] != 0.0
    accel = (A[Aux.FS] - P[Par.C_SLEEVE] * y[V_SL]) / moving_sleeve_mass(P, M)
    _sleeve_moves(y, dy, P, F, A, accel)
    if not returning:
        dy[X_SR] = dy[X_SD] = y[V_SL]
    _free_gear(y, dy, P, MU, M, F, A)
    F[Force.DETENT_SPRING_N] = P[Par.NK] * P[Par.Y0]


@kernel(inline=True)
def notch_side(y):
    """Return the detent flank's direction, -1 behind the notch's seat to +1 ahead."""
    return math.tanh((y[X_SL] - y[X_SD]) / NOTCH_ROUND_M)


@kernel(inline=True)
def _detent(y, dy, P, M, F, A):
    """Return the detent's axial force on the sleeve (pushing the ring) [N]."""
    v = y[V_SL]
    if M[Mode.RELEASED] != 0.0:
        radial = P[Par.NK] * (P[Par.Y0] + P[Par.Y_MAX])
        force = P[Par.MU_DETENT] * radial * math.tanh(v / SMOOTH_SPEED_M_S)
        dy[E_FRIC] += force * v
        F[Force.DETENT_FRICTION_N] = abs(force)
    else:
        # A V notch: behind its seat the rear flank pushes the sleeve forward.  Its
        # bottom is rounded over NOTCH_ROUND_M, so the flank's direction turns over
        # continuously at the seat (an ideal V flips the preload's push there within
        # a substep and RK4 across that jump made energy).
        side = notch_side(y)
        radial = P[Par.NK] * (P[Par.Y0] + y[Y_SD])
        gamma_eff = P[Par.ATAN_GAMMA] + math.copysign(P[Par.ATAN_MU_DETENT], side) * math.tanh(
            v / SMOOTH_SPEED_M_S)
        force = side * radial * math.tan(gamma_eff)
        dy[Y_SD] = side * v * P[Par.TAN_GAMMA]
        dy[E_FRIC] += (force - side * radial * P[Par.TAN_GAMMA]) * v
        F[Force.DETENT_FRICTION_N] = abs(force - side * radial * P[Par.TAN_GAMMA])
    F[Force.DETENT_AXIAL_N] = force
    F[Force.DETENT_SPRING_N] = radial
    F[Force.STRUT_RING_NORMAL_N] = max(force, 0.0)
    return force


@kernel(inline=True)
def _presync(y, dy, P, MU, M, F, A):
    f_det = _detent(y, dy, P, M, F, A)
    accel = (A[Aux.FS] - f_det - P[Par.C_SLEEVE] * y[V_SL]) / P[Par.M_SLEEVE]
    _sleeve_moves(y, dy, P, F, A, accel)
    f_ax = max(f_det, 0.0)
    ring_mode = int(M[Mode.RING_MODE])
    if ring_mode == RingMode.HUB:
        _cone_loaded(y, dy, P, MU, M, F, A, f_ax)
        return
    # Ring turning towards its index position: strut friction on its lugs.
    wg, wr, wo = y[W_G], y[W_SR], y[W_O]
    # The strut friction on the lugs opposes the ring's turning relative to the hub.
    t_lug = P[Par.MU_DETENT] * f_ax * P[Par.R_RING] * signum(wr - wo)
    F[Force.STRUT_LUG_FRICTION_N] = abs(t_lug) / P[Par.R_RING]
    dy[E_FRIC] += t_lug * (wr - wo)
    dy[PHI_SR] = wr - wo
    dy[W_O] = (A[Aux.DRAG_O] - A[Aux.DRIVE_T] + t_lug) / P[Par.JO]
    if ring_mode == RingMode.GEAR:
        j_g = P[Par.J1] + P[Par.JR]
        dy[W_G] = dy[W_SR] = (A[Aux.DRAG_G] - t_lug) / j_g
        _cone_report(dy, P, F, A, f_ax, 0.0, 0.0)
        return
    slip = wg - wr
    t_film = P[Par.FILM] * slip
    t_cone = -signum(slip) * mu(slip, P, MU) * f_ax * P[Par.CAP]
    dy[W_G] = (A[Aux.DRAG_G] + t_cone - t_film) / P[Par.J1]
    dy[W_SR] = (-t_cone + t_film - t_lug) / P[Par.JR]
    dy[E_DRAG] += t_film * slip
    _cone_report(dy, P, F, A, f_ax, t_cone, -t_cone * slip)


@kernel(inline=True)
def _synchronization(y, dy, P, MU, M, F, A):
    fs = A[Aux.FS]
    _cone_loaded(y, dy, P, MU, M, F, A, fs)
    f_ch = max(fs - P[Par.RESIDUAL], 0.0)
    A[Aux.INDEX_T] = f_ch * P[Par.R_RING] * P[Par.COT_RING]
    normal = f_ch / P[Par.RING_AXIAL_PER_NORMAL]
    F[Force.RING_CHAMFER_NORMAL_N] = normal
    F[Force.RING_CHAMFER_FRICTION_N] = P[Par.MU_RING] * normal
    F[Force.STRUT_RING_NORMAL_N] = min(fs, P[Par.RESIDUAL])
    lug = max(abs(F[Force.CONE_TORQUE_NM]) - A[Aux.INDEX_T], 0.0)
    F[Force.HUB_LUG_NORMAL_N] = lug / P[Par.R_RING]
    if M[Mode.STUCK] != 0.0:
        # Locked cone: would the sleeve start to turn the ring back?  The ``locked``
        # guard reads the net force on the sleeve at rest under the unblocking law
        # (at rest its regularised chamfer friction is zero).
        f_ch, f_net = _unblock_force(P, M, A, 0.0, P[Par.R_RING] / P[Par.TAN_RING])
        A[Aux.CHAMFER] = f_net - f_ch


@kernel(inline=True)
def _unblock_force(P, M, A, v, a_arm):
    """Return (chamfer force, net sleeve force) of the sleeve turning the ring back."""
    sig, b_kin = M[Mode.INDEX_SIGN], P[Par.TAN_RING] / P[Par.R_RING]
    j_g, j_o, m_s = P[Par.J1] + P[Par.JR], P[Par.JO], P[Par.M_SLEEVE]
    t_g, t_o = A[Aux.DRAG_G], A[Aux.DRAG_O] - A[Aux.DRIVE_T]
    f_net = A[Aux.FS] - P[Par.C_SLEEVE] * v - P[Par.RESIDUAL] * math.tanh(v / SMOOTH_SPEED_M_S)
    f_ch = (sig * (t_g / j_g - t_o / j_o) + b_kin * f_net / m_s) / (
        a_arm * (1.0 / j_g + 1.0 / j_o) + b_kin / m_s)
    return f_ch, f_net


@kernel(inline=True)
def _ring_unblocking(y, dy, P, M, F, A):
    """Sleeve turns the ring (stuck on the gear) back: one degree of freedom."""
    v, sig = y[V_SL], M[Mode.INDEX_SIGN]
    # The chamfer friction opposes the sliding: cot(delta + phi_i) forwards,
    # cot(delta - phi_i) when the ring drives the sleeve back.
    phi = math.atan(P[Par.MU_RING]) * math.tanh(v / SMOOTH_SPEED_M_S)
    a_arm = P[Par.R_RING] / math.tan(math.atan(P[Par.TAN_RING]) + phi)
    j_g, j_o = P[Par.J1] + P[Par.JR], P[Par.JO]
    t_g, t_o = A[Aux.DRAG_G], A[Aux.DRAG_O] - A[Aux.DRIVE_T]
    f_res = P[Par.RESIDUAL] * math.tanh(v / SMOOTH_SPEED_M_S)
    f_ch, f_net = _unblock_force(P, M, A, v, a_arm)
    A[Aux.CHAMFER] = f_ch
    _sleeve_moves(y, dy, P, F, A, (f_net - f_ch) / P[Par.M_SLEEVE])
    dy[W_G] = dy[W_SR] = (t_g - sig * f_ch * a_arm) / j_g
    dy[W_O] = (t_o + sig * f_ch * a_arm) / j_o
    dy[PHI_SR] = y[W_G] - y[W_O]
    # Whatever the chamfer does not pass on to the bodies is friction.
    dy[E_FRIC] += f_ch * v + sig * f_ch * a_arm * (y[W_G] - y[W_O]) + f_res * v
    normal = f_ch / P[Par.RING_AXIAL_PER_NORMAL]
    F[Force.RING_CHAMFER_NORMAL_N] = normal
    F[Force.RING_CHAMFER_FRICTION_N] = P[Par.MU_RING] * normal
    F[Force.CONE_AXIAL_N] = f_ch
    F[Force.CONE_NORMAL_N] = f_ch / P[Par.SIN_ALPHA]
    F[Force.CONE_TORQUE_NM] = -sig * f_ch * a_arm
    F[Force.DETENT_FRICTION_N] = abs(f_res)


@kernel(inline=True)
def _free_sleeve(y, dy, P, F, A, f_contact):
    """Integrate the sleeve off its constraints; return the strut push on the ring."""
    v = y[V_SL]
    f_res = P[Par.RESIDUAL] * math.tanh(v / SMOOTH_SPEED_M_S)
    accel = (A[Aux.FS] - P[Par.C_SLEEVE] * v - f_res + f_contact) / P[Par.M_SLEEVE]
    _sleeve_moves(y, dy, P, F, A, accel)
    dy[E_FRIC] += f_res * v
    F[Force.DETENT_FRICTION_N] = abs(f_res)
    F[Force.STRUT_RING_NORMAL_N] = max(f_res, 0.0)
    return max(f_res, 0.0)


@kernel(inline=True)
def _dog(y, dy, P, MU, M, F, A):
    """Phases 6 to 8: penalty contact of the sleeve teeth with the dog teeth."""
    z, s, r = y[X_SL] - P[Par.X_GEAR_CHAMFER], mesh_arc(y, P, M), P[Par.R_GEAR]
    sdot = r * (y[W_O] - y[W_G])
    f_ax, f_s, normal, fric, loss, _ = dog_force(
        P[Par.HALF_PITCH_ARC], P[Par.LAND_HALF], P[Par.BACKLASH_ARC], P[Par.DOG_PASS],
        P[Par.SIN_DOG], P[Par.COS_DOG], P[Par.TAN_DOG], P[Par.K_CONTACT], P[Par.C_CONTACT],
        P[Par.MU_GEAR], z, s, y[V_SL], sdot)
    f_cone = _free_sleeve(y, dy, P, F, A, f_ax)
    _cone_on_hub(y, dy, P, MU, M, F, A, f_cone, A[Aux.DRAG_G] - r * f_s,
                 A[Aux.DRAG_O] - A[Aux.DRIVE_T] + r * f_s, P[Par.J1], P[Par.JHUB])
    dy[E_FRIC] += loss
    F[Force.GEAR_TOOTH_NORMAL_N] = normal
    F[Force.GEAR_TOOTH_FRICTION_N] = fric
    F[Force.GEAR_TOOTH_AXIAL_N] = -f_ax
