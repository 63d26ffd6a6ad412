"""
Lockstep stepper of many runs: the substep sequence of ``Synchronizer.step``, per run.

Each iteration every live run makes one RK4 evaluation: the trial substep
``min(t_end - t, h_max(phase))`` or the next point of the Illinois regula falsi
(``_locate``) of the event it is locating, with the first stage ``k1`` of its substep
start reused as the single-run model does.  Instant transitions (``_fire_instant``) are
checked at a substep start when anything a guard reads may have changed since the last
guard evaluation (a handler fired, the command changed, the ring deflection moved the
sleeve); otherwise the guards there equal the ones already found non-positive at the end
of the previous substep (the model's "settled" state; at a step start under an unchanged
command its re-check finds the same values, so skipping it changes nothing).
"""

from typing import Callable, Dict, List, Sequence

import numpy as np

from synchro_ros.model import batch_dynamics as bd
from synchro_ros.model.batch_dynamics import (AUX_FPOW, AUX_FS, AUX_GTA, Context, evaluate,
                                              EVENT_TABLE, rk4, View)
from synchro_ros.model.batch_events import (BatchTransitions, BISECT, CHECK, DONE, HANDLERS,
                                            NEW, TRIAL)
from synchro_ros.model.phases import Phase
from synchro_ros.model.state import N_STATE, PHI_SR, T_RING, W_D, W_G, W_O, W_SR, X_SL
from synchro_ros.model.synchronizer import MAX_CASCADE

_LANE_1D = ('t', 't_end', 'knob', 'force', 'rate', 'kstep', 'phase', 'stuck', 'ss', 'released',
            'isg', 'offset', 'defl', 'block', 'ctl', 'h', 'lo', 'hi', 'gl', 'gh', 'side', 'ev',
            'best', 'ncasc',
            'mesh', 'mesh_used', 'mesh_sit', 'dws', 't0', 'en0', 'peak_s', 'peak_k', 'bump',
            'ppow', 'tmax', 'run')
_LANE_2D = ('y', 'k1', 'g0', 'yhi', 'ghi', 'ahi', 'crossed', 'y0', 'pstart', 'marks', 'totals')


class BatchEngine(BatchTransitions):
    """
    Runs of one structural group (linkage kind, friction table length), stepped together.

    :param rows: per-run parameter values, shape ``(n, len(names))`` (``param_row``)
    :param names: their names
    :param elastic: whether the linkage is elastic (has stiffness and mass)
    :param table_len: friction table length (0: slip-linear friction)
    :param w_in_rad_s: initial clutch gear speeds
    :param w_out_rad_s: initial output speeds
    :param t_ring_k: initial ring temperatures
    :param mesh_rad: mesh angle used at the dog plane of each run
    :param force_n: knob force of each run (>= 0)
    :param rate_n_per_s: ramp rate of each run, or None for a step
    :param sample_s: step length of the caller
    :param n_steps: number of steps before giving up
    :param report: ``report(engine, lanes, outcome, energies)`` -> list of report dicts
    """

    def __init__(self, rows: np.ndarray, names: Sequence[str], elastic: object, table_len: int,
                 w_in_rad_s: np.ndarray, w_out_rad_s: np.ndarray, t_ring_k: np.ndarray,
                 mesh_rad: np.ndarray, force_n: np.ndarray, rate_n_per_s: np.ndarray,
                 sample_s: float, n_steps: int, report: Callable) -> None:
        n = rows.shape[0]
        self.elastic, self.table_len = elastic, table_len
        self.scalars: Dict[str, float] = {}
        self.arrays: Dict[str, np.ndarray] = {}
        for k, name in enumerate(names):
            col = rows[:, k]
            if np.all(col == col[0]):
                self.scalars[name] = float(col[0])
            else:
                self.arrays[name] = col.copy()
        self.sample_s, self.n_steps, self._report = sample_s, n_steps, report
        self.results: Dict[int, dict] = {}
        self.fallback: List[int] = []
        self.run = np.arange(n)
        self.y = np.zeros((N_STATE, n))
        self.y[W_G], self.y[W_O] = w_in_rad_s, w_out_rad_s
        self.y[W_D] = self.y[W_SR] = w_out_rad_s
        self.y[T_RING] = t_ring_k
        self.ss = np.where(self.y[W_G] >= self.y[W_O], 1.0, -1.0)
        self.isg = self.ss.copy()
        self.y[PHI_SR] = np.where(self.y[W_G] != self.y[W_O], self.isg * self.pv('iplay'), 0.0)
        self.t, self.kstep = np.zeros(n), np.zeros(n, dtype=np.int64)
        self.force = np.asarray(force_n, dtype=float).copy()
        self.rate = None if rate_n_per_s is None else np.asarray(rate_n_per_s, float).copy()
        self.knob = self._command(self.t)
        self.t_end = self.t + sample_s
        self.phase = np.zeros(n, dtype=np.intp)
        self.stuck, self.released = np.zeros(n, bool), np.zeros(n, bool)
        self.offset, self.defl = np.zeros(n), np.zeros(n)
        self.block = np.full(n, self.pv('xrc'), dtype=float)
        self.ctl = np.full(n, CHECK, dtype=np.int8)
        self.h, self.lo, self.hi = np.zeros(n), np.zeros(n), np.zeros(n)
        self.gl, self.gh, self.side = np.zeros(n), np.zeros(n), np.zeros(n, np.int8)
        self.k1, self.g0 = np.zeros((N_STATE, n)), np.zeros((bd.N_SLOTS, n))
        self.ev, self.best = np.zeros(n, np.intp), np.full(n, -1, np.intp)
        self.ncasc = np.zeros(n, np.int64)
        self.yhi = np.zeros((N_STATE, n))
        self.ghi = np.zeros((bd.N_SLOTS, n))
        self.ahi = np.zeros((bd.N_AUX, n))
        self.crossed = np.zeros((bd.N_SLOTS, n), bool)
        self.mesh = np.asarray(mesh_rad, dtype=float).copy()
        self.mesh_used, self.mesh_sit = np.full(n, np.nan), np.full(n, -1, np.int64)
        self.dws, self.t0, self.en0 = np.full(n, np.nan), np.zeros(n), np.zeros(n)
        self.y0 = np.zeros((N_STATE, n))
        self.pstart = np.full((len(Phase), n), np.nan)
        self.marks, self.totals = np.full((2, n), np.nan), np.full((2, n), np.nan)
        self.peak_s, self.peak_k, self.bump = np.zeros(n), np.zeros(n), np.zeros(n)
        self.ppow, self.tmax = np.zeros(n), np.zeros(n)

    # ---------------------------------------------------------------- helpers
    def pv(self, name: str, lanes: np.ndarray = None) -> object:
        """Return a parameter for ``lanes`` (a float when every run has the same value)."""
        if name in self.scalars:
            return self.scalars[name]
        return self.arrays[name] if lanes is None else self.arrays[name][lanes]

    def view(self, lanes: np.ndarray) -> View:
        """Return the parameters of ``lanes`` as attributes."""
        return View(dict(self.scalars, **{k: v[lanes] for k, v in self.arrays.items()}))

    def _command(self, t: np.ndarray, lanes: np.ndarray = None) -> np.ndarray:
        """Return the knob force at step start ``t`` (``StepProfile``/``RampProfile``)."""
        force = self.force if lanes is None else self.force[lanes]
        if self.rate is None:
            return force.copy()
        rate = self.rate if lanes is None else self.rate[lanes]
        return np.minimum(np.abs(rate) * t, force)

    def run_all(self) -> None:
        """Step every run until its shift ends, it runs out of steps or it falls back."""
        with np.errstate(all='ignore'):
            while True:
                self._checks()
                if not (self.ctl != DONE).any():
                    return
                new = np.flatnonzero(self.ctl == NEW)
                if new.size:
                    ph = self.phase[new]
                    h_max = np.where((ph >= 6) & (ph <= 8), self.pv('hcon', new),
                                     self.pv('hmax', new))
                    self.h[new] = np.minimum(self.t_end[new] - self.t[new], h_max)
                    self.ctl[new] = TRIAL
                trial, bis = self.ctl == TRIAL, self.ctl == BISECT
                h_eval = np.where(trial, self.h, 0.0)
                br = np.flatnonzero(bis)
                if br.size:
                    h_eval[br] = self._illinois_mid(br)
                ctx = Context(self)
                ye = rk4(self.y, h_eval, ctx, self.k1)
                dy, aux, g = evaluate(ye, ctx)
                self._after_eval(ye, dy, aux, g, h_eval, np.flatnonzero(trial), br)
                done = int((self.ctl == DONE).sum())
                if done and done >= max(16, self.ctl.size // 8):
                    self._compress()

    def _illinois_mid(self, r: np.ndarray) -> np.ndarray:
        """Return the next trial point of ``_locate`` (Illinois regula falsi, clamped)."""
        lo, hi, gl, gh = self.lo[r], self.hi[r], self.gl[r], self.gh[r]
        tol = self.pv('tol', r)
        mid = np.where(gh > gl, hi - gh * (hi - lo) / (gh - gl), 0.5 * (lo + hi))
        return np.minimum(np.maximum(mid, lo + 0.25 * tol), hi - 0.25 * tol)

    def _compress(self) -> None:
        keep = self.ctl != DONE
        for name in _LANE_1D:
            arr = getattr(self, name)
            if arr is not None:
                setattr(self, name, arr[keep])
        for name in _LANE_2D:
            setattr(self, name, getattr(self, name)[:, keep])
        self.arrays = {k: v[keep] for k, v in self.arrays.items()}

    # ---------------------------------------------------------------- control flow
    def _checks(self) -> None:
        """Fire instant transitions at substep starts (``_fire_instant``)."""
        while True:
            r = np.flatnonzero(self.ctl == CHECK)
            if not r.size:
                return
            dy, a, g = evaluate(self.y[:, r], Context(self, r))
            pos = g > 0.0
            fire = pos.any(0)
            quiet = r[~fire]
            self.ctl[quiet], self.ncasc[quiet] = NEW, 0
            # The first RK4 stage and the start guards of the coming substep.
            self.k1[:, quiet], self.g0[:, quiet] = dy[:, ~fire], g[:, ~fire]
            rf = r[fire]
            if not rf.size:
                return
            slots = np.argmax(pos[:, fire], 0)
            self.ncasc[rf] += 1
            self._dispatch(rf, EVENT_TABLE[slots, self.phase[rf]], a[:, fire])
            over = rf[(self.ncasc[rf] >= MAX_CASCADE) & (self.ctl[rf] != DONE)]
            self._fall_back(over)

    def _after_eval(self, ye: np.ndarray, dy: np.ndarray, aux: np.ndarray, g: np.ndarray,
                    h_eval: np.ndarray, tr: np.ndarray, br: np.ndarray) -> None:
        pos = g > 0.0
        cross = pos[:, tr].any(0)
        tc, tx = tr[~cross], tr[cross]
        if tc.size:
            self._commit(tc, ye[:, tc], aux[:, tc], self.h[tc], np.full(tc.size, -1))
            settled = tc[self.ctl[tc] == NEW]
            self.k1[:, settled], self.g0[:, settled] = dy[:, settled], g[:, settled]
        adv = [tx]
        starts = [np.zeros(tx.size, np.intp)]
        if tx.size:
            self.crossed[:, tx] = pos[:, tx]
            self.hi[tx], self.best[tx] = self.h[tx], -1
            self._keep_hi(tx, ye, aux, g)
        if br.size:
            gi = g[self.ev[br], br]
            up = gi > 0.0
            bu, bd_ = br[up], br[~up]
            self._keep_hi(bu, ye, aux, g)
            self.hi[bu], self.gh[bu] = h_eval[bu], gi[up]
            self.gl[bu] = np.where(self.side[bu] == 1, self.gl[bu] * 0.5, self.gl[bu])
            self.side[bu] = 1
            self.lo[bd_], self.gl[bd_] = h_eval[bd_], gi[~up]
            self.gh[bd_] = np.where(self.side[bd_] == -1, self.gh[bd_] * 0.5, self.gh[bd_])
            self.side[bd_] = -1
            fin = br[~(self.hi[br] - self.lo[br] > self.pv('tol', br))]
            self.best[fin] = self.ev[fin]
            adv.append(fin)
            starts.append(self.ev[fin] + 1)
        r = np.concatenate(adv)
        if r.size:
            self._advance(r, np.concatenate(starts))

    def _keep_hi(self, r: np.ndarray, ye: np.ndarray, aux: np.ndarray, g: np.ndarray) -> None:
        self.yhi[:, r], self.ahi[:, r], self.ghi[:, r] = ye[:, r], aux[:, r], g[:, r]

    def _advance(self, r: np.ndarray, start: np.ndarray) -> None:
        """Move to the next crossed event (``_first_crossing``'s loop) or commit the best."""
        pending = np.ones(r.size, bool)
        tol = self.pv('tol', r)
        for j in range(bd.N_SLOTS):
            cand = pending & (j >= start) & self.crossed[j, r] & (self.ghi[j, r] > 0.0)
            if not cand.any():
                continue
            go = cand & (self.hi[r] > tol)
            self.best[r[cand & ~go]] = j
            rb = r[go]
            self.ctl[rb], self.ev[rb], self.lo[rb], self.side[rb] = BISECT, j, 0.0, 0
            self.gl[rb] = np.minimum(self.g0[j, rb], 0.0)
            self.gh[rb] = self.ghi[j, rb]
            pending &= ~go
        rc = r[pending]
        if rc.size:
            self._commit(rc, self.yhi[:, rc], self.ahi[:, rc], self.hi[rc], self.best[rc])

    def _commit(self, r: np.ndarray, yc: np.ndarray, ac: np.ndarray, hc: np.ndarray,
                slot: np.ndarray) -> None:
        """End a substep (``_substep`` after the RK4 and the event search)."""
        y = self.y
        y[:, r] = yc
        self.t[r] = self.t[r] + hc
        ph = self.phase[r]
        fs = ac[AUX_FS]
        act = ph != 0
        if act.any():
            ra = r[act]
            sy = ra[ph[act] == 3]
            if sy.size:
                self.peak_s[sy] = np.maximum(self.peak_s[sy], fs[act][ph[act] == 3])
                self.peak_k[sy] = np.maximum(self.peak_k[sy], self.knob[sy])
            dog = (ph[act] >= 6) & (ph[act] <= 8)
            if dog.any():
                rd = ra[dog]
                self.bump[rd] = np.maximum(self.bump[rd], ac[AUX_GTA][act][dog])
            self.ppow[ra] = np.maximum(self.ppow[ra], ac[AUX_FPOW][act])
            self.tmax[ra] = np.maximum(self.tmax[ra], y[T_RING, ra])
        kr = self.pv('kr', r)
        dm = (ph == 3) & (np.asarray(kr) > 0.0)
        if dm.any():
            rr = r[dm]
            k = kr[dm] if isinstance(kr, np.ndarray) else kr
            new = np.maximum(fs[dm], 0.0) / k
            old = self.defl[rr]
            y[bd.E_IN, rr] = y[bd.E_IN, rr] + 0.5 * k * (new + old) * (new - old)
            self.defl[rr] = new
            y[X_SL, rr] = self.block[rr] + new
        hit = slot >= 0
        if hit.any():
            self._dispatch(r[hit], EVENT_TABLE[slot[hit], ph[hit]], ac[:, hit])
        bad = ~np.isfinite(y[:, r]).all(0) & (self.ctl[r] != DONE)
        self._fall_back(r[bad])
        live = self.ctl[r] != DONE
        self._next(r[live], (hit | dm)[live])

    def _next(self, r: np.ndarray, dirty: np.ndarray) -> None:
        """Continue the step, or close it and start the next one (``step``'s loop)."""
        rem = self.t_end[r] - self.t[r] > 1e-12
        rc = r[rem]
        self.ctl[rc] = np.where(dirty[rem], CHECK, NEW)
        re, de = r[~rem], dirty[~rem]
        if not re.size:
            return
        self.t[re] = self.t_end[re]
        self.kstep[re] += 1
        out = self.kstep[re] >= self.n_steps
        self.ctl[re[out]] = DONE          # no report within the duration
        re, de = re[~out], de[~out]
        knob = self._command(self.t[re], re)
        changed = knob != self.knob[re]
        self.knob[re] = knob
        self.t_end[re] = self.t[re] + self.sample_s
        self.ctl[re] = np.where(de | changed, CHECK, NEW)

    def _fall_back(self, r: np.ndarray) -> None:
        if r.size:
            self.fallback.extend(self.run[r].tolist())
            self.ctl[r] = DONE

    # ---------------------------------------------------------------- handlers
    def _dispatch(self, r: np.ndarray, evs: np.ndarray, a: np.ndarray) -> None:
        for ev in np.unique(evs):
            sel = evs == ev
            HANDLERS[ev](self, r[sel], a[:, sel])
