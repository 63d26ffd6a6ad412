"""
The synchronizer model: a hybrid automaton stepped in exact increments of time.

``Synchronizer.step(dt_s, command)`` advances exactly ``dt_s`` of simulated time with
RK4 substeps no longer than the phase allows, locates every transition inside the
substep (bisection on the guard), switches equations there and continues.  Same
parameters, commands and mesh angle give the same result.
"""

import math
import random
from typing import List, Optional

from synchro_ros.errors import ConfigError, ModelFault
from synchro_ros.model import contact
from synchro_ros.model.derived import Derived
from synchro_ros.model.dynamics import Dynamics
from synchro_ros.model.params import SynchroParams
from synchro_ros.model.phases import Phase
from synchro_ros.model.report import ShiftTracker
from synchro_ros.model.state import (Command, E_IN, InitialState, N_STATE, PhaseEvent,
                                     PHI_SR, StepResult, T_RING, TH_D, TH_G, TH_O, V_FK, V_SL,
                                     W_D, W_G, W_O, W_SR, X_FK, X_SL, Y_SD)
from synchro_ros.model.transitions import classify_mesh, EVENTS, Transitions, wrap_angle

MAX_CASCADE = 16
_CONTACT_PHASES = (Phase.SECOND_BUMP_START, Phase.GEAR_TURNING, Phase.LAST_FREE_FLY)


class Synchronizer(Dynamics, Transitions):
    """
    Six-body synchronizer model with all phases, stepped by the caller.

    :param params: model parameters
    :param initial: speeds at reset
    :param mesh_angle_rad: sleeve-to-gap angle at phase 6 in [0, 2*pi/N); None or NaN
        draws it uniformly from a generator seeded with ``seed``
    :param seed: seed of the mesh-angle generator
    :param actuation_mode: ``force`` (knob force through the linkage) or ``velocity``
    :raises ConfigError: for an unknown actuation mode or a mesh angle out of range
    """

    def __init__(self, params: SynchroParams = None, initial: InitialState = None,
                 mesh_angle_rad: Optional[float] = None, seed: int = 0,
                 actuation_mode: str = 'force') -> None:
        self.p = params if params is not None else SynchroParams()
        self.d = Derived(self.p)
        if actuation_mode not in ('force', 'velocity'):
            raise ConfigError(f'actuation.mode = {actuation_mode!r} is not one of '
                              "['force', 'velocity']")
        self.velocity_mode = actuation_mode == 'velocity'
        self.h_smooth, self.h_contact = self.d.steps_s(self.velocity_mode)
        self.j_hub_ring = self.p.output.inertia_kgm2 + self.p.ring.inertia_kgm2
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
        if mesh_angle_rad is not None and math.isfinite(mesh_angle_rad):
            if not 0.0 <= mesh_angle_rad < pitch:
                raise ConfigError(f'mesh_angle_rad = {mesh_angle_rad} is out of range '
                                  f'[0, {pitch:.6g}) (one dog pitch)')
            self.mesh_angle_rad = float(mesh_angle_rad)
        elif mesh_angle_rad is not None or not hasattr(self, 'mesh_angle_rad'):
            self.mesh_angle_rad = None
        self.rng = random.Random(self.seed)
        ini = self.initial
        y = [0.0] * N_STATE
        y[W_G], y[W_O], y[W_D] = ini.input_speed_rad_s, ini.output_speed_rad_s, \
            ini.output_speed_rad_s
        y[W_SR] = ini.output_speed_rad_s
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
        self.knob_force_n = self.sleeve_velocity_cmd = 0.0
        self.chamfer_force = self.index_torque = 0.0
        self.tracker = ShiftTracker()
        self.status, self.message = 'running', ''
        self._events: List[PhaseEvent] = []
        self._report = None
        self.substeps = 0
        self._settled = False
        self._eval(self.y)

    def step(self, dt_s: float, command: Command = Command()) -> StepResult:
        """
        Advance exactly ``dt_s`` seconds of simulated time under ``command``.

        :return: the state at the end, the forces there, the transitions in this step
            and the shift report if a shift ended
        :raises ModelFault: when stepping a model that failed before
        :raises ConfigError: for a non-positive or non-finite ``dt_s`` or command
        """
        if self.status == 'failed':
            raise ModelFault(f'cannot step a failed model: {self.message}')
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ConfigError(f'dt_s = {dt_s!r} must be a positive finite number')
        for name in ('knob_force_n', 'sleeve_velocity_m_s'):
            if not math.isfinite(getattr(command, name)):
                raise ConfigError(f'command {name} = {getattr(command, name)!r} is not finite')
        self.knob_force_n = float(command.knob_force_n)
        self.sleeve_velocity_cmd = float(command.sleeve_velocity_m_s)
        self._events, self._report = [], None
        self._settled = False      # a new command: guards must be checked again
        t_end = self.t + dt_s
        start = self.substeps
        try:
            while t_end - self.t > 1e-12 and self.status == 'running':
                self._substep(t_end)
        except (ValueError, OverflowError, ZeroDivisionError) as err:
            self._fail(f'numerical error at t = {self.t:.6f} s: {err}')
        if self.status == 'running':
            self.t = t_end
        self._eval(self.y)
        return StepResult(self.t, self.phase, tuple(self.y), dict(self.f), self._events,
                          self._report, self.status, self.message, self.substeps - start)

    @property
    def time_s(self) -> float:
        """Return the simulated time since reset [s]."""
        return self.t

    def energy_j(self, y: Optional[List[float]] = None) -> float:
        """Return the kinetic plus potential energy of state ``y`` (default: current) [J]."""
        y = self.y if y is None else y
        p, d = self.p, self.d
        ke = 0.5 * (p.input.inertia_kgm2 * y[W_G] ** 2 + p.output.inertia_kgm2 * y[W_O] ** 2
                    + p.driveline.inertia_kgm2 * y[W_D] ** 2 + p.ring.inertia_kgm2 * y[W_SR] ** 2)
        m = d.sleeve_mass_kg
        if self.phase == Phase.FIRST_FREE_FLY and not self.returning:
            m += d.carried_mass_kg
        elastic = d.elastic_linkage and not self.velocity_mode
        ke += 0.5 * m * y[V_SL] ** 2 + 0.5 * p.linkage.mass_kg * y[V_FK] ** 2 * elastic
        pe = 0.5 * p.driveline.stiffness_nm_per_rad * (y[TH_O] - y[TH_D]) ** 2
        y0 = p.detent.preload_compression_m
        pe += 0.5 * d.detent_nk * ((y0 + y[Y_SD]) ** 2 - y0 ** 2)
        if elastic:
            pe += 0.5 * p.linkage.stiffness_n_per_m * (y[X_FK] - y[X_SL]) ** 2
        if self.ring_deflection_m:
            pe += 0.5 * p.ring.axial_stiffness_n_per_m * self.ring_deflection_m ** 2
        if self.phase in _CONTACT_PHASES:
            pe += self.contact_energy_j(y)
        return ke + pe

    def contact_energy_j(self, y: List[float]) -> float:
        """Return the elastic energy stored in the dog tooth contact [J]."""
        pen = contact.penetration(self.d, y[X_SL] - self.p.sleeve.gear_chamfer_position_m,
                                  self._mesh_arc(y))[0]
        return 0.5 * self.p.gear.contact_stiffness_n_per_m * pen * pen if pen > 0.0 else 0.0

    # ---------------------------------------------------------------- stepping
    def _substep(self, t_end: float) -> None:
        # Guards are known to be <= 0 after a substep that crossed none ("settled"),
        # under the same command and modes; then the end state's derivative is reused
        # as the next first RK4 stage.
        if not self._settled:
            self._fire_instant()
            if self.status != 'running':
                return
        h_max = self.h_contact if self.phase in _CONTACT_PHASES else self.h_smooth
        h = min(t_end - self.t, h_max)
        y0 = self.y
        y1 = self._rk4(y0, h)
        hit = self._first_crossing(y0, y1, h)
        if hit is not None:
            h, y1, handler = hit
            self._eval(y1)
        self.y = y1
        self.t += h
        self.substeps += 1
        moved = self._after_substep(h)
        self._settled = hit is None and not moved
        if hit is not None:
            handler(self)
            self._eval(self.y)
        if not all(map(math.isfinite, self.y)):
            self._fail(f'non-finite state at t = {self.t:.6f} s in phase {self.phase.public_name}')

    def _rk4(self, y: List[float], h: float, k1: Optional[List[float]] = None) -> List[float]:
        if k1 is None:
            k1 = self._dy if self._settled and self._dy_at is y else self._rhs(y)
        self._k1 = k1
        k2 = self._rhs([a + 0.5 * h * b for a, b in zip(y, k1)])
        k3 = self._rhs([a + 0.5 * h * b for a, b in zip(y, k2)])
        k4 = self._rhs([a + h * b for a, b in zip(y, k3)])
        h6 = h / 6.0
        return [a + h6 * (b + 2.0 * (c + e) + g) for a, b, c, e, g in zip(y, k1, k2, k3, k4)]

    def _guards(self, y: List[float]) -> List[float]:
        self._eval(y)
        return [g(self, y) for _, g, _ in EVENTS[self.phase]]

    def _first_crossing(self, y0: List[float], y1: List[float], h: float):
        """Locate the earliest guard crossing in (0, h]; None if no guard crosses."""
        g1 = self._guards(y1)
        crossed = [i for i, g in enumerate(g1) if g > 0.0]
        if not crossed:
            return None
        k1 = self._k1
        g0 = self._guards(y0)
        best = None
        for i in crossed:
            hi, y_hi, g_hi = h, y1, g1[i]
            if best is not None:
                hi, y_hi = best[0], best[1]
                g_hi = self._guards(y_hi)[i]
                if g_hi <= 0.0:
                    continue
            hi, y_hi = self._locate(y0, k1, i, min(g0[i], 0.0), hi, y_hi, g_hi)
            best = (hi, y_hi, EVENTS[self.phase][i][2])
        return best

    def _locate(self, y0: List[float], k1: List[float], i: int, g_lo: float, hi: float,
                y_hi: List[float], g_hi: float):
        """Shrink (0, hi] around the crossing of guard ``i`` (Illinois regula falsi)."""
        tol = self.p.numerics.event_tolerance_s
        lo, side = 0.0, 0
        while hi - lo > tol:
            mid = hi - g_hi * (hi - lo) / (g_hi - g_lo) if g_hi > g_lo else 0.5 * (lo + hi)
            # Stay inside and close the bracket from both sides.
            mid = min(max(mid, lo + 0.25 * tol), hi - 0.25 * tol)
            y_mid = self._rk4(y0, mid, k1)
            g = self._guards(y_mid)[i]
            if g > 0.0:
                hi, y_hi, g_hi = mid, y_mid, g
                g_lo = g_lo * 0.5 if side == 1 else g_lo
                side = 1
            else:
                lo, g_lo = mid, g
                g_hi = g_hi * 0.5 if side == -1 else g_hi
                side = -1
        return hi, y_hi

    def _fire_instant(self) -> None:
        """Apply every transition whose guard is already positive (command changes)."""
        for _ in range(MAX_CASCADE):
            guards = self._guards(self.y)
            fired = next((i for i, g in enumerate(guards) if g > 0.0), None)
            if fired is None or self.status != 'running':
                return
            EVENTS[self.phase][fired][2](self)
        self._fail(f'transition cascade did not settle in phase {self.phase.public_name}')

    def _after_substep(self, h: float) -> bool:
        """Apply quasi-static constraints and update the report; return True if y moved."""
        y, p = self.y, self.p
        self.tracker.update(self, h)
        if self.phase == Phase.SYNCHRONIZATION and p.ring.axial_stiffness_n_per_m > 0.0:
            # Quasi-static ring deflection moves the blocked sleeve; book its work.
            new = max(self.fs, 0.0) / p.ring.axial_stiffness_n_per_m
            old = self.ring_deflection_m
            y[E_IN] += 0.5 * p.ring.axial_stiffness_n_per_m * (new + old) * (new - old)
            self.ring_deflection_m = new
            y[X_SL] = self.block_position_m + new
            return True
        return False

    def _eval(self, y: List[float]) -> None:
        self._dy, self._dy_at = self._rhs(y), y

    def _fail(self, message: str) -> None:
        self.status, self.message = 'failed', message

    # ---------------------------------------------------------------- phase bookkeeping
    def _enter(self, phase: Phase, reason: str) -> None:
        self._events.append(PhaseEvent(self.t, self.phase, phase, reason))
        self.phase = phase
        self.tracker.on_phase(self)

    def _note(self, reason: str) -> None:
        """Record a mode change inside a phase (kept for the shift report's log)."""
        self.tracker.note(self.t, reason)

    def _finish_shift(self, outcome: str) -> None:
        self._report = self.tracker.finish(self, outcome)

    def _mesh_arc(self, y: List[float]) -> float:
        angle = wrap_angle(y[TH_O] - y[TH_G] + self.mesh_offset_rad, self.d.dog_pitch_rad)
        return self.p.chamfer.gear_radius_m * angle

    def _set_mesh_angle(self) -> None:
        pitch = self.d.dog_pitch_rad
        angle = self.mesh_angle_rad
        if angle is None:
            angle = self.rng.uniform(0.0, pitch)
        self.mesh_angle_used_rad = angle
        self.mesh_offset_rad = angle - (self.y[TH_O] - self.y[TH_G])
        self.mesh_situation = classify_mesh(self.d, self._mesh_arc(self.y))
