"""
Transition handlers of the batch engine, vectorized over the runs that fire them.

Each handler mirrors its namesake in ``transitions.py`` (and ``ShiftTracker`` for the
report bookkeeping) for the lanes ``r``; ``a`` holds the auxiliary values of the
evaluation that found the crossing.
"""

import numpy as np

from synchro_ros.model import batch_dynamics as bd
from synchro_ros.model.batch_dynamics import AUX_CAP, AUX_TREQ, Context, evaluate
from synchro_ros.model.phases import Phase
from synchro_ros.model.state import (E_CONE, E_IMPACT, IMP_SL, PHI_SR, T_RING, TH_G, TH_O,
                                     V_SL, W_G, W_O, W_SR, X_SD, X_SL, X_SR, Y_SD)

CHECK, NEW, TRIAL, BISECT, DONE = range(5)   # control state of a run (lane)
MESH_NAMES = ('straight', 'flank_forward', 'flank_backward', 'tip_to_tip')


def _sgn(x: np.ndarray) -> np.ndarray:
    return np.where(x >= 0.0, 1.0, -1.0)


class BatchTransitions:
    """Mixin of ``BatchEngine``: impacts, phase entries, the shift tracker, handlers."""

    def _impact(self, r: np.ndarray, joule: np.ndarray) -> None:
        self.y[E_IMPACT, r] = self.y[E_IMPACT, r] + np.maximum(joule, 0.0)

    def _stop_sleeve(self, r: np.ndarray) -> None:
        self._impact(r, 0.5 * self.pv('msl', r) * self.y[V_SL, r] ** 2)
        self.y[V_SL, r] = 0.0

    def _merge_gear_hub(self, r: np.ndarray) -> None:
        y, j1, jh = self.y, self.pv('j1', r), self.pv('jhub', r)
        w = (j1 * y[W_G, r] + jh * y[W_O, r]) / (j1 + jh)
        self._impact(r, 0.5 * j1 * jh / (j1 + jh) * (y[W_G, r] - y[W_O, r]) ** 2)
        y[W_G, r] = y[W_O, r] = y[W_SR, r] = w

    def _ring_to_hub(self, r: np.ndarray) -> None:
        y, jr, jh = self.y, self.pv('jsr', r), self.pv('j5', r)
        w = (jr * y[W_SR, r] + jh * y[W_O, r]) / (jr + jh)
        self._impact(r, 0.5 * jr * jh / (jr + jh) * (y[W_SR, r] - y[W_O, r]) ** 2)
        y[W_SR, r] = y[W_O, r] = w
        y[PHI_SR, r] = 0.0
        self.stuck[r] = False
        self.ss[r] = _sgn(y[W_G, r] - y[W_O, r])

    def _release_ring_deflection(self, r: np.ndarray) -> None:
        d = self.defl[r]
        on = d != 0.0
        if on.any():
            k = self.pv('kr', r)
            k = k[on] if isinstance(k, np.ndarray) else k
            self._impact(r[on], 0.5 * k * d[on] ** 2)
            self.defl[r[on]] = 0.0

    def _enter(self, r: np.ndarray, phase: int, track: bool = True) -> None:
        self.phase[r] = phase
        if not track:
            return
        ps = self.pstart[phase, r]
        self.pstart[phase, r] = np.where(np.isnan(ps), self.t[r], ps)
        if phase == Phase.SYNCHRONIZATION:
            m = r[np.isnan(self.marks[0, r])]
            self.marks[0, m], self.marks[1, m] = self.y[E_CONE, m], self.y[IMP_SL, m]
        elif phase in (Phase.RING_UNBLOCKING, Phase.CLASH):
            m = r[~np.isnan(self.marks[0, r]) & np.isnan(self.totals[0, r])]
            self.totals[0, m] = self.y[E_CONE, m] - self.marks[0, m]
            self.totals[1, m] = self.y[IMP_SL, m] - self.marks[1, m]

    def _energy(self, r: np.ndarray) -> np.ndarray:
        return bd.energy(self.y[:, r], self.view(r), self.phase[r], self.defl[r], self.elastic,
                         self.offset[r])

    def _finish(self, r: np.ndarray, outcome: str) -> None:
        reports = self._report(self, r, outcome, self._energy(r))
        for run, rep in zip(self.run[r].tolist(), reports):
            self.results[run] = rep
        self.ctl[r] = DONE

    def _clash(self, r: np.ndarray) -> None:
        self._stop_sleeve(r)
        self._enter(r, Phase.CLASH)
        self._finish(r, 'clash')

    def h_shift_start(self, r: np.ndarray, a: np.ndarray) -> None:
        """Start the shift and its tracker (``_h_shift_start``, ``ShiftTracker.start``)."""
        self._enter(r, Phase.FIRST_FREE_FLY, track=False)
        self.t0[r] = self.t[r]
        self.y0[:, r] = self.y[:, r]
        self.en0[r] = self._energy(r)
        self.pstart[:, r] = np.nan
        self.pstart[Phase.FIRST_FREE_FLY, r] = self.t[r]
        for name in ('peak_s', 'peak_k', 'bump', 'ppow'):
            getattr(self, name)[r] = 0.0
        self.tmax[r] = self.y[T_RING, r]
        self.marks[:, r] = self.totals[:, r] = np.nan

    def h_ring_contact(self, r: np.ndarray, a: np.ndarray) -> None:
        """Ring touches the cone (``_h_ring_contact``); a ring not indexed falls back."""
        y = self.y
        self._impact(r, 0.5 * self.pv('carried', r) * y[V_SL, r] ** 2)
        y[X_SR, r] = y[X_SD, r] = self.pv('gap', r)
        free = np.abs(y[PHI_SR, r]) < self.pv('iplay', r)
        self._fall_back(r[free])
        r = r[~free]
        self.ss[r] = _sgn(y[W_G, r] - y[W_O, r])
        self._enter(r, Phase.PRESYNC)

    def h_detent_release(self, r: np.ndarray, a: np.ndarray) -> None:
        """Release the detent (``_h_detent_release``)."""
        self.released[r] = True
        self.y[Y_SD, r] = self.pv('ymax', r)

    def h_ring_chamfer(self, r: np.ndarray, a: np.ndarray) -> None:
        """Block the sleeve on the ring chamfers (``_h_ring_chamfer``, ring on the hub)."""
        self._stop_sleeve(r)
        self.block[r] = self.y[X_SL, r] = self.pv('xrc', r)
        self.dws[r] = self.y[W_G, r] - self.y[W_O, r]
        self._enter(r, Phase.SYNCHRONIZATION)

    def h_slip_zero(self, r: np.ndarray, a: np.ndarray) -> None:
        """Karnopp test at zero slip (``_h_slip_zero``)."""
        self._merge_gear_hub(r)
        self.stuck[r] = True
        _, aux, _ = evaluate(self.y[:, r], Context(self, r))
        slips = ~(np.abs(aux[AUX_TREQ]) <= aux[AUX_CAP])
        rs = r[slips]
        self.stuck[rs] = False
        self.ss[rs] = _sgn(-aux[AUX_TREQ][slips])

    def h_unstick(self, r: np.ndarray, a: np.ndarray) -> None:
        """Let the cone break loose (``_h_unstick``)."""
        self.stuck[r] = False
        self.ss[r] = _sgn(-a[AUX_TREQ])

    def h_locked(self, r: np.ndarray, a: np.ndarray) -> None:
        """Speeds equal and the cone holds (``_h_locked``)."""
        self._enter(r, Phase.RING_UNBLOCKING)

    def h_unblocked(self, r: np.ndarray, a: np.ndarray) -> None:
        """Blocking lost (``_h_unblocked``): clash above the threshold slip, else lock."""
        slip = self.y[W_G, r] - self.y[W_O, r]
        clash = np.abs(slip) > self.pv('clash', r)
        self._clash(r[clash])
        r = r[~clash]
        self._merge_gear_hub(r)
        self.stuck[r] = True
        self.h_locked(r, a)

    def h_sleeve_released(self, r: np.ndarray, a: np.ndarray) -> None:
        """Sleeve force gone (``_h_sleeve_released``)."""
        self._release_ring_deflection(r)
        self._enter(r, Phase.PRESYNC)

    def h_ring_aligned(self, r: np.ndarray, a: np.ndarray) -> None:
        """Sleeve past the ring teeth (``_h_ring_aligned``)."""
        self._ring_to_hub(r)
        self._merge_gear_hub(r)
        self.stuck[r] = True
        self._release_ring_deflection(r)
        self._enter(r, Phase.SECOND_FREE_FLY)

    def h_fall_back(self, r: np.ndarray, a: np.ndarray) -> None:
        """Hand a run to the single-run model (a pull-back: the return to neutral)."""
        self._fall_back(r)

    def h_dog_plane(self, r: np.ndarray, a: np.ndarray) -> None:
        """Dog chamfers reached (``_h_dog_plane``, ``_set_mesh_angle``)."""
        y = self.y
        clash = np.abs(y[W_G, r] - y[W_O, r]) > self.pv('clash', r)
        self._clash(r[clash])
        r = r[~clash]
        angle = self.mesh[r]
        self.mesh_used[r] = angle
        self.offset[r] = angle - (y[TH_O, r] - y[TH_G, r])
        p = self.view(r)
        arc = bd.mesh_arc(p, self.offset[r], y[TH_O, r], y[TH_G, r])
        a_abs = np.abs(arc)
        self.mesh_sit[r] = np.where(a_abs <= p.bl, 0, np.where(
            a_abs > p.edge, 3, np.where(arc > 0.0, 1, 2)))
        self._enter(r, Phase.SECOND_BUMP_START)

    def h_contact(self, r: np.ndarray, a: np.ndarray) -> None:
        """Sleeve meets the dog chamfers (``_h_contact``)."""
        self._enter(r, Phase.GEAR_TURNING)

    def h_chamfers_passed(self, r: np.ndarray, a: np.ndarray) -> None:
        """Dog chamfers passed (``_h_chamfers_passed``)."""
        self._enter(r, Phase.LAST_FREE_FLY)

    def h_end_stop(self, r: np.ndarray, a: np.ndarray) -> None:
        """Sleeve at its end stop: engaged (``_h_end_stop``)."""
        y = self.y
        self._impact(r, bd.contact_energy(y[:, r], self.view(r), self.offset[r]))
        self._stop_sleeve(r)
        y[X_SL, r] = self.pv('travel', r)
        self._merge_gear_hub(r)
        self._enter(r, Phase.ENGAGED)
        self._finish(r, 'engaged')


T = BatchTransitions
HANDLERS = {
    bd.EV_SHIFT_START: T.h_shift_start, bd.EV_RING_CONTACT: T.h_ring_contact,
    bd.EV_DETENT_RELEASE: T.h_detent_release, bd.EV_RING_CHAMFER: T.h_ring_chamfer,
    bd.EV_SLIP_ZERO: T.h_slip_zero, bd.EV_UNSTICK: T.h_unstick, bd.EV_LOCKED: T.h_locked,
    bd.EV_UNBLOCKED: T.h_unblocked, bd.EV_SLEEVE_RELEASED: T.h_sleeve_released,
    bd.EV_RING_ALIGNED: T.h_ring_aligned, bd.EV_CHAMFER_SEP: T.h_fall_back,
    bd.EV_DOG_PLANE: T.h_dog_plane, bd.EV_CONTACT: T.h_contact,
    bd.EV_CHAMFERS_PASSED: T.h_chamfers_passed, bd.EV_END_STOP: T.h_end_stop,
}
