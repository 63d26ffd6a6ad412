"""
The model's stepping against scipy ``solve_ivp`` on the same equations, same accuracy.

The synchronization phase of the default car shift (cone friction, drag, oil film,
elastic driveline with vehicle inertia) is integrated from the same start state by
the model at its default accuracy (RK4 substeps of 1 ms, events located to 1e-8 s;
keeping every 1 ms sample, either inside the kernel or one ``advance`` call per
sample, or per 10 ms) and by
``solve_ivp`` with RK45 and LSODA at the loosest tolerance whose sync time is within
0.1 % of a tight reference.  Printed side by side: sync-time error and wall time,
and the model's speed-up over each solver.

Run: ``.venv/bin/python benchmarks/bench_solver.py``
"""

import copy
import math
import pathlib
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from synchro_ros.io.config import load_preset  # noqa: E402
from synchro_ros.model import Command, Phase, Synchronizer  # noqa: E402
from synchro_ros.model.derived import Derived  # noqa: E402
from synchro_ros.model.dynamics import SMOOTH_OMEGA_RAD_S  # noqa: E402
from synchro_ros.model.state import (FORCE_NAMES, N_STATE, TH_D, TH_O, W_D, W_G,  # noqa: E402
                                     W_O)

KNOB_N = 70.0


def sync_start() -> Synchronizer:
    """Return the default car model at the start of synchronization."""
    pr = load_preset('passenger_car', {'linkage.stiffness_n_per_m': 0.0})
    sync = Synchronizer(pr.params, pr.initial, 0.05)
    while sync.phase != Phase.SYNCHRONIZATION:
        sync.step(1e-4, Command(KNOB_N))
    return sync


def rhs_factory(sync: Synchronizer):
    """Return f(t, y) of the synchronization phase for y = [wg, wo, dtheta, wd]."""
    p, d = sync.p, Derived(sync.p)
    j1, jh, jd = p.input.inertia_kgm2, sync.j_hub_ring, p.driveline.inertia_kgm2
    t_cone = d.mu0 * d.force_gain * KNOB_N * d.cone_capacity_m
    c1, t1 = p.input.drag_viscous_nms, p.input.drag_coulomb_nm
    c5, t5 = p.output.drag_viscous_nms, p.output.drag_coulomb_nm
    cf, k, c = p.cone.oil_film_drag_nms, p.driveline.stiffness_nm_per_rad, \
        p.driveline.damping_nms_per_rad
    sign0 = math.copysign(1.0, sync.y[W_G] - sync.y[W_O])

    def f(t, y):
        wg, wo, dth, wd = y
        slip = wg - wo
        tc = t_cone * sign0          # the slip direction of the phase, as in the model
        tdr = k * dth + c * (wo - wd)
        dg = (-c1 * wg - t1 * math.tanh(wg / SMOOTH_OMEGA_RAD_S) - cf * slip - tc) / j1
        do = (-c5 * wo - t5 * math.tanh(wo / SMOOTH_OMEGA_RAD_S) + cf * slip + tc - tdr) / jh
        return [dg, do, wo - wd, tdr / jd]

    def locked(t, y):
        return y[0] - y[1]
    locked.terminal = True
    return f, locked


def solve(f, event, y0, method, rtol):
    """Return the time of lock-up from ``solve_ivp``."""
    out = solve_ivp(f, (0.0, 2.0), y0, method=method, rtol=rtol, atol=rtol * 1e-3,
                    events=event)
    return out.t_events[0][0]


def timed(fn, repeat=20, setup=lambda: None):
    """Return (result, best wall time over ``repeat`` runs of ``fn(setup())``)."""
    best, value = math.inf, None
    for _ in range(repeat):
        arg = setup()
        t0 = time.perf_counter()
        value = fn(arg)
        best = min(best, time.perf_counter() - t0)
    return value, best


def model_sync_time(sync: Synchronizer, dt_s: float) -> float:
    """Step the model through synchronization in steps of ``dt_s``; return its duration."""
    t_start = sync.t          # the solvers start from this state too
    while sync.phase == Phase.SYNCHRONIZATION:
        sync.advance(dt_s, KNOB_N)
    return sync.tracker.phase_start['ring_unblocking'] - t_start


def model_sync_time_sampled(sync: Synchronizer) -> float:
    """Let the kernel step and record 1 ms samples until synchronization ends."""
    n = 1000
    out = (np.empty(n + 1), np.empty(n + 1, dtype=np.int64), np.empty((n + 1, N_STATE)),
           np.empty((n + 1, len(FORCE_NAMES))))
    knob, velocity = np.full(n, KNOB_N), np.zeros(n)
    t_start, k = sync.t, 0
    while sync.phase == Phase.SYNCHRONIZATION:
        k = sync.advance_samples(1e-3, knob, velocity, k, n, out, stop_at_events=True)
    return sync.tracker.phase_start['ring_unblocking'] - t_start


def main() -> None:
    """Print the comparison."""
    start = sync_start()
    y = start.y
    y0 = np.array([y[W_G], y[W_O], y[TH_O] - y[TH_D], y[W_D]])
    f, event = rhs_factory(start)
    t_ref = solve(f, event, y0, 'LSODA', 1e-12)
    # The model's internal RK4 substep is 1 ms either way; dt_s is how often the caller
    # takes the state (1 ms: every substep, as the twin at 1 kHz).
    fresh = lambda: copy.deepcopy(start)  # noqa: E731
    rows = [('model, 1 ms samples kept by the kernel', *timed(model_sync_time_sampled,
                                                              setup=fresh))]
    rows += [(f'model, advance() calls of {dt * 1e3:g} ms',
              *timed(lambda s, dt=dt: model_sync_time(s, dt), setup=fresh)) for dt in (1e-3, 1e-2)]
    for method in ('RK45', 'LSODA'):
        for rtol in (1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 1e-6, 1e-7, 1e-8):
            t = solve(f, event, y0, method, rtol)
            if abs(t / t_ref - 1.0) <= 1e-3:
                break
        rows.append((f'solve_ivp {method} rtol={rtol:g}',
                     *timed(lambda _, m=method, r=rtol: solve(f, event, y0, m, r))))
    print(f'synchronization phase, reference sync time {t_ref * 1e3:.4f} ms (LSODA 1e-12)')
    model_wall = rows[0][2]
    for name, t, wall in rows:
        print(f'  {name:42s} sync {t * 1e3:9.4f} ms  error {t / t_ref - 1:+.2e}  '
              f'wall {wall * 1e3:7.3f} ms  model speed-up {wall / model_wall:6.1f}x')


if __name__ == '__main__':
    main()
