"""
Batches of shifts: run specifications, sweeps, Monte Carlo, summaries, CSV and JSON.

Everything goes through :func:`run_many`, which runs :func:`synchro_ros.model.simulate`
(its compiled kernel, about 1 ms per car shift) for each run, with concrete mesh
angles drawn from the seed as the model draws them (``model.mesh_angle``).

No matplotlib here: the module is pure (numpy and the model).
"""

from dataclasses import dataclass, field
import math
from typing import Any, Callable, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from synchro_ros.errors import ConfigError
from synchro_ros.model import (InitialState, make_profile, param_specs, Scenario, simulate,
                               SynchroParams)
from synchro_ros.model import mesh_angle
from synchro_ros.model.mesh_angle import dog_pitch_rad
from synchro_ros.model.state import MAX_SPEED_RAD_S
from synchro_ros.studies.batch_output import (  # noqa: F401 - the outputs, re-exported
    column_names, ProgressBar, records, Report, STAT_NAMES, summarize, to_json, write_csv)
from synchro_ros.studies.run_slices import Drawn, run_generator, RunSlice

RUN_OPTIONS = ('force', 'input_speed', 'output_speed', 'mesh_angle', 'delta_omega')
MAX_REDRAWS = 100   # draws of one scattered value before it is clipped to its base value
Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class RunSpec:
    """
    One shift of a batch.

    ``inputs`` holds the values this run varies (column name -> value), for the output.
    """

    params: SynchroParams
    initial: InitialState
    knob_force_n: float
    mesh_angle_rad: float
    inputs: Mapping[str, Any] = field(default_factory=dict)

    def columns(self) -> Dict[str, Any]:
        """Return the columns of its record after the inputs: knob force and speeds."""
        return {'knob_force_n': self.knob_force_n,
                'input_speed_rad_s': self.initial.input_speed_rad_s,
                'output_speed_rad_s': self.initial.output_speed_rad_s}


@dataclass(frozen=True)
class RunOptions:
    """What every run of a batch shares: profile, actuation and time limits [s]."""

    profile: str = 'step'
    ramp_rate_n_per_s: float = 2000.0
    duration_s: float = 2.0
    sample_s: float = 1e-3
    actuation_mode: str = 'force'
    sleeve_velocity_m_s: float = 0.1


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C during a batch; ``reports`` holds the runs that finished, in order."""

    def __init__(self, reports: List[Report]) -> None:
        super().__init__(f'interrupted after {len(reports)} run(s)')
        self.reports = reports


def simulate_one(spec: RunSpec, options: RunOptions) -> Report:
    """
    Simulate one run with the single-run model; return its report or None.

    The run stops at the report (no settling time after it: a batch keeps only reports).
    A run of another kind (a gearbox shift sequence,
    :class:`synchro_ros.studies.gearbox_batch.GearboxRunSpec`) simulates itself.
    """
    if not isinstance(spec, RunSpec):
        return spec.simulate()
    profile = make_profile(options.profile, spec.knob_force_n, options.ramp_rate_n_per_s,
                           options.actuation_mode, options.sleeve_velocity_m_s)
    scenario = Scenario(spec.initial, spec.mesh_angle_rad, 0, options.actuation_mode)
    result = simulate(spec.params, profile, duration_s=options.duration_s,
                      sample_s=options.sample_s, settle_s=0.0, scenario=scenario)
    return result.report if result.status == 'running' else None


def run_many(specs: Sequence[RunSpec], options: RunOptions = RunOptions(),
             progress: Optional[Progress] = None) -> List[Report]:
    """
    Simulate every run; return their reports in order (None: no report in time).

    :param progress: called as ``progress(done, total)`` after each run
    :raises BatchInterrupted: on Ctrl-C, with the reports of the finished runs
    """
    done: List[Report] = []
    total = len(specs)
    try:
        for spec in specs:
            done.append(simulate_one(spec, options))
            if progress is not None:
                progress(len(done), total)
    except KeyboardInterrupt:
        raise BatchInterrupted(done) from None
    return done


# -- building batches -----------------------------------------------------------------
@dataclass(frozen=True)
class BaseRun:
    """The run a batch varies: parameters, speeds, knob force, mesh angle and seed."""

    params: SynchroParams
    initial: InitialState
    knob_force_n: float
    mesh_angle_rad: Optional[float] = None
    seed: int = 0


def check_key(key: str) -> None:
    """
    Check that ``key`` is a run option or a model parameter ``model.<group>.<name>``.

    :raises ConfigError: for anything else
    """
    if key in RUN_OPTIONS:
        return
    if key.startswith('model.') and key[6:] in _SPECS:
        return
    raise ConfigError(f'--param {key!r} is neither one of {list(RUN_OPTIONS)} nor a model '
                      'parameter model.<group>.<name>')


_SPECS = {spec.key[6:] if spec.key.startswith('model.') else spec.key: spec
          for spec in param_specs()}


def _mesh(base: BaseRun, params: SynchroParams, angle: Optional[float]) -> float:
    """Return a concrete mesh angle: ``angle``, else drawn like the model draws it."""
    pitch = dog_pitch_rad(params)
    if mesh_angle.given(angle) is None:
        return mesh_angle.first_draw(base.seed, pitch)
    if not 0.0 <= angle < pitch:
        raise ConfigError(f'mesh_angle_rad = {angle} is out of range [0, {pitch:.6g}) '
                          f'(2*pi/{params.gear.dog_teeth})')
    return float(angle)


def apply_value(base: BaseRun, key: str, value: Any) -> Dict[str, Any]:
    """
    Return the fields of a run with ``key`` set to ``value`` over ``base``.

    :return: ``params``, ``initial``, ``knob_force_n`` and ``mesh_angle_rad`` (may be None)
    :raises ConfigError: for an unknown key or an invalid value
    """
    check_key(key)
    out = {'params': base.params, 'initial': base.initial,
           'knob_force_n': base.knob_force_n, 'mesh_angle_rad': base.mesh_angle_rad}
    if key.startswith('model.'):
        out['params'] = SynchroParams.from_mapping({key: value}, base=base.params)
        return out
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f'{key} = {value!r} is not a number') from None
    if not math.isfinite(number):
        raise ConfigError(f'{key} = {value} is not finite')
    ini = base.initial
    if key == 'force':
        out['knob_force_n'] = number
    elif key == 'mesh_angle':
        out['mesh_angle_rad'] = number
    else:
        w_in = {'input_speed': number,
                'delta_omega': ini.output_speed_rad_s + number}.get(key, ini.input_speed_rad_s)
        w_out = number if key == 'output_speed' else ini.output_speed_rad_s
        for name, speed in (('input speed', w_in), ('output speed', w_out)):
            if abs(speed) > MAX_SPEED_RAD_S:
                raise ConfigError(f'{key} = {value} gives {name} {speed} rad/s, out of range '
                                  f'[-{MAX_SPEED_RAD_S:g}, {MAX_SPEED_RAD_S:g}]')
        out['initial'] = InitialState(w_in, w_out, ini.ring_temperature_k)
    return out


def sweep_specs(base: BaseRun, key: str, values: Sequence[Any]) -> List[RunSpec]:
    """
    Return one run per value of ``key``, everything else as in ``base``.

    Without a mesh angle every run uses the one the seed draws (as a single shift does).

    :raises ConfigError: for an unknown key or an invalid value
    """
    specs = []
    for value in values:
        fields_ = apply_value(base, key, value)
        mesh = _mesh(base, fields_['params'], fields_['mesh_angle_rad'])
        specs.append(RunSpec(fields_['params'], fields_['initial'], fields_['knob_force_n'],
                             mesh, {key: as_input(value)}))
    return specs


def check_vary(key: str, rel: float) -> None:
    """
    Check a Monte Carlo scatter ``key=rel`` (a float parameter or run option).

    :raises ConfigError: for an unknown key, an integer or text parameter, a bad sigma
    """
    check_key(key)
    if key == 'mesh_angle':
        raise ConfigError('--vary mesh_angle: the mesh angle is already uniform per run')
    if key.startswith('model.'):
        spec = _SPECS[key[6:]]
        if spec.choices or not isinstance(spec.default, float):
            raise ConfigError(f'--vary {key}: only real-valued parameters can be scattered')
    if not (math.isfinite(rel) and 0.0 <= rel <= 0.5):
        raise ConfigError(f'--vary {key}={rel}: the relative sigma must be in [0, 0.5]')


@dataclass(frozen=True)
class MonteCarloSlice(RunSlice):
    """
    Runs ``start`` to ``stop - 1`` of a Monte Carlo batch, drawn where they run.

    Run ``i`` draws from its own generator, ``numpy.random.default_rng(
    SeedSequence(seed, spawn_key=(i,)))`` (child ``i`` of ``SeedSequence(seed).spawn``), so
    its draws depend only on the seed and ``i``: any slicing gives the same runs.
    """

    base: BaseRun
    seed: int
    vary: Tuple[Tuple[str, float], ...]
    start: int
    stop: int

    def _run(self, i: int, out: Drawn) -> RunSpec:
        rng = run_generator(self.seed, i)
        base = self.base
        fraction = float(rng.uniform())
        run = base
        inputs: Dict[str, Any] = {}
        for key, rel in self.vary:
            value, fields_ = self._value(i, rng, run, key, rel, out)
            run = BaseRun(fields_['params'], fields_['initial'], fields_['knob_force_n'],
                          base.mesh_angle_rad, base.seed)
            inputs[key] = value
        mesh = base.mesh_angle_rad
        if mesh_angle.given(mesh) is None:
            mesh = fraction * dog_pitch_rad(run.params)
        mesh = _mesh(run, run.params, mesh)
        return RunSpec(run.params, run.initial, run.knob_force_n, mesh, inputs)

    def _value(self, i: int, rng: Any, run: BaseRun, key: str, rel: float,
               out: Drawn) -> Any:
        return draw_scattered(i, rng, key, rel, _base_value(self.base, key),
                              lambda value: apply_value(run, key, value), out)


def draw_scattered(i: int, rng: Any, key: str, rel: float, nominal: float,
                   apply: Callable[[float], Any], out: Drawn) -> Tuple[float, Any]:
    """
    Return ``nominal * (1 + rel * N(0, 1))`` and ``apply(value)`` for run ``i``.

    A value ``apply`` refuses (ConfigError) is drawn again (``out.redrawn``), up to
    MAX_REDRAWS times; then the nominal value is taken (``out.clipped``).
    """
    for attempt in range(MAX_REDRAWS):
        value = nominal * (1.0 + rel * float(rng.standard_normal()))
        try:
            return value, apply(value)
        except ConfigError:
            counts = out.redrawn.setdefault(i, {})
            counts[key] = counts.get(key, 0) + 1
    out.clipped.setdefault(i, {})[key] = 1
    return nominal, apply(nominal)


class MonteCarloDraws:
    """
    The runs of a Monte Carlo batch (an iterable of RunSpec, drawn lazily in slices).

    Per run, in this order from its own generator (:class:`MonteCarloSlice`): a uniform
    fraction of the dog pitch (the mesh angle, unless ``base`` fixes it), then for each
    ``vary`` key in sorted order a factor ``1 + rel * N(0, 1)`` on its base value. A
    drawn value the model refuses (out of range, or against another parameter: a kinetic
    friction coefficient above the static one) is drawn again, up to MAX_REDRAWS times,
    then clipped to its base value; iterating fills ``redrawn`` and ``clipped`` (run ->
    key -> count). Batch engines draw slices where the runs are simulated (:meth:`slice`).

    :raises ConfigError: for a bad key or sigma, or fewer than one run
    """

    def __init__(self, base: BaseRun, runs: int, seed: int,
                 vary: Mapping[str, float] = None) -> None:
        if runs < 1:
            raise ConfigError(f'--runs = {runs} must be at least 1')
        self.base, self.runs, self.seed = base, runs, seed
        vary = dict(vary or {})
        for key, rel in vary.items():
            self.check_vary(key, rel)
        if seed < 0:
            raise ConfigError(f'--seed = {seed} must not be negative')
        self.vary = tuple(sorted(vary.items()))
        self.redrawn: Dict[int, Dict[str, int]] = {}
        self.clipped: Dict[int, Dict[str, int]] = {}

    def check_vary(self, key: str, rel: float) -> None:
        """Check one scatter ``key=rel`` (:func:`check_vary`; a gearbox batch: its own)."""
        check_vary(key, rel)

    def __len__(self) -> int:
        """Return the number of runs."""
        return self.runs

    def slice(self, start: int, stop: int) -> MonteCarloSlice:
        """Return runs ``start`` to ``stop - 1``, to draw (anywhere) with ``draw()``."""
        return MonteCarloSlice(self.base, self.seed, self.vary, start, min(stop, self.runs))

    def __iter__(self) -> Iterator[RunSpec]:
        """Yield the runs in order (drawing them; the counts restart)."""
        self.redrawn.clear()
        self.clipped.clear()
        for start in range(0, self.runs, 100):
            drawn = self.slice(start, start + 100).draw()
            self.redrawn.update(drawn.redrawn)
            self.clipped.update(drawn.clipped)
            yield from drawn.specs


def montecarlo_specs(base: BaseRun, runs: int, seed: int,
                     vary: Mapping[str, float] = None) -> List[RunSpec]:
    """
    Return the ``runs`` runs of :class:`MonteCarloDraws` as a list.

    :raises ConfigError: for a bad key or sigma
    """
    return list(MonteCarloDraws(base, runs, seed, vary))


def _base_value(base: BaseRun, key: str) -> float:
    if key == 'force':
        return base.knob_force_n
    if key == 'input_speed':
        return base.initial.input_speed_rad_s
    if key == 'output_speed':
        return base.initial.output_speed_rad_s
    if key == 'delta_omega':
        return base.initial.input_speed_rad_s - base.initial.output_speed_rad_s
    group, name = key[6:].split('.')
    return float(getattr(getattr(base.params, group), name))


def as_input(value: Any) -> Any:
    """Return a swept value for the records: a number if it is one, else as given."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        return value
    return int(number) if number.is_integer() and isinstance(value, int) else number


def parse_values(text: str) -> List[str]:
    """
    Parse ``--values``: ``V1,V2,...`` or ``START:STOP:COUNT`` (evenly spaced, inclusive).

    :return: the values as text (the model coerces them to its field types)
    :raises ConfigError: for an empty list or a bad range
    """
    text = text.strip()
    if text.count(':') == 2 and ',' not in text:
        try:
            start, stop, count = (float(t) for t in text.split(':'))
        except ValueError:
            raise ConfigError(f'--values {text!r} is not START:STOP:COUNT') from None
        if not (count.is_integer() and 2 <= count <= 100000):
            raise ConfigError(f'--values {text!r}: COUNT must be an integer >= 2')
        return [repr(float(v)) for v in np.linspace(start, stop, int(count))]
    values = [v.strip() for v in text.split(',') if v.strip()]
    if not values:
        raise ConfigError('--values is empty')
    return values
