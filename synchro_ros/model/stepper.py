"""
The compiled stepping loop: RK4 substeps, guard watch, event location.

``advance`` integrates from ``t`` towards ``t_end`` in substeps no longer than the
phase allows and returns at ``t_end`` or at the first event: a guard that is already
positive at the start (``INSTANT``, no time passes) or one that crosses zero inside a
substep (``CROSSED``, located by Illinois regula falsi to the event tolerance).  The
``Synchronizer`` then runs the event's handler (Python) and calls ``advance`` again.

After a substep that crossed no guard and left the state alone ("settled"), the end
derivative is the next first RK4 stage, and under the same command the guards (<= 0
there) are not checked again.
"""

import math

from synchro_ros.model.dynamics import elastic_linkage, in_dog_contact, rhs
from synchro_ros.model.guards import guard
from synchro_ros.model.jit import kernel
from synchro_ros.model.layout import Aux, Cmd, Mode, Par, Peak
from synchro_ros.model.phases import Phase
from synchro_ros.model.state import E_IN, Force, N_STATE, T_RING, X_FK, X_SL
from synchro_ros.model.step_caps import dynamic_step, phase_step

REACHED, INSTANT, CROSSED, NONFINITE, BAD_COMMAND = 0, 1, 2, 3, 4   # why a kernel stopped
# Rows of the scratch array ``S`` (N_SCRATCH x N_STATE): stages, trial states, guards.
_K1, _K2, _K3, _K4, _TMP, _Y1, _YHI, _YMID, _YBEST, _DY, _G0, _G1, _YS0, _YS1 = range(14)
N_SCRATCH = 14


@kernel(inline=True)
def rk4(y, h, k1, P, MU, M, C, F, A, S, out):
    """Write one RK4 step of length ``h`` from ``y`` (first stage ``k1``) into ``out``."""
    tmp, k2, k3, k4 = S[_TMP], S[_K2], S[_K3], S[_K4]
    for i in range(N_STATE):
        tmp[i] = y[i] + 0.5 * h * k1[i]
    rhs(tmp, k2, P, MU, M, C, F, A)
    for i in range(N_STATE):
        tmp[i] = y[i] + 0.5 * h * k2[i]
    rhs(tmp, k3, P, MU, M, C, F, A)
    for i in range(N_STATE):
        tmp[i] = y[i] + h * k3[i]
    rhs(tmp, k4, P, MU, M, C, F, A)
    h6 = h / 6.0
    for i in range(N_STATE):
        out[i] = y[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])


@kernel(inline=True)
def _copy(dst, src):
    for i in range(N_STATE):
        dst[i] = src[i]


@kernel(inline=True)
def _guard_at(gid, y, P, MU, M, C, F, A, S):
    rhs(y, S[_DY], P, MU, M, C, F, A)
    return guard(gid, y, P, M, F, A)


@kernel
def _locate(y0, k1, gid, g_lo, hi, y_hi, g_hi, P, MU, M, C, F, A, S):
    """Shrink (0, hi] around the crossing of guard ``gid``; leave its end in ``y_hi``."""
    tol = P[Par.TOL]
    lo, side = 0.0, 0
    y_mid = S[_YMID]
    while hi - lo > tol:
        mid = hi - g_hi * (hi - lo) / (g_hi - g_lo) if g_hi > g_lo else 0.5 * (lo + hi)
        # Stay inside and close the bracket from both sides.
        mid = min(max(mid, lo + 0.25 * tol), hi - 0.25 * tol)
        rk4(y0, mid, k1, P, MU, M, C, F, A, S, y_mid)
        g = _guard_at(gid, y_mid, P, MU, M, C, F, A, S)
        if g > 0.0:
            hi, g_hi = mid, g
            _copy(y_hi, y_mid)
            g_lo = g_lo * 0.5 if side == 1 else g_lo
            side = 1
        else:
            lo, g_lo = mid, g
            g_hi = g_hi * 0.5 if side == -1 else g_hi
            side = -1
    return hi


@kernel(inline=True)
def _first_crossing(y0, h, guards, P, MU, M, C, F, A, S):
    """Return (index in ``guards``, time) of the earliest crossing in (0, h]; (-1, h) if none."""
    y1, k1 = S[_Y1], S[_K1]
    n = len(guards)
    g1, g0 = S[_G1], S[_G0]
    rhs(y1, S[_DY], P, MU, M, C, F, A)
    crossed = False
    for i in range(n):
        g1[i] = guard(guards[i], y1, P, M, F, A)
        crossed = crossed or g1[i] > 0.0
    if not crossed:
        return -1, h
    rhs(y0, S[_DY], P, MU, M, C, F, A)
    for i in range(n):
        g0[i] = guard(guards[i], y0, P, M, F, A)
    best, best_h = -1, h
    y_best, y_hi = S[_YBEST], S[_YHI]
    for i in range(n):
        if g1[i] <= 0.0:
            continue
        hi, g_hi = h, g1[i]
        _copy(y_hi, y1)
        if best >= 0:
            hi = best_h
            _copy(y_hi, y_best)
            g_hi = _guard_at(guards[i], y_hi, P, MU, M, C, F, A, S)
            if g_hi <= 0.0:
                continue
        best_h = _locate(y0, k1, guards[i], min(g0[i], 0.0), hi, y_hi, g_hi, P, MU, M, C, F, A,
                         S)
        best = i
        _copy(y_best, y_hi)
    _copy(y1, y_best)
    return best, best_h


@kernel
def _bump_in(y0, h, P, MU, M, C, F, A, S):
    """
    Return the largest dog tooth axial force inside the substep of length ``h`` from ``y0``.

    Golden-section search on the substep length, to 1e-3 of it: the force peaks either
    smoothly or at a corner of the tooth (the contact passing from chamfer to flank
    drops it), where the search closes on the value just before the corner.
    """
    k1, y_t = S[_YMID], S[_YHI]
    rhs(y0, k1, P, MU, M, C, F, A)
    lo, hi = 0.0, h
    r = 0.5 * (math.sqrt(5.0) - 1.0)
    best = 0.0
    a, b = hi - r * (hi - lo), lo + r * (hi - lo)
    fa = fb = 0.0
    for i in range(2):
        rk4(y0, a if i == 0 else b, k1, P, MU, M, C, F, A, S, y_t)
        rhs(y_t, S[_DY], P, MU, M, C, F, A)
        if i == 0:
            fa = F[Force.GEAR_TOOTH_AXIAL_N]
        else:
            fb = F[Force.GEAR_TOOTH_AXIAL_N]
    while hi - lo > 1e-3 * h:
        if fa >= fb:
            hi, b, fb = b, a, fa
            a = hi - r * (hi - lo)
            rk4(y0, a, k1, P, MU, M, C, F, A, S, y_t)
            rhs(y_t, S[_DY], P, MU, M, C, F, A)
            fa = F[Force.GEAR_TOOTH_AXIAL_N]
        else:
            lo, a, fa = a, b, fb
            b = lo + r * (hi - lo)
            rk4(y0, b, k1, P, MU, M, C, F, A, S, y_t)
            rhs(y_t, S[_DY], P, MU, M, C, F, A)
            fb = F[Force.GEAR_TOOTH_AXIAL_N]
        best = max(best, fa, fb)
    return max(best, fa, fb)


@kernel
def _bump_search(y, h, h0, y_s0, y_s1, P, MU, M, C, F, A, S):
    """Return the largest tooth force in the substeps from ``y_s0`` and ``y_s1``; F, A at y."""
    peak = max(_bump_in(y_s0, h0, P, MU, M, C, F, A, S), _bump_in(y_s1, h, P, MU, M, C, F, A, S))
    rhs(y, S[_DY], P, MU, M, C, F, A)   # F, A and the next first stage at y again
    return peak


@kernel(inline=True)
def _bump_peak(y, h, P, MU, M, C, F, A, PK, S):
    """
    Update the second-bump peak with the force at the substep end ``y``.

    The force at the substep ends misses the peak between them: where the end before
    this one is a local maximum and the highest yet, the peak is searched inside the
    two substeps around it (from their start states, kept in ``S``: this substep's in
    row ``_YS0 + PK[BUMP_ROW]``, the last one's in the other).
    """
    f0, f1, f2 = PK[Peak.BUMP_PREV_N], PK[Peak.BUMP_LAST_N], F[Force.GEAR_TOOTH_AXIAL_N]
    h0 = PK[Peak.BUMP_LAST_H]
    row = int(PK[Peak.BUMP_ROW])
    peak = max(PK[Peak.BUMP_N], f2)
    if h0 > 0.0 and f1 > 0.0 and f1 >= f0 and f1 > f2 and f1 >= PK[Peak.BUMP_N]:
        peak = max(peak, _bump_search(y, h, h0, S[_YS1 - row], S[_YS0 + row], P, MU, M, C,
                                      F, A, S))
    PK[Peak.BUMP_N] = peak
    PK[Peak.BUMP_PREV_N], PK[Peak.BUMP_LAST_N], PK[Peak.BUMP_LAST_H] = f1, f2, h
    PK[Peak.BUMP_ROW] = 1 - row   # the next substep's start goes to the other row


@kernel(inline=True)
def _after_substep(y, h, P, MU, M, C, F, A, PK, S):
    """Update the shift's peaks, apply the quasi-static ring deflection; True if y moved."""
    phase = int(M[Mode.PHASE])
    if PK[Peak.TRACKING] != 0.0:
        if phase == Phase.SYNCHRONIZATION:
            PK[Peak.SLEEVE_N] = max(PK[Peak.SLEEVE_N], F[Force.SLEEVE_FORCE_N])
            PK[Peak.KNOB_N] = max(PK[Peak.KNOB_N], F[Force.KNOB_FORCE_N])
        elif in_dog_contact(phase):
            _bump_peak(y, h, P, MU, M, C, F, A, PK, S)
        PK[Peak.POWER_W] = max(PK[Peak.POWER_W], F[Force.FRICTION_POWER_W])
        PK[Peak.TEMP_MAX_K] = max(PK[Peak.TEMP_MAX_K], y[T_RING])
    k = P[Par.K_RING]
    if phase == Phase.SYNCHRONIZATION and k > 0.0:
        # Quasi-static ring deflection moves the blocked sleeve. The spring driving it
        # (elastic linkage or servo) is in series with the ring: the pair is solved.
        old = M[Mode.RING_DEFL]
        if elastic_linkage(P):
            # Its damper force meets the blocked sleeve (``dynamics``); the linkage
            # spring's energy pays for the ring's.
            k_s = P[Par.LK_K]
            new = max(k_s * (y[X_FK] - M[Mode.BLOCK_POS]), 0.0) / (k + k_s)
        else:
            k_s = P[Par.SERVO_K] if P[Par.VELOCITY_MODE] != 0.0 else 0.0
            new = max(A[Aux.FS] + k_s * old, 0.0) / (k + k_s)
            y[E_IN] += 0.5 * k * (new + old) * (new - old)
        M[Mode.RING_DEFL] = new
        y[X_SL] = M[Mode.BLOCK_POS] + new
        return True
    return False


@kernel
def advance(y, t, t_end, h_smooth, h_contact, h_held, table, P, MU, M, C, F, A, PK, S,
            settled):
    """
    Step ``y`` (in place) from ``t`` towards ``t_end``; stop at the first event.

    :param table: guard numbers per phase, rows padded with -1 (``transitions``)
    :param S: scratch, ``N_SCRATCH`` rows of ``N_STATE``
    :param settled: True if ``y`` is where the last call left it settled, under the
        same modes and command (its derivative is in ``S``, its guards are <= 0)
    :return: (``REACHED``/``INSTANT``/``CROSSED``/``NONFINITE``, index of the event in
        its phase's row or -1, time reached, substeps taken, settled at the end)
    """
    k1 = S[_K1]
    substeps = 0
    for i in range(N_STATE):
        if y[i] != S[_Y1, i]:
            PK[Peak.BUMP_LAST_H] = 0.0   # a handler moved the state: no force history
            break
    while t_end - t > 1e-12:
        phase = int(M[Mode.PHASE])
        row = table[phase]
        n = 0
        while n < len(row) and row[n] >= 0:
            n += 1
        guards = row[:n]
        if not settled:
            rhs(y, k1, P, MU, M, C, F, A)
            for i in range(len(guards)):
                if guard(guards[i], y, P, M, F, A) > 0.0:
                    return INSTANT, i, t, substeps, False
        else:
            _copy(k1, S[_DY])
        contact = in_dog_contact(phase)
        if contact:
            _copy(S[_YS0 + int(PK[Peak.BUMP_ROW])], y)   # its start, for the second-bump peak
        h = min(t_end - t, phase_step(phase, h_smooth, h_contact, h_held),
                dynamic_step(y, k1, P, M, F, A))
        rk4(y, h, k1, P, MU, M, C, F, A, S, S[_Y1])
        hit, h = _first_crossing(y, h, guards, P, MU, M, C, F, A, S)
        if hit >= 0:
            rhs(S[_Y1], S[_DY], P, MU, M, C, F, A)
        _copy(y, S[_Y1])
        t += h
        substeps += 1
        moved = _after_substep(y, h, P, MU, M, C, F, A, PK, S)
        if hit >= 0:
            return CROSSED, hit, t, substeps, False
        for i in range(N_STATE):
            if not math.isfinite(y[i]):
                return NONFINITE, -1, t, substeps, False
        settled = not moved
    if not settled:
        rhs(y, S[_DY], P, MU, M, C, F, A)   # leave F and A evaluated at the end state
    return REACHED, -1, t, substeps, settled


@kernel
def advance_samples(y, t, resume_end, dt, k, n, knob, velocity, h_smooth, h_contact, h_held,
                    table, P, MU, M, C, F, A, PK, S, T_out, PH_out, Y_out, F_out):
    """
    Step samples ``k`` .. ``n - 1``: each ``dt`` long under ``knob[k]``/``velocity[k]``.

    After sample ``k`` its end time, phase, state and forces go to row ``k + 1`` of
    ``T_out``, ``PH_out``, ``Y_out``, ``F_out``.  Each sample is exactly one
    ``advance`` to ``t + dt`` (what ``Synchronizer.advance`` does), so the results are
    those of stepping sample by sample (a sample under the command of the one before
    it starts from that one's settled end, as a substep does).  ``resume_end`` >= 0
    first finishes sample ``k``, interrupted by an event, up to that end time.

    :return: (code, event index, time reached, sample reached, end of that sample,
        substeps) where the code is ``REACHED`` when all samples are done,
        ``BAD_COMMAND`` for a non-finite command at sample ``k`` (not stepped), else
        the event that stopped sample ``k`` (the caller handles it and resumes)
    """
    substeps = 0
    settled = False
    while k < n:
        if resume_end >= 0.0:
            t_end, resume_end = resume_end, -1.0
        elif not (math.isfinite(knob[k]) and math.isfinite(velocity[k])):
            return BAD_COMMAND, -1, t, k, t, substeps
        else:
            same = knob[k] == C[Cmd.KNOB_N] and velocity[k] == C[Cmd.VELOCITY_M_S]
            settled = settled and same
            C[Cmd.KNOB_N], C[Cmd.VELOCITY_M_S] = knob[k], velocity[k]
            t_end = t + dt
        code, index, t, taken, settled = advance(y, t, t_end, h_smooth, h_contact, h_held,
                                                 table, P, MU, M, C, F, A, PK, S, settled)
        substeps += taken
        if code != REACHED:
            return code, index, t, k, t_end, substeps
        t = t_end
        record(k + 1, t, y, M, F, T_out, PH_out, Y_out, F_out)
        k += 1
    return REACHED, -1, t, k, t, substeps


@kernel(inline=True)
def record(row, t, y, M, F, T_out, PH_out, Y_out, F_out):
    """Write time, phase, state and forces into row ``row`` of the output arrays."""
    T_out[row] = t
    PH_out[row] = int(M[Mode.PHASE])
    for i in range(N_STATE):
        Y_out[row, i] = y[i]
    for i in range(len(F)):
        F_out[row, i] = F[i]
