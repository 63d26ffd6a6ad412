"""
Invariants of the model: what must hold after every substep of every run.

Pure functions of the state vector, the phase and a few parameters, so the same
checks run in the tests (the property fuzz, the reproducers) and, when
``Synchronizer(debug=True)`` (or ``SYNCHRO_DEBUG_INVARIANTS=1``), after every substep
of the model itself:

- every state is finite;
- the sleeve stays inside its travel, [-eps, travel + eps];
- every dissipation ledger (cone work, drag, contact friction, damping, impacts) never
  decreases;
- the energy balance closes: input work = energy change + losses, within ``tol``;
- the phases follow the automaton's order (``ALLOWED``).

``check_state`` and ``check_step`` return a list of ``Violation`` (empty when all
hold); ``InvariantError`` carries them when a checker is asked to raise.
"""

from dataclasses import dataclass
import math
from typing import Dict, FrozenSet, List, Optional, Sequence

from synchro_ros.model.phases import Phase
from synchro_ros.model.state import E_CONE, E_DAMP, E_DRAG, E_FRIC, E_IMPACT, E_IN, X_SL

SLEEVE_EPS_M = 1e-4          # sleeve travel tolerance (penalty contacts, event tolerance)
LEDGER_EPS_J = 1e-9          # absolute tolerance of a non-decreasing ledger
ENERGY_TOL = 1e-2            # relative energy-balance tolerance of the invariant
LEDGERS: Dict[str, int] = {
    'cone_friction_work_j': E_CONE, 'drag_loss_j': E_DRAG,
    'contact_friction_loss_j': E_FRIC, 'damping_loss_j': E_DAMP, 'impact_loss_j': E_IMPACT,
}

_P = Phase
# Transitions of the automaton (``transitions.EVENTS``); any shifting phase may also
# go back to first_free_fly (pull-back), to neutral (the neutral stop) or on to clash.
ALLOWED: Dict[Phase, FrozenSet[Phase]] = {
    _P.NEUTRAL: frozenset({_P.FIRST_FREE_FLY}),
    _P.FIRST_FREE_FLY: frozenset({_P.PRESYNC, _P.NEUTRAL}),
    _P.PRESYNC: frozenset({_P.SYNCHRONIZATION, _P.SECOND_FREE_FLY}),
    _P.SYNCHRONIZATION: frozenset({_P.RING_UNBLOCKING, _P.PRESYNC}),
    _P.RING_UNBLOCKING: frozenset({_P.SECOND_FREE_FLY, _P.SYNCHRONIZATION}),
    _P.SECOND_FREE_FLY: frozenset({_P.SECOND_BUMP_START}),
    _P.SECOND_BUMP_START: frozenset({_P.GEAR_TURNING, _P.LAST_FREE_FLY}),
    _P.GEAR_TURNING: frozenset({_P.LAST_FREE_FLY}),
    _P.LAST_FREE_FLY: frozenset({_P.ENGAGED}),
    _P.ENGAGED: frozenset({_P.FIRST_FREE_FLY}),
    _P.CLASH: frozenset({_P.FIRST_FREE_FLY}),
}
_ANY_SHIFTING = frozenset({_P.FIRST_FREE_FLY, _P.CLASH, _P.NEUTRAL})


@dataclass(frozen=True)
class Violation:
    """One invariant that does not hold: its name, where and by how much."""

    name: str        # finite, sleeve_travel, ledger:<name>, energy_balance, phase_order
    time_s: float
    detail: str


class InvariantError(AssertionError):
    """The model broke an invariant (debug mode, tests)."""

    def __init__(self, violations: Sequence[Violation]) -> None:
        self.violations = list(violations)
        super().__init__('; '.join(f'{v.name} at t = {v.time_s:.6g} s: {v.detail}'
                                   for v in self.violations))


def phase_step_allowed(old: Phase, new: Phase) -> bool:
    """Return True if the automaton may go from phase ``old`` to ``new``."""
    if old == new:
        return True
    if new in _ANY_SHIFTING and _P.NEUTRAL < old < _P.ENGAGED:
        return True
    return new in ALLOWED[old]


def check_state(y: Sequence[float], t: float, travel_m: float,
                eps_m: float = SLEEVE_EPS_M) -> List[Violation]:
    """Return the violations of the state-only invariants (finite, sleeve travel)."""
    out = []
    bad = [i for i, v in enumerate(y) if not math.isfinite(v)]
    if bad:
        out.append(Violation('finite', t, f'non-finite state slots {bad}'))
        return out
    x = y[X_SL]
    if not -eps_m <= x <= travel_m + eps_m:
        out.append(Violation('sleeve_travel', t, f'sleeve at {x:.6g} m outside '
                             f'[{-eps_m:g}, {travel_m + eps_m:.6g}] m'))
    return out


def check_step(y0: Sequence[float], y1: Sequence[float], t: float) -> List[Violation]:
    """Return the ledgers that decreased from state ``y0`` to ``y1``."""
    out = []
    for name, i in LEDGERS.items():
        a, b = y0[i], y1[i]
        if math.isfinite(a) and math.isfinite(b) and b < a - LEDGER_EPS_J - 1e-9 * abs(a):
            out.append(Violation(f'ledger:{name}', t, f'decreased by {a - b:.3g} J'))
    return out


def energy_residual(y0: Sequence[float], e0: float, y1: Sequence[float], e1: float) -> float:
    """Return |W_in - dE - losses| / (|W_in| + losses) from state 0 to state 1."""
    work_in = y1[E_IN] - y0[E_IN]
    losses = sum(y1[i] - y0[i] for i in LEDGERS.values())
    scale = abs(work_in) + abs(losses)
    resid = work_in - (e1 - e0) - losses
    return abs(resid) / scale if scale > 0.0 else abs(resid)


class Checker:
    """
    Follow one model and check every invariant at each ``observe`` call.

    :param travel_m: sleeve travel (``model.sleeve.travel_m``)
    :param energy_tol: relative energy-balance tolerance (checked from the first
        observed state, once more than ``min_scale_j`` has flowed)
    :param raise_on: raise ``InvariantError`` at the first violation (else collect)
    """

    def __init__(self, travel_m: float, energy_tol: float = ENERGY_TOL,
                 raise_on: bool = False, min_scale_j: float = 1e-6) -> None:
        self.travel_m, self.energy_tol = travel_m, energy_tol
        self.raise_on, self.min_scale_j = raise_on, min_scale_j
        self.violations: List[Violation] = []
        self._y0: Optional[List[float]] = None
        self._e0 = 0.0
        self._prev: Optional[List[float]] = None
        self._phase: Optional[Phase] = None

    def observe(self, t: float, y: Sequence[float], phase: Phase, energy_j: float) -> None:
        """Check the state ``y`` in ``phase`` (kinetic + potential energy ``energy_j``)."""
        y = list(y)
        found = check_state(y, t, self.travel_m)
        if self._prev is not None and not found:
            found += check_step(self._prev, y, t)
            if not phase_step_allowed(self._phase, phase):
                found.append(Violation('phase_order', t, f'{self._phase.public_name} -> '
                                       f'{phase.public_name}'))
            found += self._energy(t, y, energy_j)
        if self._y0 is None and not found:
            self._y0, self._e0 = y, energy_j
        self._prev, self._phase = y, Phase(phase)
        self._report(found)

    def _energy(self, t: float, y: List[float], energy_j: float) -> List[Violation]:
        y0 = self._y0
        if y0 is None or not math.isfinite(energy_j):
            return []
        flow = abs(y[E_IN] - y0[E_IN]) + sum(y[i] - y0[i] for i in LEDGERS.values())
        if flow < self.min_scale_j:
            return []
        err = energy_residual(y0, self._e0, y, energy_j)
        if err > self.energy_tol:
            return [Violation('energy_balance', t, f'relative error {err:.3g}')]
        return []

    def _report(self, found: List[Violation]) -> None:
        if not found:
            return
        self.violations.extend(found)
        if self.raise_on:
            raise InvariantError(found)

    def names(self) -> FrozenSet[str]:
        """Return the names of the invariants broken so far."""
        return frozenset(v.name.split(':')[0] if v.name.startswith('ledger') else v.name
                         for v in self.violations)
