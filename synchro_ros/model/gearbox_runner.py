"""
Shift sequences on the gearbox: a scripted driver, one report per requested shift.

Each shift: open the clutch (to ``clutch_level``: 0 open, 1 left closed), pull the
knob towards neutral, select the target plane (only once in neutral), push into the
target gear, release and close the clutch, settle.  A shift that fails (pull-out
blocked, clash, synchronization not done in ``max_shift_s``) ends the sequence; the
shifts after it are reported as ``not_run``.
"""

from dataclasses import dataclass, field
import math
from typing import Callable, List, Optional, Sequence, Tuple

from synchro_ros.errors import ConfigError
from synchro_ros.model.gearbox import Gearbox, GearboxInputs
from synchro_ros.model.gearbox_gate import rail_of
from synchro_ros.model.gearbox_params import GearboxParams
from synchro_ros.model.gearbox_report import GEARBOX_REPORT_KEYS

Shift = Tuple[int, int]


@dataclass(frozen=True)
class ShiftPlan:
    """How the scripted driver shifts."""

    knob_force_n: float = 70.0          # shift-axis knob force, pull and push
    select_force_n: float = 25.0        # select-axis knob force across the gate
    force_rate_n_per_s: float = 1500.0  # rise of the shift force
    clutch_time_s: float = 0.05         # clutch opening / closing time
    clutch_level: float = 0.0           # clutch during the shift (0 open, 1 left closed)
    throttle_nm: float = 0.0            # engine torque demand during the shift
    settle_s: float = 0.1               # after each shift, clutch closed
    max_shift_s: float = 2.0            # a shift not done by then has failed
    sample_s: float = 1e-3              # driver update and output sample period

    def __post_init__(self) -> None:
        """Refuse non-finite or out-of-range values."""
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ConfigError(f'shift plan {name} = {value!r} is not finite')
        if not 0.0 <= self.clutch_level <= 1.0:
            raise ConfigError(f'clutch level {self.clutch_level} is out of range [0, 1]')
        for name in ('knob_force_n', 'select_force_n', 'force_rate_n_per_s', 'sample_s',
                     'max_shift_s'):
            if getattr(self, name) <= 0.0:
                raise ConfigError(f'shift plan {name} = {getattr(self, name)} must be > 0')
        if self.knob_force_n > 1e4 or self.select_force_n > 1e4:
            raise ConfigError("shift plan: knob forces above 10 kN are neither a driver's "
                              "nor an actuator's")
        if self.sample_s > 0.01 or self.max_shift_s > 30.0 or self.settle_s > 10.0 or \
                self.clutch_time_s > 2.0 or self.clutch_time_s < 0.0 or self.settle_s < 0.0:
            raise ConfigError('shift plan: sample_s <= 0.01 s, max_shift_s <= 30 s, '
                              '0 <= settle_s <= 10 s and 0 <= clutch_time_s <= 2 s')


def check_output_speed(output_speed_rad_s: float) -> None:
    """
    Check the output shaft speed a sequence starts at.

    :raises ConfigError: unless it is finite and in [0, 2000] rad/s
    """
    if not math.isfinite(output_speed_rad_s) or not 0.0 <= output_speed_rad_s <= 2000.0:
        raise ConfigError(f'--output-speed = {output_speed_rad_s} rad/s is out of range '
                          '[0, 2000]')


def check_plan(params: GearboxParams, plan: ShiftPlan) -> None:
    """
    Check a shift plan against the gearbox: the throttle within the engine's torque.

    :raises ConfigError: for a throttle out of [0, model.engine.max_torque_nm]
    """
    if not 0.0 <= plan.throttle_nm <= params.engine.max_torque_nm:
        raise ConfigError(f'--throttle = {plan.throttle_nm} N m is out of range [0, '
                          f'{params.engine.max_torque_nm}] (model.engine.max_torque_nm)')


def parse_shifts(text: str, n_gears: int) -> List[Shift]:
    """
    Parse ``1-2,2-3`` into [(1, 2), (2, 3)]: each shift starts where the last ended.

    :raises ConfigError: for malformed items, unknown gears or a broken chain
    """
    shifts = []
    for item in str(text).split(','):
        a, sep, b = item.strip().partition('-')
        if not sep or not a.strip().isdigit() or not b.strip().isdigit():
            raise ConfigError(f'--shifts item {item.strip()!r} is not FROM-TO (e.g. 1-2)')
        shift = int(a), int(b)
        for gear in shift:
            if not 1 <= gear <= n_gears:
                raise ConfigError(f'--shifts {item.strip()}: gear {gear} is not one of '
                                  f'1..{n_gears}')
        if shift[0] == shift[1]:
            raise ConfigError(f'--shifts {item.strip()}: from and to are the same gear')
        if shifts and shifts[-1][1] != shift[0]:
            raise ConfigError(f'--shifts {item.strip()} does not start in gear '
                              f'{shifts[-1][1]}, where the shift before it ended')
        shifts.append(shift)
    if len(shifts) > 100:
        raise ConfigError(f'--shifts has {len(shifts)} shifts, at most 100')
    return shifts


@dataclass
class GearboxRun:
    """The reports (one per requested shift) and the sampled series of a sequence."""

    reports: List[dict]
    series: dict = field(default_factory=dict)
    events: List[tuple] = field(default_factory=list)
    status: str = 'running'
    message: str = ''


SERIES = ('time_s', 'phase', 'gear', 'shift_force_n', 'select_force_n', 'clutch',
          'selector_position_m', 'rail_position_m', 'input_speed_rad_s',
          'output_speed_rad_s', 'engine_speed_rad_s', 'kernel_phase', 'sleeve_force_n')


class _Recorder:
    def __init__(self) -> None:
        self.series = {name: [] for name in SERIES}

    def __call__(self, box: Gearbox, u: GearboxInputs) -> None:
        s = self.series
        s['time_s'].append(box.t)
        s['phase'].append(box.phase)
        s['gear'].append(box.gear_label)
        s['shift_force_n'].append(u.shift_force_n)
        s['select_force_n'].append(u.select_force_n)
        s['clutch'].append(u.clutch)
        s['selector_position_m'].append(box.selector.position_m)
        s['rail_position_m'].append(sum(box.rail_positions_m()))   # one rail at most moves
        s['input_speed_rad_s'].append(box.input_speed_rad_s)
        s['output_speed_rad_s'].append(box.output_speed_rad_s)
        s['engine_speed_rad_s'].append(box.engine_speed_rad_s)
        s['kernel_phase'].append(box.sync.phase.public_name)
        s['sleeve_force_n'].append(float(box.sync.F[1]))


def run_shifts(params: GearboxParams, shifts: Sequence[Shift], output_speed_rad_s: float,
               plan: ShiftPlan = ShiftPlan(), seed: int = 0,
               mesh_angle_rad: Optional[float] = None, record: bool = False) -> GearboxRun:
    """
    Run ``shifts`` from gear ``shifts[0][0]`` at ``output_speed_rad_s``.

    :param record: keep the sampled series (``GearboxRun.series``)
    :raises ConfigError: for bad inputs
    """
    if not shifts:
        raise ConfigError('no shifts to run')
    check_output_speed(output_speed_rad_s)
    box = Gearbox(params, output_speed_rad_s, gear=shifts[0][0], seed=seed,
                  mesh_angle_rad=mesh_angle_rad)
    recorder = _Recorder() if record else None
    reports, events = [], []
    for k, shift in enumerate(shifts):
        report = _one_shift(box, shift, plan, recorder, events)
        reports.append(report)
        if not report['completed'] or box.status == 'failed':
            reports += [_not_run(s) for s in shifts[k + 1:]]
            break
    return GearboxRun(reports, recorder.series if recorder else {}, events, box.status,
                      box.message)


def _not_run(shift: Shift) -> dict:
    report = dict.fromkeys(GEARBOX_REPORT_KEYS)
    report.update(completed=False, clash=False, outcome='not_run', from_gear=shift[0],
                  to_gear=shift[1])
    return report


class _Driver:
    """The scripted driver of one shift: a small state machine on the gearbox."""

    def __init__(self, box: Gearbox, shift: Shift, plan: ShiftPlan) -> None:
        self.box, self.plan = box, plan
        self.src, self.dst = (rail_of(g, box.p.n_gears) for g in shift)
        self.stage, self.t_stage, self.report = 'declutch', box.t, None
        self.level = 1.0

    def inputs(self) -> GearboxInputs:
        p, box = self.plan, self.box
        age = box.t - self.t_stage
        ramp = min(age * p.force_rate_n_per_s, p.knob_force_n)
        target_y = box.selector.plane_m(self.dst.sleeve)
        hold_y = box.p.selector.centring_stiffness_n_per_m * target_y
        force, select = 0.0, 0.0
        clutch = self._clutch(age)
        if self.stage == 'pull':
            force = -self.src.sign * ramp
            select = box.p.selector.centring_stiffness_n_per_m * box.selector.plane_m(
                self.src.sleeve)
        elif self.stage == 'select':
            error = target_y - box.selector.position_m
            select = hold_y + math.copysign(p.select_force_n, error) \
                if abs(error) > 0.25 * box.p.selector.band_m else hold_y
        elif self.stage in ('push', 'back'):
            force = (self.dst.sign if self.stage == 'push' else -self.dst.sign) * ramp
            select = hold_y
        elif self.stage == 'release':
            select = 0.0
        return GearboxInputs(force, select, clutch, p.throttle_nm)

    def _clutch(self, age: float) -> float:
        p = self.plan
        fade = min(age / p.clutch_time_s, 1.0) if p.clutch_time_s > 0 else 1.0
        if self.stage == 'declutch':
            return 1.0 + (p.clutch_level - 1.0) * fade
        if self.stage in ('release', 'done'):
            return p.clutch_level + (1.0 - p.clutch_level) * fade
        return p.clutch_level

    def advance(self) -> None:
        """Move to the next stage when this one is done."""
        box, p = self.box, self.plan
        age = box.t - self.t_stage
        nxt = None
        if self.stage == 'declutch' and age >= p.clutch_time_s:
            nxt = 'pull'
        elif self.stage == 'pull' and box.phase == 'neutral':
            nxt = 'push' if self.dst.sleeve == self.src.sleeve else 'select'
        elif self.stage == 'select' and box.selector.selected() == self.dst.sleeve and \
                abs(box.selector.velocity_m_s) < 0.05:
            nxt = 'push'
        elif self.stage == 'push' and box.phase == 'engaged':
            nxt = 'release'
        elif self.stage == 'back' and box.phase == 'neutral':
            nxt = 'done'
        elif self.stage == 'release' and age >= p.clutch_time_s + p.settle_s:
            nxt = 'done'
        if nxt is not None:
            self.stage, self.t_stage = nxt, box.t


def _one_shift(box: Gearbox, shift: Shift, plan: ShiftPlan,
               record: Optional[Callable], events: list) -> dict:
    driver = _Driver(box, shift, plan)
    t0 = box.t
    while driver.stage != 'done' and box.status == 'running':
        u = driver.inputs()
        step = box.step(plan.sample_s, u)
        events.extend(step.events)
        if record is not None:
            record(box, u)
        for report in step.reports:
            driver.report = driver.report or report
            if report['outcome'] == 'clash':
                driver.stage, driver.t_stage = 'back', box.t
        if driver.report is None and box.t - t0 > plan.max_shift_s:
            outcome = 'pull_out_blocked' if box.phase in ('engaged', 'pull_out') else \
                'sync_timeout' if box.phase == 'engaging' else 'timeout'
            driver.report = box.close_shift(outcome)
            break
        driver.advance()
    report = driver.report or box.close_shift('failed') or _not_run(shift)
    report['from_gear'], report['to_gear'] = shift
    return report
