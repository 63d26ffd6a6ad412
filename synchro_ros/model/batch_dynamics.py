"""
Right-hand side and guards of the synchronizer model over arrays of runs.

The same equations as ``dynamics.py`` and ``transitions.py``, written over columns of a
``(N_STATE, n)`` array, one index set per phase.  Every expression keeps the operand
order of the single-run model, so both give the same floating-point results (up to the
last bit of numpy's ``tanh``/``tan``/``arctan`` against ``math``'s).  Only the force-mode
branches a shift takes with a non-negative knob force and an indexed ring are here; the
batch engine hands every other run to the single-run model.
"""

from typing import Dict

import numpy as np

from synchro_ros.model.contact import FRICTION_SPEED_M_S
from synchro_ros.model.dynamics import SMOOTH_OMEGA_RAD_S, SMOOTH_SPEED_M_S
from synchro_ros.model.state import (E_CONE, E_DAMP, E_DRAG, E_FRIC, E_IN, IMP_KNOB, IMP_SL,
                                     N_STATE, PHI_SR, T_RING, TH_D, TH_G, TH_O, V_FK, V_SL,
                                     W_D, W_G, W_O, W_SR, X_FK, X_SD, X_SL, X_SR, Y_SD)

# Events of the vectorized path, and per phase the ones that can fire, in table order
# (guards that are always inactive there, like pull_back in force mode, are left out).
(EV_NONE, EV_SHIFT_START, EV_RING_CONTACT, EV_DETENT_RELEASE, EV_RING_CHAMFER, EV_SLIP_ZERO,
 EV_UNSTICK, EV_LOCKED, EV_UNBLOCKED, EV_SLEEVE_RELEASED, EV_RING_ALIGNED, EV_CHAMFER_SEP,
 EV_DOG_PLANE, EV_CONTACT, EV_CHAMFERS_PASSED, EV_END_STOP) = range(16)
N_EVENTS = 16
_SLIP = (EV_SLIP_ZERO, EV_UNSTICK)
PHASE_EVENTS = (
    (EV_SHIFT_START,), (EV_RING_CONTACT,), (EV_DETENT_RELEASE, EV_RING_CHAMFER) + _SLIP,
    (EV_LOCKED, EV_UNBLOCKED, EV_SLEEVE_RELEASED) + _SLIP, (EV_RING_ALIGNED, EV_CHAMFER_SEP),
    (EV_DOG_PLANE,) + _SLIP, (EV_CONTACT, EV_CHAMFERS_PASSED) + _SLIP,
    (EV_CHAMFERS_PASSED,) + _SLIP, (EV_END_STOP,) + _SLIP, (), ())
N_SLOTS = 5
EVENT_TABLE = np.array([list(e) + [EV_NONE] * (N_SLOTS - len(e)) for e in PHASE_EVENTS],
                       dtype=np.intp).T          # (slot, phase) -> event
INACTIVE = -1.0

# Auxiliary values of an evaluation that the handlers and the tracker read.
AUX_FS, AUX_TREQ, AUX_GTA, AUX_FPOW, AUX_CAP = range(5)
N_AUX = 5


class View:
    """Attributes: per-run parameters and flags, scalars where all runs agree."""

    def __init__(self, values: Dict[str, object]) -> None:
        self.__dict__.update(values)


class Context:
    """
    Everything an evaluation needs that stays fixed during one iteration.

    :param eng: the batch engine (its parameter table and per-run flags)
    :param lanes: engine lanes to evaluate (None: all)
    """

    def __init__(self, eng: object, lanes: np.ndarray = None) -> None:
        pick = (lambda a: a) if lanes is None else (lambda a: a[lanes])
        self.elastic, self.table_len = eng.elastic, eng.table_len
        self.scalars = eng.scalars
        self.arrays = {k: pick(v) for k, v in eng.arrays.items()}
        self.p = View(dict(self.scalars, **self.arrays))
        self.phase = pick(eng.phase)
        self.n = self.phase.shape[0]
        self.stuck = pick(eng.stuck)
        self.ss = pick(eng.ss)
        self.released = pick(eng.released)
        self.isg = pick(eng.isg)
        self.offset = pick(eng.offset)
        self.knob = pick(eng.knob)
        self.any_stuck = bool(self.stuck.any())
        self.all_stuck = self.any_stuck and bool(self.stuck.all())
        ph = self.phase
        self.groups = {}
        for name, sel in (('ff', ph == 1), ('pre', ph == 2), ('sync', ph == 3),
                          ('ru', ph == 4), ('free', (ph >= 5) & (ph <= 8)),
                          ('dog', (ph >= 6) & (ph <= 8))):
            idx = np.flatnonzero(sel)
            if idx.size:
                self.groups[name] = (idx, self._sub(idx))
        self.present = frozenset(np.unique(ph).tolist())

    def _sub(self, idx: np.ndarray) -> View:
        vals = dict(self.scalars, **{k: v[idx] for k, v in self.arrays.items()})
        for k in ('ss', 'released', 'isg', 'offset', 'stuck'):
            vals['f_' + k] = getattr(self, k)[idx]
        return View(vals)


def _mu(slip_abs: np.ndarray, p: View, table_len: int) -> np.ndarray:
    if not table_len:
        return p.mu0 + p.mu1 * slip_abs
    a = slip_abs
    out = np.full(a.shape, np.nan)
    done = a <= p.ts0
    out = np.where(done, p.tm0 * np.ones_like(a), out)
    for j in range(table_len - 1):
        s0, m0 = getattr(p, f'ts{j}'), getattr(p, f'tm{j}')
        s1, m1 = getattr(p, f'ts{j + 1}'), getattr(p, f'tm{j + 1}')
        here = ~done & (a <= s1)
        out = np.where(here, m0 + (m1 - m0) * (a - s0) / (s1 - s0), out)
        done = done | here
    last = getattr(p, f'tm{table_len - 1}')
    return np.where(done, out, last * np.ones_like(a))


def penetration(p: View, z: np.ndarray, s: np.ndarray):
    """Return the normal penetration and its gradient (z, abs(s)) of ``contact.penetration``."""
    a = np.abs(s)
    pen = (a + z * p.tan_dog - p.edge) * p.cos_dog
    before = z < p.dpass
    land = before & (a > p.edge) & (z < pen)
    flank = ~before & (a - p.bl < pen)
    front = z <= 0.0
    tip = land | front
    pen = np.where(tip, z, np.where(flank, a - p.bl, pen))
    gz = np.where(tip, 1.0, np.where(flank, 0.0, p.sin_dog))
    ga = np.where(tip, 0.0, np.where(flank, 1.0, p.cos_dog))
    return pen, gz, ga


def mesh_arc(p: View, offset: np.ndarray, th_o: np.ndarray, th_g: np.ndarray) -> np.ndarray:
    """Return the sleeve tooth arc offset from the gap centre [m] (``_mesh_arc``)."""
    angle = np.remainder(th_o - th_g + offset + p.half_pitch, p.pitch) - p.half_pitch
    return p.rd * angle


def _dog(p: View, y: np.ndarray):
    """Return (axial force, force along s, dissipated power, penetration) of the dog contact."""
    z = y[X_SL] - p.xgc
    s = mesh_arc(p, p.f_offset, y[TH_O], y[TH_G])
    sdot = p.rd * (y[W_O] - y[W_G])
    v = y[V_SL]
    pen, gz, ga = penetration(p, z, s)
    sign = np.where(s >= 0.0, 1.0, -1.0)
    pen_rate = gz * v + ga * sign * sdot
    normal = p.kc * pen + p.cc * pen_rate
    touch = pen > 0.0
    push = touch & (normal > 0.0)
    slide = ga * v - gz * sign * sdot
    fric = p.mug * normal * np.tanh(slide / FRICTION_SPEED_M_S)
    f_ax = np.where(push, -normal * gz - fric * ga, 0.0)
    f_s = np.where(push, sign * (-normal * ga + fric * gz), 0.0)
    loss = np.where(push, p.cc * pen_rate * pen_rate + fric * slide,
                    np.where(touch, -p.kc * pen * pen_rate, 0.0))
    return f_ax, f_s, loss, pen


def rhs(y: np.ndarray, c: Context):
    """
    Return the state derivative and the auxiliary values of every run.

    :param y: states, shape ``(N_STATE, n)``
    :param c: the evaluation context of these runs
    :return: ``(dy, aux, extra)``; ``aux`` has rows ``AUX_*``, ``extra`` holds the
        guard inputs (index torque, cone torque, chamfer force, dog penetration)
    """
    p, n = c.p, c.n
    dy = np.zeros((N_STATE, n))
    wg, wo, v = y[W_G], y[W_O], y[V_SL]
    tdg = -p.c1 * wg - p.cc1 * np.tanh(wg / SMOOTH_OMEGA_RAD_S)
    tdo = -p.c5 * wo - p.cc5 * np.tanh(wo / SMOOTH_OMEGA_RAD_S)
    t_dr = p.kd * (y[TH_O] - y[TH_D]) + p.cd * (wo - y[W_D])
    dy[TH_G], dy[TH_O], dy[TH_D] = wg, wo, y[W_D]
    dy[W_D] = t_dr / p.jd
    e_drag = -(tdg * wg + tdo * wo)
    e_damp = p.cd * (wo - y[W_D]) ** 2
    dy[IMP_KNOB] = c.knob
    fa = p.gain * c.knob
    if c.elastic:
        fs = p.kl * (y[X_FK] - y[X_SL]) + p.cl * (y[V_FK] - y[V_SL])
        dy[X_FK] = y[V_FK]
        dy[V_FK] = (fa - fs) / p.ml
        dy[E_IN] = fa * y[V_FK]
        e_damp = e_damp + p.cl * (y[V_FK] - y[V_SL]) ** 2
    else:
        fs = fa * np.ones(n)
        dy[E_IN] = fs * v          # v = 0 exactly while the sleeve is held
    dy[IMP_SL] = fs
    dy[E_DAMP] = e_damp
    cool = -p.hth * (y[T_RING] - p.toil) / p.cth
    dy[X_SL] = v                   # v = 0 exactly while the sleeve is held
    e_drag = e_drag + p.csl * v * v
    f_axial = np.zeros(n)
    t_gear, t_hub = tdg, tdo - t_dr
    itorque = chf = pen_all = gta = None
    g = c.groups
    if 'ff' in g:
        i, q = g['ff']
        dy[V_SL, i] = (fs[i] - q.csl * v[i]) / q.mff
        dy[X_SR, i] = dy[X_SD, i] = v[i]
    if 'pre' in g:
        i, q = g['pre']
        vi = v[i]
        th = np.tanh(vi / SMOOTH_SPEED_M_S)
        rad = q.nk * (q.y0 + y[Y_SD, i])
        force = rad * np.tan(q.atan_g + q.atan_mu * th)
        fric_e = (force - rad * q.tan_gamma) * vi
        rel = q.f_released
        force = np.where(rel, q.mud_rad * th, force)
        dy[E_FRIC, i] = np.where(rel, force * vi, fric_e)
        dy[Y_SD, i] = np.where(rel, 0.0, vi * q.tan_gamma)
        dy[V_SL, i] = (fs[i] - force - q.csl * vi) / q.msl
        f_axial[i] = np.maximum(force, 0.0)
    if 'sync' in g:
        i, q = g['sync']
        f_axial[i] = fs[i]
        itorque = np.zeros(n)
        itorque[i] = np.maximum(fs[i] - q.resid, 0.0) * q.ri * q.cot_ring
    if 'free' in g:
        i, q = g['free']
        vi = v[i]
        f_res = q.resid * np.tanh(vi / SMOOTH_SPEED_M_S)
        f_cont = 0.0
        if 'dog' in g:
            j, qd = g['dog']
            f_ax, f_s, loss, pen = _dog(qd, y[:, j])
            pen_all = np.zeros(n)
            pen_all[j] = pen
            gta = np.zeros(n)
            gta[j] = -f_ax
            f_cont = np.zeros(n)
            f_cont[j] = f_ax
            f_cont = f_cont[i]
            t_gear, t_hub = tdg.copy(), t_hub.copy()
            t_gear[j] = tdg[j] - qd.rd * f_s
            t_hub[j] = t_hub[j] + qd.rd * f_s
        dy[V_SL, i] = (fs[i] - q.csl * vi - f_res + f_cont) / q.msl
        dy[E_FRIC, i] = f_res * vi
        if 'dog' in g:
            dy[E_FRIC, j] = dy[E_FRIC, j] + loss
        f_axial[i] = np.maximum(f_res, 0.0)
    # Cone between gear and a ring locked to the hub (every phase but ring unblocking).
    slip = wg - wo
    t_film = p.film * slip
    t_gear = t_gear - t_film
    t_hub = t_hub + t_film
    e_drag_cone = e_drag + t_film * slip
    mu = _mu(np.abs(slip), p, c.table_len)
    f_cone = np.maximum(f_axial, 0.0)
    if isinstance(p.btan, np.ndarray) or p.btan:
        boost = 1.0 / (1.0 - mu * p.cap * p.btan / p.ri)
        f_cone = f_cone * np.where(p.btan != 0.0, boost, 1.0)
    if c.any_stuck:
        a = (t_gear + t_hub) / p.jsum
        t_cone_s = p.j1 * a - t_gear
    if not c.all_stuck:
        t_cone_f = -c.ss * mu * f_cone * p.cap
        dwg_f = (t_gear + t_cone_f) / p.j1
        dwo_f = (t_hub - t_cone_f) / p.jhub
        power = -t_cone_f * slip
    if c.all_stuck:
        t_cone, dwg, dwo, power = t_cone_s, a, a, np.zeros(n)
    elif c.any_stuck:
        st = c.stuck
        t_cone = np.where(st, t_cone_s, t_cone_f)
        dwg = np.where(st, a, dwg_f)
        dwo = np.where(st, a, dwo_f)
        power = np.where(st, 0.0, power)
    else:
        t_cone, dwg, dwo = t_cone_f, dwg_f, dwo_f
    cap_s = p.mus * f_cone * p.cap
    dy[W_G], dy[W_O], dy[W_SR] = dwg, dwo, dwo
    dy[E_CONE] = power
    dy[T_RING] = cool + power / p.cth
    dy[E_DRAG] = e_drag_cone
    if 'ru' in g:
        i, q = g['ru']
        chf = np.zeros(n)
        power = power.copy()
        power[i] = 0.0
        chf[i] = _ring_unblocking(q, y[:, i], fs[i], tdg[i], tdo[i] - t_dr[i], dy, i)
        dy[E_DRAG, i] = e_drag[i]
        dy[E_CONE, i] = 0.0
        dy[T_RING, i] = cool[i]
    aux = np.empty((N_AUX, n))
    aux[AUX_FS] = fs
    aux[AUX_TREQ] = t_cone
    aux[AUX_GTA] = 0.0 if gta is None else gta
    aux[AUX_FPOW] = power
    aux[AUX_CAP] = cap_s
    return dy, aux, (itorque, t_cone, chf, pen_all)


def _ring_unblocking(q: View, y: np.ndarray, fs: np.ndarray, t_g: np.ndarray,
                     t_o: np.ndarray, dy: np.ndarray, i: np.ndarray) -> np.ndarray:
    """Write the derivatives of runs in ring unblocking; return the chamfer force."""
    v, sig, wg, wo = y[V_SL], q.f_isg, y[W_G], y[W_O]
    f_res = q.resid * np.tanh(v / SMOOTH_SPEED_M_S)
    f_net = fs - q.csl * v - f_res
    f_ch = (sig * (t_g / q.jg4 - t_o / q.j5) + q.b_kin * f_net / q.msl) / q.ru_den
    dy[V_SL, i] = (f_net - f_ch) / q.msl
    dy[W_G, i] = dy[W_SR, i] = (t_g - sig * f_ch * q.a_arm) / q.jg4
    dy[W_O, i] = (t_o + sig * f_ch * q.a_arm) / q.j5
    dy[PHI_SR, i] = wg - wo
    dy[E_FRIC, i] = f_ch * v + sig * f_ch * q.a_arm * (wg - wo) + f_res * v
    return f_ch


def rk4(y: np.ndarray, h: np.ndarray, c: Context, k1: np.ndarray) -> np.ndarray:
    """Return one classical RK4 step of length ``h`` (per run) from ``y`` with slope ``k1``."""
    hh = 0.5 * h
    k2 = rhs(y + hh * k1, c)[0]
    k3 = rhs(y + hh * k2, c)[0]
    k4 = rhs(y + h * k3, c)[0]
    h6 = h / 6.0
    return y + h6 * (k1 + 2.0 * (k2 + k3) + k4)


def evaluate(y: np.ndarray, c: Context):
    """
    Return the derivative, the auxiliary values and the guard of every event slot at ``y``.

    :return: ``(dy, aux, guards)``, guards of shape ``(N_SLOTS, n)`` in table order
    """
    dy, aux, (itorque, ctorque, chf, pen) = rhs(y, c)
    p, n, pr = c.p, c.n, c.present
    e = np.full((N_EVENTS, n), INACTIVE)
    fs, x = aux[AUX_FS], y[X_SL]
    if 0 in pr:
        e[EV_SHIFT_START] = fs - p.hold
    if 1 in pr:
        e[EV_RING_CONTACT] = x - p.gap
    if 2 in pr:
        e[EV_DETENT_RELEASE] = np.where(c.released, INACTIVE, x - y[X_SD] - p.ramp)
        e[EV_RING_CHAMFER] = np.where((y[V_SL] <= 0.0) & (fs <= 0.0), INACTIVE, x - p.xrc)
    if pr & {2, 3, 5, 6, 7, 8}:
        e[EV_SLIP_ZERO] = np.where(c.stuck, INACTIVE, -c.ss * (y[W_G] - y[W_O]))
        e[EV_UNSTICK] = np.where(c.stuck, np.abs(aux[AUX_TREQ]) - aux[AUX_CAP] - 1e-9,
                                 INACTIVE)
    if 3 in pr:
        e[EV_LOCKED] = np.where(c.stuck, 1.0, INACTIVE)
        e[EV_UNBLOCKED] = np.where(c.stuck, INACTIVE, itorque - np.abs(ctorque) - 1e-9)
        e[EV_SLEEVE_RELEASED] = -fs
    if 4 in pr:
        e[EV_RING_ALIGNED] = -c.isg * y[PHI_SR]
        e[EV_CHAMFER_SEP] = -chf
    if 5 in pr:
        e[EV_DOG_PLANE] = x - p.xgc
    if 6 in pr:
        e[EV_CONTACT] = pen
    if pr & {6, 7}:
        e[EV_CHAMFERS_PASSED] = x - p.xgc - p.dpass
    if 8 in pr:
        e[EV_END_STOP] = x - p.travel
    guards = e[EVENT_TABLE[:, c.phase], np.arange(n)]
    return dy, aux, guards


def energy(y: np.ndarray, p: View, phase: np.ndarray, defl: np.ndarray, elastic: object,
           offset: np.ndarray) -> np.ndarray:
    """Return ``Synchronizer.energy_j`` of every run (force mode, not returning) [J]."""
    ke = 0.5 * (p.j1 * y[W_G] ** 2 + p.j5 * y[W_O] ** 2 + p.jd * y[W_D] ** 2
                + p.jsr * y[W_SR] ** 2)
    m = np.where(phase == 1, p.msl + p.carried, p.msl)
    ke = ke + (0.5 * m * y[V_SL] ** 2 + 0.5 * p.ml * y[V_FK] ** 2 * bool(elastic))
    pe = 0.5 * p.kd * (y[TH_O] - y[TH_D]) ** 2
    pe = pe + 0.5 * p.nk * ((p.y0 + y[Y_SD]) ** 2 - p.y0 ** 2)
    if elastic:
        pe = pe + 0.5 * p.kl * (y[X_FK] - y[X_SL]) ** 2
    pe = np.where(defl != 0.0, pe + 0.5 * p.kr * defl ** 2, pe)
    dog = (phase >= 6) & (phase <= 8)
    if dog.any():
        pe = np.where(dog, pe + contact_energy(y, p, offset), pe)
    return ke + pe


def contact_energy(y: np.ndarray, p: View, offset: np.ndarray) -> np.ndarray:
    """Return the elastic energy in the dog contact of every run [J]."""
    s = mesh_arc(p, offset, y[TH_O], y[TH_G])
    pen = penetration(p, y[X_SL] - p.xgc, s)[0]
    return np.where(pen > 0.0, 0.5 * p.kc * pen * pen, 0.0)
