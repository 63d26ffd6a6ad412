"""
The synchronizer model: a hybrid automaton stepped in exact increments of time.

``Synchronizer.step(dt_s, command)`` advances exactly ``dt_s`` of simulated time with
RK4 substeps no longer than the phase allows, locates every transition inside the
substep (regula falsi on the guard), switches equations there and continues.  Same
parameters, commands and mesh angle give the same result.  The continuous part is the
compiled kernel of ``dynamics``, ``guards`` and ``stepper`` on the arrays of ``layout``;
this class holds them, runs the event handlers of ``transitions`` and keeps the report.
"""

import math
import random
from typing import Dict, List, Optional

import numpy as np

from synchro_ros.errors import ConfigError, ModelFault
from synchro_ros.model import budget, energy, jit, layout as L, mesh_angle, stepper
from synchro_ros.model.contact import mesh_arc
from synchro_ros.model.derived import model_constants
from synchro_ros.model.dynamics import rhs
from synchro_ros.model.layout import Aux, Cmd, Mode, Par
from synchro_ros.model.params import SynchroParams
from synchro_ros.model.phases import Phase
from synchro_ros.model.report import ShiftTracker
from synchro_ros.model.state import (Command, FORCE_NAMES, InitialState, N_STATE, PhaseEvent,
                                     PHI_SR, StepResult, T_RING, TH_G, TH_O, W_D, W_G, W_O,
                                     W_SR)
from synchro_ros.model.transitions import classify_mesh, EVENTS, GUARD_TABLE, Transitions

MAX_CASCADE = 16
# Slots the Python side writes on every step, as plain ints (indexing a numpy array
# with an IntEnum member costs twice as much).
_KNOB, _VELOCITY, _PHASE = int(Cmd.KNOB_N), int(Cmd.VELOCITY_M_S), int(Mode.PHASE)


def _mode(slot: int, kind: type = bool) -> property:
    """Expose slot ``slot`` of the mode array ``M`` as an attribute of type ``kind``."""
    slot = int(slot)

    def get(self):
        return kind(self.M[slot])

    def put(self, value) -> None:
        self.M[slot] = float(value)
    return property(get, put)


def _aux(slot: int) -> property:
    """Expose slot ``slot`` of the evaluation array ``A`` (read only)."""
    slot = int(slot)
    return property(lambda self: float(self.A[slot]))


class Synchronizer:
    """
    Six-body synchronizer model with all phases, stepped by the caller.

    :param params: model parameters
    :param initial: speeds at reset
    :param mesh_angle_rad: sleeve-to-gap angle at phase 6 in [0, 2*pi/N); None or NaN
        draws it uniformly from a generator seeded with ``seed``
    :param seed: seed of the mesh-angle generator
    :param actuation_mode: ``force`` (knob force through the linkage) or ``velocity``
    :raises ConfigError: for an unknown actuation mode or a mesh angle out of range

    The event handlers are a collaborator, ``transitions``, that acts on this model
    through the interface ``transitions.Host``.
    """

    def __init__(self, params: SynchroParams = None, initial: InitialState = None,
                 mesh_angle_rad: Optional[float] = None, seed: int = 0,
                 actuation_mode: str = 'force', debug: Optional[bool] = None) -> None:
        self.p = params if params is not None else SynchroParams()
        self.debug = budget.debug_mode(debug)
        if actuation_mode not in ('force', 'velocity'):
            raise ConfigError(f'actuation.mode = {actuation_mode!r} is not one of '
                              "['force', 'velocity']")
        self.velocity_mode = actuation_mode == 'velocity'
        self.d, self.h_smooth, self.h_contact, self.h_held, self.P, self.MU = model_constants(
            self.p, self.velocity_mode)
        self.S = np.empty((stepper.N_SCRATCH, N_STATE))
        jit.compile_once_noting((stepper.advance, stepper.advance_samples, rhs), _warm_up)
        self.transitions = Transitions(self, self.p, self.d, self.j_hub_ring)
        self.reset(initial if initial is not None else InitialState(), mesh_angle_rad, seed)

    # ---------------------------------------------------------------- public API
    def reset(self, initial: InitialState = None, mesh_angle_rad: Optional[float] = None,
              seed: Optional[int] = None) -> None:
        """Return to neutral at time 0 with the given (or previous) initial speeds."""
        if initial is not None:
            self.initial = initial
        if seed is not None:
            self.seed = int(seed)
        pitch = self.d.dog_pitch_rad
        if mesh_angle.given(mesh_angle_rad) is not None:
            if not 0.0 <= mesh_angle_rad < pitch:
                raise ConfigError(f'mesh_angle_rad = {mesh_angle_rad} is out of range '
                                  f'[0, {pitch:.6g}) (one dog pitch)')
            self.mesh_angle_rad = float(mesh_angle_rad)
        elif mesh_angle_rad is not None or not hasattr(self, 'mesh_angle_rad'):
            self.mesh_angle_rad = None
        self.rng: Optional[random.Random] = None   # made from the seed at the first draw
        ini = self.initial
        self.M, self.C = np.zeros(L.N_MODES), np.zeros(L.N_CMD)
        self.F, self.A, self.PK = np.zeros(L.N_FORCES), np.zeros(L.N_AUX), np.zeros(L.N_PEAKS)
        self._dy = np.zeros(N_STATE)
        y = np.zeros(N_STATE)
        y[W_G] = ini.input_speed_rad_s
        y[W_O] = y[W_D] = y[W_SR] = ini.output_speed_rad_s
        y[T_RING] = ini.ring_temperature_k if ini.ring_temperature_k is not None else \
            self.p.thermal.oil_temperature_k
        self.y = y
        self.t = 0.0
        self.phase = Phase.NEUTRAL
        self.returning = self.cone_stuck = self.detent_released = False
        self.ring_mode, self.ring_slip_sign = 'hub', 1.0
        self.slip_sign = 1.0 if y[W_G] >= y[W_O] else -1.0
        # Oil between the cones drags the ring to the index position of the slip before
        # any shift (the seed's assumption); with no slip it sits centred.
        self.index_sign = self.slip_sign
        y[PHI_SR] = self.index_sign * self.d.index_play_rad if y[W_G] != y[W_O] else 0.0
        self.mesh_offset_rad = 0.0
        self.mesh_situation = None
        self.mesh_angle_used_rad = None
        self.delta_omega_sync_start = None
        self.block_position_m = self.p.sleeve.ring_chamfer_position_m
        self.ring_deflection_m = 0.0
        self.tracker = ShiftTracker()
        self.status, self.message = 'running', ''
        self.events: List[PhaseEvent] = []
        self.report: Optional[dict] = None
        self.reports: List[dict] = []   # every report of the last step (two may end in one)
        self.substeps = 0
        self.evaluate()
        self.checker = budget.checker(self)

    # Modes of the hybrid automaton, the command and values of the last evaluation,
    # kept in the kernel's arrays (see ``layout``).
    returning = _mode(Mode.RETURNING)
    cone_stuck = _mode(Mode.STUCK)
    detent_released = _mode(Mode.RELEASED)
    on_flank = _mode(Mode.ON_FLANK)
    ring_slip_sign = _mode(Mode.RING_SLIP_SIGN, float)
    slip_sign = _mode(Mode.SLIP_SIGN, float)
    index_sign = _mode(Mode.INDEX_SIGN, float)
    mesh_offset_rad = _mode(Mode.MESH_OFFSET, float)
    block_position_m = _mode(Mode.BLOCK_POS, float)
    ring_deflection_m = _mode(Mode.RING_DEFL, float)
    t_cone_required = _aux(Aux.CONE_REQUIRED)
    cone_static_capacity = _aux(Aux.CONE_STATIC)

    @property
    def knob_force_n(self) -> float:
        """Return the knob force of the current command [N]."""
        return float(self.C[_KNOB])

    @knob_force_n.setter
    def knob_force_n(self, value: float) -> None:
        self.C[_KNOB] = float(value)

    @property
    def j_hub_ring(self) -> float:
        """Return the inertia of the hub with the ring locked to it [kg*m^2]."""
        return float(self.P[Par.JHUB])

    @property
    def phase(self) -> Phase:
        """Return the phase of the hybrid automaton."""
        return self._phase

    @phase.setter
    def phase(self, phase: Phase) -> None:
        self._phase = phase if type(phase) is Phase else Phase(phase)
        self.M[_PHASE] = self._phase

    @property
    def ring_mode(self) -> str:
        """Return how the ring moves: ``hub`` (locked to it), ``free`` or ``gear``."""
        return L.RING_MODES[int(self.M[Mode.RING_MODE])]

    @ring_mode.setter
    def ring_mode(self, mode: str) -> None:
        self.M[Mode.RING_MODE] = L.RING_MODES.index(mode)

    @property
    def f(self) -> Dict[str, float]:
        """Return the forces of physics.md section 3 at the last evaluated state."""
        return dict(zip(FORCE_NAMES, self.F.tolist()))

    def step(self, dt_s: float, command: Command = Command()) -> StepResult:
        """
        Advance exactly ``dt_s`` seconds of simulated time under ``command``.

        :return: the state at the end, the forces there, the transitions in this step
            and the shift report if a shift ended
        :raises ModelFault: when stepping a model that failed before
        :raises ConfigError: for a non-positive or non-finite ``dt_s`` or command
        """
        start = self.substeps
        self.advance(dt_s, command.knob_force_n, command.sleeve_velocity_m_s)
        return StepResult(self.t, self._phase, tuple(self.y.tolist()), self.f, self.events,
                          self.report, self.status, self.message, self.substeps - start,
                          list(self.reports))

    def advance(self, dt_s: float, knob_force_n: float,
                sleeve_velocity_m_s: float = 0.0) -> None:
        """
        Do what ``step`` does without building its result (for loops over many steps).

        Afterwards ``y`` holds the state, ``F`` the forces (in ``FORCE_NAMES``
        order), ``events`` the transitions of this step and ``report``
        the shift report if a shift ended in it (else None).

        :raises ModelFault: when stepping a model that failed before
        :raises ConfigError: for a non-positive or non-finite ``dt_s`` or command
        """
        if self.status == 'failed':
            raise ModelFault(f'cannot step a failed model: {self.message}')
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ConfigError(f'dt_s = {dt_s!r} must be a positive finite number')
        if not (math.isfinite(knob_force_n) and math.isfinite(sleeve_velocity_m_s)):
            name, value = ('knob_force_n', knob_force_n) if not math.isfinite(knob_force_n) \
                else ('sleeve_velocity_m_s', sleeve_velocity_m_s)
            raise ConfigError(f'command {name} = {value!r} is not finite')
        self.C[_KNOB], self.C[_VELOCITY] = knob_force_n, sleeve_velocity_m_s
        self.events, self.report, self.reports = [], None, []
        self._finish(self.t + dt_s)

    def advance_samples(self, dt_s: float, knob_force_n: np.ndarray,
                        sleeve_velocity_m_s: np.ndarray, k: int, n: int, out: tuple,
                        stop_at_events: bool = False) -> int:
        """
        Do ``advance(dt_s, knob_force_n[i], sleeve_velocity_m_s[i])`` for i = k .. n-1.

        Each sample's end time, phase, state and forces go to row i + 1 of ``out`` =
        (times, phases, states, forces) arrays.  Stops early after a sample in which a
        shift report came (``report``), the model failed or, with ``stop_at_events``,
        any transition happened; ``events`` holds the transitions of the samples
        stepped.

        :return: the next sample to step
        :raises ConfigError: for a non-finite command
        """
        if self.status == 'failed':
            raise ModelFault(f'cannot step a failed model: {self.message}')
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ConfigError(f'dt_s = {dt_s!r} must be a positive finite number')
        self.events, self.report, self.reports = [], None, []
        if self.checker:
            return budget.samples_one_by_one(self, dt_s, knob_force_n, sleeve_velocity_m_s, k,
                                             n, out, stop_at_events)
        resume, cascade = -1.0, 0
        while True:
            # At most budget.SAMPLE_CHUNK samples per kernel call, so the budget is checked.
            code, index, t, k, t_end, taken = stepper.advance_samples(
                self.y, self.t, resume, dt_s, k, min(n, k + budget.SAMPLE_CHUNK), knob_force_n,
                sleeve_velocity_m_s, self.h_smooth, self.h_contact, self.h_held, GUARD_TABLE,
                self.P, self.MU, self.M, self.C, self.F, self.A, self.PK, self.S, *out)
            self.t = t
            self.substeps += taken
            if code == stepper.REACHED:
                if k >= n or budget.over_budget(self):
                    return k
                resume = -1.0
                continue
            if budget.over_budget(self):
                self.evaluate()
                stepper.record(k + 1, self.t, self.y, self.M, self.F, *out)
                return k + 1
            if code == stepper.BAD_COMMAND:
                raise ConfigError(f'command at sample {k} = ({knob_force_n[k]!r}, '
                                  f'{sleeve_velocity_m_s[k]!r}) is not finite')
            cascade = cascade + 1 if code == stepper.INSTANT else 0
            self._on_event(code, index, cascade)
            if self.status != 'running' or self.report is not None or stop_at_events:
                self._finish(t_end)     # the rest of this sample, as advance() does
                stepper.record(k + 1, self.t, self.y, self.M, self.F, *out)
                return k + 1
            resume = t_end

    def _finish(self, t_end: float) -> None:
        """Step to ``t_end``; leave F and A evaluated at the end."""
        try:
            current = self._run_to(t_end)
        except (ValueError, OverflowError, ZeroDivisionError) as err:
            self._fail(f'numerical error at t = {self.t:.6f} s: {err}')
            current = False
        if self.status == 'running':
            self.t = t_end
        if not current:
            self.evaluate()

    @property
    def time_s(self) -> float:
        """Return the simulated time since reset [s]."""
        return self.t

    def energy_j(self, y: Optional[np.ndarray] = None) -> float:
        """Return the kinetic plus potential energy of state ``y`` (default: current) [J]."""
        return energy.stored_j(self.y if y is None else np.asarray(y, np.float64), self.P, self.M)

    def contact_energy_j(self, y: np.ndarray) -> float:
        """Return the elastic energy stored in the dog tooth contact [J]."""
        return energy.contact_j(np.asarray(y, dtype=np.float64), self.P, self.M)

    # ---------------------------------------------------------------- stepping
    def _run_to(self, t_end: float) -> bool:
        """
        Run the compiled stepper to ``t_end``, calling the handler of each event.

        :return: True if it stopped at ``t_end`` with ``F`` and ``A`` evaluated there
        """
        cascade = 0
        while t_end - self.t > 1e-12 and self.status == 'running':
            stop = budget.substep_end(self, t_end)   # t_end but in debug mode
            code, index, t, substeps, _ = stepper.advance(
                self.y, self.t, stop, self.h_smooth, self.h_contact, self.h_held, GUARD_TABLE,
                self.P, self.MU, self.M, self.C, self.F, self.A, self.PK, self.S, False)
            self.t = t
            self.substeps += substeps
            budget.observe(self)
            if budget.over_budget(self):
                return False
            if code == stepper.REACHED:
                if t < t_end - 1e-12:
                    continue
                return True
            cascade = cascade + 1 if code == stepper.INSTANT else 0
            self._on_event(code, index, cascade)
            budget.observe(self)
        return False

    def _on_event(self, code: int, index: int, cascade: int) -> None:
        """Run the handler of the event the stepper stopped at (or fail)."""
        if code == stepper.NONFINITE:
            self._fail(f'non-finite state at t = {self.t:.6f} s in phase '
                       f'{self._phase.public_name}')
        elif cascade > MAX_CASCADE:
            self._fail(f'transition cascade did not settle in phase {self._phase.public_name}')
        else:
            # The handler changes modes or state; the stepper evaluates there again.
            EVENTS[self._phase][index][2](self.transitions)
            if not all(map(math.isfinite, self.y.tolist())):
                self._fail(f'non-finite state at t = {self.t:.6f} s in phase '
                           f'{self._phase.public_name}')

    def evaluate(self, y: Optional[np.ndarray] = None) -> None:
        """Evaluate the right-hand side at ``y`` (default: the state): fill F and A."""
        rhs(self.y if y is None else y, self._dy, self.P, self.MU, self.M, self.C, self.F,
            self.A)

    def _fail(self, message: str) -> None:
        self.status, self.message = 'failed', message

    # ------------------------------------------- phase bookkeeping (``transitions.Host``)
    def enter(self, phase: Phase, reason: str) -> None:
        """Switch to ``phase`` at the current time; log it with ``reason``."""
        self.events.append(PhaseEvent(self.t, self.phase, phase, reason))
        self.phase = phase
        self.tracker.on_phase(self)

    def note(self, reason: str) -> None:
        """Record a mode change inside a phase (kept for the shift report's log)."""
        self.tracker.note(self.t, reason)

    def start_shift(self) -> None:
        """Begin tracking a shift for its report."""
        self.tracker.start(self)

    @property
    def shift_active(self) -> bool:
        """Return True while a shift is tracked (its report is pending)."""
        return self.tracker.active

    def finish_shift(self, outcome: str) -> None:
        """End the tracked shift with ``outcome``; its report goes to ``report``."""
        self.report = self.tracker.finish(self, outcome)
        self.reports.append(self.report)

    def _mesh_arc(self, y: np.ndarray) -> float:
        return mesh_arc(np.asarray(y, dtype=np.float64), self.P, self.M)

    def set_mesh_angle(self) -> None:
        """Fix the sleeve-to-gap angle at the dog plane (given, or drawn from the seed)."""
        pitch = self.d.dog_pitch_rad
        angle = self.mesh_angle_rad
        if angle is None:
            self.rng = self.rng or random.Random(self.seed)
            angle = mesh_angle.draw(self.rng, pitch)
        self.mesh_angle_used_rad = angle
        self.mesh_offset_rad = angle - (self.y[TH_O] - self.y[TH_G])
        self.mesh_situation = classify_mesh(self.d, self._mesh_arc(self.y))


def _warm_up() -> None:
    """Compile every kernel entry point (``simulate.warm_up``, imported when needed)."""
    from synchro_ros.model.simulate import warm_up
    warm_up()
