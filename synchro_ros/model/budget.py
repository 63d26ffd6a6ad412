"""
What bounds and checks a run: its substep budget, and the debug mode's invariants.

A run that needs more than ``SUBSTEP_BUDGET_PER_S`` substeps per simulated second
(plus ``SUBSTEP_BUDGET_START``) fails with a message instead of running on: stiff
terms below the step caps of ``derived`` or chattering events.  In debug mode
(``Synchronizer(debug=True)``) samples are stepped one ``advance`` at a time, so the
invariant checker sees every substep.
"""

import os
from typing import Any, List, Optional

import numpy as np

from synchro_ros.model import step_caps, stepper
from synchro_ros.model.invariants import Checker

SUBSTEP_BUDGET_PER_S = 2e6
SUBSTEP_BUDGET_START = 1e4
SAMPLE_CHUNK = 256   # samples per kernel call, so the budget is checked between them


def over_budget(sync: Any) -> bool:
    """Fail ``sync`` if it took more substeps than its budget; return True then."""
    if sync.substeps <= SUBSTEP_BUDGET_START + SUBSTEP_BUDGET_PER_S * sync.t:
        return False
    sync._fail(f'substep budget exceeded: {sync.substeps} substeps for {sync.t:.6f} s '
               f'simulated (more than {SUBSTEP_BUDGET_PER_S:g} per second) in phase '
               f'{sync.phase.public_name}; stiff parameters or chattering events')
    return True


def samples_one_by_one(sync: Any, dt_s: float, knob: np.ndarray, velocity: np.ndarray,
                       k: int, n: int, out: tuple, stop_at_events: bool) -> int:
    """Do ``Synchronizer.advance_samples`` through ``advance`` (debug mode)."""
    events: List[Any] = []
    while k < n:
        sync.advance(dt_s, float(knob[k]), float(velocity[k]))
        events += sync.events
        k += 1
        stepper.record(k, sync.t, sync.y, sync.M, sync.F, *out)
        if sync.status != 'running' or sync.report is not None or \
                (stop_at_events and sync.events):
            break
    sync.events = events
    return k


def debug_mode(debug: Optional[bool]) -> bool:
    """Return the debug flag: ``debug``, else ``SYNCHRO_DEBUG_INVARIANTS`` set (not 0)."""
    if debug is None:
        return os.environ.get('SYNCHRO_DEBUG_INVARIANTS', '') not in ('', '0')
    return bool(debug)


def checker(sync: Any) -> Optional[Checker]:
    """Return a raising invariant checker for ``sync`` in debug mode (else None)."""
    if not sync.debug:
        return None
    chk = Checker(sync.p.sleeve.travel_m, raise_on=True)
    chk.observe(sync.t, sync.y, sync.phase, sync.energy_j())
    return chk


def substep_end(sync: Any, t_end: float) -> float:
    """Return where the next kernel call stops: ``t_end``, or one substep in debug mode."""
    if sync.checker is None:
        return t_end
    h = step_caps.phase_step(int(sync.phase), sync.h_smooth, sync.h_contact, sync.h_held)
    return min(t_end, sync.t + h)


def observe(sync: Any) -> None:
    """Check the invariants at the model's state (debug mode only)."""
    if sync.checker is not None:
        sync.checker.observe(sync.t, sync.y, sync.phase, sync.energy_j())
