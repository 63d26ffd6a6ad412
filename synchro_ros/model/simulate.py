"""Offline simulation of one shift: force profiles, time series, events and report."""

from collections.abc import Sequence
from dataclasses import dataclass, field
import math
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

from synchro_ros.errors import ConfigError
from synchro_ros.model.layout import N_FORCES
from synchro_ros.model.params import SynchroParams
from synchro_ros.model.phases import Phase
from synchro_ros.model.scenario import Scenario
from synchro_ros.model.state import (Command, FORCE_NAMES, InitialState, N_STATE,
                                     PhaseEvent, STATE_NAMES)
from synchro_ros.model.stepper import record
from synchro_ros.model.synchronizer import Synchronizer

Profile = Callable[[float, Phase], Command]


@dataclass(frozen=True)
class StepProfile:
    """Knob force ``force_n`` from t = 0."""

    force_n: float

    def __call__(self, t_s: float, phase: Phase) -> Command:
        """Return the command at time ``t_s``."""
        return Command(knob_force_n=self.force_n)

    def series(self, t_s: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Return knob force and sleeve velocity at the times ``t_s`` (time-only profile)."""
        return np.full_like(t_s, self.force_n), np.zeros_like(t_s)


@dataclass(frozen=True)
class RampProfile:
    """Knob force min(rate * t, force) from t = 0."""

    force_n: float
    rate_n_per_s: float

    def __call__(self, t_s: float, phase: Phase) -> Command:
        """Return the command at time ``t_s``."""
        return Command(knob_force_n=math.copysign(min(abs(self.rate_n_per_s) * t_s,
                                                      abs(self.force_n)), self.force_n))

    def series(self, t_s: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Return knob force and sleeve velocity at the times ``t_s`` (time-only profile)."""
        knob = np.copysign(np.minimum(abs(self.rate_n_per_s) * t_s, abs(self.force_n)),
                           self.force_n)
        return knob, np.zeros_like(t_s)


@dataclass
class DriverProfile:
    """Rise to ``force_n`` in ``rise_s``, hold until engaged or clash, release in ``release_s``."""

    force_n: float
    rise_s: float = 0.05
    release_s: float = 0.05
    _end_s: Optional[float] = field(default=None, repr=False)

    def __call__(self, t_s: float, phase: Phase) -> Command:
        """Return the command at time ``t_s`` (a new run, t back at 0, starts afresh)."""
        if self._end_s is not None and t_s < self._end_s:
            self._end_s = None
        if self._end_s is None and phase in (Phase.ENGAGED, Phase.CLASH):
            self._end_s = t_s
        level = min(t_s / self.rise_s, 1.0) if self.rise_s > 0 else 1.0
        if self._end_s is not None:
            level = min(level, max(1.0 - (t_s - self._end_s) / self.release_s, 0.0)
                        if self.release_s > 0 else 0.0)
        return Command(knob_force_n=self.force_n * level)


@dataclass(frozen=True)
class VelocityProfile:
    """Commanded sleeve velocity (velocity-driven sleeve), constant from t = 0."""

    velocity_m_s: float

    def __call__(self, t_s: float, phase: Phase) -> Command:
        """Return the command at time ``t_s``."""
        return Command(sleeve_velocity_m_s=self.velocity_m_s)

    def series(self, t_s: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Return knob force and sleeve velocity at the times ``t_s`` (time-only profile)."""
        return np.zeros_like(t_s), np.full_like(t_s, self.velocity_m_s)


def make_profile(name: str, force_n: float, ramp_rate_n_per_s: float = 2000.0,
                 actuation_mode: str = 'force', sleeve_velocity_m_s: float = 0.1) -> Profile:
    """
    Build the command profile of a run: the one place profiles are made from options.

    A force profile by its public name, or in velocity actuation the constant sleeve
    velocity (the name and the force are then unused).

    :raises ConfigError: for an unknown name
    """
    if actuation_mode == 'velocity':
        return VelocityProfile(sleeve_velocity_m_s)
    if name == 'step':
        return StepProfile(force_n)
    if name == 'ramp':
        return RampProfile(force_n, ramp_rate_n_per_s)
    if name == 'driver':
        return DriverProfile(force_n)
    raise ConfigError(f'profile {name!r} is not one of [step, ramp, driver]')


@dataclass
class SimulationResult:
    """Time series (one row per sample), phase events and the shift report."""

    time_s: np.ndarray
    phase: np.ndarray
    states: Dict[str, np.ndarray]
    forces: Dict[str, np.ndarray]
    events: List[PhaseEvent]
    report: Optional[dict]
    status: str
    message: str
    commands: Sequence = field(default_factory=list)   # (t_start_s, dt_s, knob, vel)


class CommandLog(Sequence):
    """The commands of a run of samples, (t_start_s, dt_s, knob, vel), made when read."""

    def __init__(self, starts_s: np.ndarray, dt_s: float, knob_n: np.ndarray,
                 velocity_m_s: np.ndarray) -> None:
        self._arrays, self._rows = (starts_s, dt_s, knob_n, velocity_m_s), None

    def _list(self) -> List[tuple]:
        if self._rows is None:
            starts, dt, knob, velocity = self._arrays
            self._rows = list(zip(starts.tolist(), [dt] * len(starts), knob.tolist(),
                                  velocity.tolist()))
        return self._rows

    def __getitem__(self, i):
        return self._list()[i]

    def __len__(self) -> int:
        return len(self._arrays[0])

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Sequence) and self._list() == list(other)

    def __repr__(self) -> str:
        return repr(self._list())


def simulate(params: SynchroParams = None, profile: Profile = StepProfile(70.0),
             initial: InitialState = None, mesh_angle_rad: Optional[float] = None,
             seed: int = 0, duration_s: float = 2.0, sample_s: float = 1e-3,
             settle_s: float = 0.02, actuation_mode: str = 'force',
             model: Synchronizer = None, scenario: Scenario = None) -> SimulationResult:
    """
    Run one shift offline until it ends (plus ``settle_s``) or ``duration_s`` passes.

    :param sample_s: output sample period (the model substeps internally)
    :param scenario: the initial speeds, mesh angle, seed and actuation in one (instead
        of ``initial``, ``mesh_angle_rad``, ``seed`` and ``actuation_mode``)
    :param model: a model to run on from its current state, instead of a new one made
        of ``params`` and the scenario
    :return: the samples, every phase transition and the report (None if the shift
        did not end within ``duration_s``)
    :raises ConfigError: for ``model`` or ``scenario`` together with arguments they
        replace
    """
    given = [name for name, value, default in (
        ('initial', initial, None), ('mesh_angle_rad', mesh_angle_rad, None),
        ('seed', seed, 0), ('actuation_mode', actuation_mode, 'force')) if value != default]
    if model is not None:
        given = (['params'] if params is not None else []) + given + (
            ['scenario'] if scenario is not None else [])
        _refuse('model', given)
        sync = model
    elif scenario is not None:
        _refuse('scenario', given)
        sync = scenario.model(params)
    else:
        sync = Scenario(initial if initial is not None else InitialState(), mesh_angle_rad,
                        seed, actuation_mode).model(params)
    n_max = int(math.ceil(duration_s / sample_s))
    times, phases = np.empty(n_max + 1), np.empty(n_max + 1, dtype=np.int64)
    data, fdata = np.empty((n_max + 1, N_STATE)), np.empty((n_max + 1, N_FORCES))
    times[0], phases[0], data[0], fdata[0] = sync.t, sync.phase, sync.y, sync.F
    out = (times, phases, data, fdata)
    run = _run_series if hasattr(profile, 'series') else _run_profile
    n, report, events, commands = run(sync, profile, sample_s, n_max, settle_s, out)
    n += 1
    data, fdata = data[:n].copy(), fdata[:n].copy()   # not the rows of duration_s
    return SimulationResult(
        times[:n].copy(), phases[:n].copy(),
        dict(zip(STATE_NAMES, data.T)), dict(zip(FORCE_NAMES, fdata.T)),
        events, report, sync.status, sync.message, commands)


def _refuse(replacing: str, given: List[str]) -> None:
    if given:
        raise ConfigError(f'simulate({replacing}=...) replaces {", ".join(given)}: '
                          'they would be ignored')


def _run_profile(sync: Synchronizer, profile: Profile, sample_s: float, n_max: int,
                 settle_s: float, out: tuple) -> tuple:
    """Step sample by sample, asking ``profile`` for each command."""
    events: List[PhaseEvent] = []
    report, end_at, commands, n = None, None, [], 0
    while n < n_max:
        cmd = profile(sync.t, sync.phase)
        commands.append((sync.t, sample_s, cmd.knob_force_n, cmd.sleeve_velocity_m_s))
        sync.advance(sample_s, cmd.knob_force_n, cmd.sleeve_velocity_m_s)
        n += 1
        record(n, sync.t, sync.y, sync.M, sync.F, *out)
        events.extend(sync.events)
        if sync.reports and report is None:
            # The first shift's: a second may end within the same sample.
            report, end_at = sync.reports[0], sync.t + settle_s
        if sync.status != 'running' or (end_at is not None and sync.t >= end_at):
            break
    return n, report, events, commands


def _run_series(sync: Synchronizer, profile: Profile, sample_s: float, n_max: int,
                settle_s: float, out: tuple) -> tuple:
    """Step a profile of time alone: commands computed ahead, samples in the kernel."""
    # Sample start times, added up one by one as the model does (accumulate is sequential).
    starts = np.add.accumulate(np.concatenate(([sync.t], np.full(n_max - 1, sample_s))))
    knob, velocity = profile.series(starts)
    events: List[PhaseEvent] = []
    report, k, n = None, 0, n_max
    while k < n and sync.status == 'running':
        k = sync.advance_samples(sample_s, knob, velocity, k, n, out)
        events.extend(sync.events)
        if sync.reports and report is None:
            report = sync.reports[0]    # the first shift's (a second may end in the sample)
            # Run on to the first sample that ends at or after report + settle_s.
            end_at = sync.t + settle_s
            n = k if sync.t >= end_at else min(n, k + 1 + int(np.searchsorted(
                starts[k:] + sample_s, end_at)))
    # Copies, as the samples are: a result does not hold the arrays of duration_s.
    return k, report, events, CommandLog(starts[:k].copy(), sample_s, knob[:k].copy(),
                                         velocity[:k].copy())


def warm_up() -> None:
    """Compile the kernel, or load it from the cache, by simulating a short shift."""
    simulate()
