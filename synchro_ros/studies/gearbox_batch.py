"""
Batches of gearbox shift sequences: ``synchro_sim sweep|montecarlo --gearbox``.

A run is one shift sequence of a gearbox preset with its scripted driver
(:func:`~synchro_ros.model.gearbox_runner.run_shifts`, no time series kept). Its report
for the batch outputs is flat: for one shift the gearbox shift report itself; for
several, ``outcome`` and every key of each shift's report prefixed by the shift
(``3-2.sync_time_s``; a shift repeated in the sequence gets ``#2``, ``#3``, ...:
``1-2#2.sync_time_s``). ``outcome`` (the run's ``status``) is ``engaged`` if every
shift engaged, else the outcome of the first that did not.

The runs go through the batch engines like single shifts
(:mod:`synchro_ros.studies.parallel`): a :class:`GearboxRunSpec` simulates itself, and
a Monte Carlo batch (:class:`GearboxDraws`) draws run ``i`` from child ``i`` of
``SeedSequence(seed)``, where it runs: first the seed of the gearbox's mesh angles
(one per engagement), then the ``--vary`` factors in sorted key order.
"""

from dataclasses import dataclass, field, fields, replace
import math
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple


from synchro_ros.errors import ConfigError
from synchro_ros.io.gearbox_config import override_params
from synchro_ros.model.gearbox_params import GearboxParams, SIDE_GROUPS
from synchro_ros.model.gearbox_runner import (check_output_speed, check_plan, run_shifts,
                                              Shift, ShiftPlan)
from synchro_ros.model.mesh_angle import dog_pitch_rad
from synchro_ros.studies.batch_runs import as_input, draw_scattered, MonteCarloDraws, Report
from synchro_ros.studies.run_slices import Drawn, run_generator, RunSlice

RUN_OPTIONS = ('force', 'output_speed', 'mesh_angle')
PLAN_FIELDS = tuple(f.name for f in fields(ShiftPlan))
SEED_RANGE = 2 ** 31   # the gearbox's mesh-angle seed of a Monte Carlo run: [0, 2**31)


@dataclass(frozen=True)
class GearboxBase:
    """The sequence a gearbox batch varies: box, shifts, start speed, driver, mesh angles."""

    params: GearboxParams
    shifts: Tuple[Shift, ...]
    output_speed_rad_s: float
    plan: ShiftPlan
    mesh_angle_rad: Optional[float] = None
    seed: int = 0


@dataclass(frozen=True)
class GearboxRunSpec:
    """One run of a gearbox batch: its sequence and the values it varies (``inputs``)."""

    run: GearboxBase
    inputs: Mapping[str, Any] = field(default_factory=dict)

    @property
    def mesh_angle_rad(self) -> Optional[float]:
        """Return the fixed mesh angle of every engagement (None: drawn from the seed)."""
        return self.run.mesh_angle_rad

    def columns(self) -> Dict[str, Any]:
        """Return the columns of its record after the inputs: knob force, speed, seed."""
        return {'knob_force_n': self.run.plan.knob_force_n,
                'output_speed_rad_s': self.run.output_speed_rad_s, 'seed': self.run.seed}

    def simulate(self) -> Report:
        """Run the sequence; return its flat report, or None if the model failed."""
        r = self.run
        result = run_shifts(r.params, r.shifts, r.output_speed_rad_s, r.plan, r.seed,
                            r.mesh_angle_rad)
        return None if result.status == 'failed' else flat_report(r.shifts, result.reports)


def prefixes(shifts: Sequence[Shift]) -> List[str]:
    """Return the key prefix of each shift: ``A-B``, then ``A-B#2``, ... on repeats."""
    out, seen = [], {}
    for a, b in shifts:
        name = f'{a}-{b}'
        seen[name] = seen.get(name, 0) + 1
        out.append(name if seen[name] == 1 else f'{name}#{seen[name]}')
    return out


def flat_report(shifts: Sequence[Shift], reports: Sequence[Dict[str, Any]]) -> Dict[str, Any]:
    """Return one flat report for a sequence (the shift's own report if one shift)."""
    if len(reports) == 1:
        return dict(reports[0])
    outcome = next((r['outcome'] for r in reports if r['outcome'] != 'engaged'), 'engaged')
    out: Dict[str, Any] = {'outcome': outcome}
    for prefix, report in zip(prefixes(shifts), reports):
        out.update((f'{prefix}.{k}', v) for k, v in report.items())
    return out


def keys_of(base: GearboxBase, keys: Sequence[str]) -> List[str]:
    """Return report ``keys`` as the records of ``base``'s sequence name them."""
    if len(base.shifts) == 1:
        return list(keys)
    return [f'{p}.{k}' for p in prefixes(base.shifts) for k in keys]


# -- keys and values ----------------------------------------------------------------
def model_value(params: GearboxParams, key: str) -> Any:
    """
    Return the value of ``model.<group>.<name>`` (a side key: its own, else the shared).

    :raises ConfigError: for a key the gearbox does not have
    """
    mapping = params.to_mapping()
    if key in mapping:
        return mapping[key]
    parts = key.split('.')
    if len(parts) == 4 and parts[1].startswith('gear_') and parts[2] in SIDE_GROUPS:
        shared = f'model.{parts[2]}.{parts[3]}'
        if shared in mapping:
            override_params(params, {key: mapping[shared]})   # checks the gear number
            return mapping[shared]
    raise ConfigError(f'{key!r} is not a model parameter of the gearbox: model.gearbox.*, '
                      'model.clutch.*, model.engine.*, model.selector.*, the synchronizer '
                      'groups or model.gear_<m>.<cone|chamfer|gear|ring>.* (model.input.* is '
                      'derived)')


def check_key(base: GearboxBase, key: str) -> None:
    """
    Check that ``key`` is a gearbox run option, ``shift.<name>`` or a model parameter.

    :raises ConfigError: for anything else
    """
    if key in RUN_OPTIONS or (key.startswith('shift.') and key[6:] in PLAN_FIELDS):
        return
    if key.startswith('model.'):
        model_value(base.params, key)
        return
    raise ConfigError(f'--param {key!r} is neither one of {list(RUN_OPTIONS)}, nor '
                      f'shift.<{"|".join(PLAN_FIELDS)}>, nor a model parameter '
                      'model.<group>.<name> of the gearbox')


def _number(key: str, value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f'{key} = {value!r} is not a number') from None
    if not math.isfinite(number):
        raise ConfigError(f'{key} = {value} is not finite')
    return number


def _plan(plan: ShiftPlan, name: str, value: Any) -> ShiftPlan:
    return replace(plan, **{name: _number(f'shift.{name}', value)})


def check_run(run: GearboxBase) -> GearboxBase:
    """
    Check a sequence before it runs: start speed, driver, and a fixed mesh angle.

    :raises ConfigError: naming what is out of range
    """
    check_output_speed(run.output_speed_rad_s)
    check_plan(run.params, run.plan)
    angle = run.mesh_angle_rad
    for gear in sorted({g for shift in run.shifts for g in shift}) if angle is not None else ():
        pitch = dog_pitch_rad(run.params.side(gear))
        if not 0.0 <= angle < pitch:
            raise ConfigError(f'mesh_angle_rad = {angle} is out of range [0, {pitch:.6g}) '
                              f'(one dog pitch of gear {gear})')
    return run


def apply_value(base: GearboxBase, key: str, value: Any) -> GearboxBase:
    """
    Return ``base`` with ``key`` set to ``value``, checked.

    :raises ConfigError: for an unknown key or an invalid value
    """
    check_key(base, key)
    if key.startswith('model.'):
        return check_run(replace(base, params=override_params(base.params, {key: value})))
    if key.startswith('shift.'):
        return check_run(replace(base, plan=_plan(base.plan, key[6:], value)))
    number = _number(key, value)
    if key == 'force':
        return check_run(replace(base, plan=_plan(base.plan, 'knob_force_n', number)))
    if key == 'output_speed':
        return check_run(replace(base, output_speed_rad_s=number))
    return check_run(replace(base, mesh_angle_rad=number))


def sweep_specs(base: GearboxBase, key: str, values: Sequence[Any]) -> List[GearboxRunSpec]:
    """
    Return one run per value of ``key``, everything else (the seed too) as in ``base``.

    :raises ConfigError: for an unknown key or an invalid value
    """
    check_key(base, key)
    return [GearboxRunSpec(apply_value(base, key, v), {key: as_input(v)}) for v in values]


# -- Monte Carlo ---------------------------------------------------------------------
def base_value(base: GearboxBase, key: str) -> float:
    """Return the value ``key`` has in ``base`` (what a scatter multiplies)."""
    if key == 'force':
        return base.plan.knob_force_n
    if key == 'output_speed':
        return base.output_speed_rad_s
    if key.startswith('shift.'):
        return getattr(base.plan, key[6:])
    return model_value(base.params, key)


def check_vary(base: GearboxBase, key: str, rel: float) -> None:
    """
    Check a scatter ``key=rel``: a real-valued parameter or option, sigma in [0, 0.5].

    :raises ConfigError: for an unknown key, an integer, list or text parameter, a bad sigma
    """
    check_key(base, key)
    if key == 'mesh_angle':
        raise ConfigError('--vary mesh_angle: the mesh angles are already drawn per run')
    if not isinstance(base_value(base, key), float):
        raise ConfigError(f'--vary {key}: only real-valued parameters can be scattered')
    if not (math.isfinite(rel) and 0.0 <= rel <= 0.5):
        raise ConfigError(f'--vary {key}={rel}: the relative sigma must be in [0, 0.5]')


@dataclass(frozen=True)
class GearboxSlice(RunSlice):
    """Runs ``start`` to ``stop - 1`` of a gearbox Monte Carlo batch, drawn where they run."""

    base: GearboxBase
    seed: int
    vary: Tuple[Tuple[str, float], ...]
    start: int
    stop: int

    def _run(self, i: int, out: Drawn) -> GearboxRunSpec:
        rng = run_generator(self.seed, i)
        run = replace(self.base, seed=int(rng.integers(SEED_RANGE)))
        inputs: Dict[str, Any] = {}
        for key, rel in self.vary:
            inputs[key], run = draw_scattered(
                i, rng, key, rel, base_value(self.base, key),
                lambda value, run=run, key=key: apply_value(run, key, value), out)
        return GearboxRunSpec(run, inputs)


class GearboxDraws(MonteCarloDraws):
    """
    The runs of a gearbox Monte Carlo batch (drawn lazily in slices, as MonteCarloDraws).

    :raises ConfigError: for a bad key or sigma, or fewer than one run
    """

    def __init__(self, base: GearboxBase, runs: int, seed: int,
                 vary: Mapping[str, float] = None) -> None:
        super().__init__(base, runs, seed, vary)
        check_run(base)

    def check_vary(self, key: str, rel: float) -> None:
        """Check one scatter ``key=rel`` against the gearbox (:func:`check_vary`)."""
        check_vary(self.base, key, rel)

    def slice(self, start: int, stop: int) -> GearboxSlice:
        """Return runs ``start`` to ``stop - 1``, to draw (anywhere) with ``draw()``."""
        return GearboxSlice(self.base, self.seed, self.vary, start, min(stop, self.runs))
