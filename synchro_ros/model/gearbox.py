"""
The layshaft gearbox around the synchronizer, stepped like ``Synchronizer``.

``Gearbox.step(dt_s, GearboxInputs)`` advances exactly ``dt_s``.  One six-body
synchronizer kernel is active at a time: that of the gear being engaged (or held in
neutral, or engaged), its body 1 the whole input side reflected to that gear's idler,
mirrored for side ``b`` by the sign of the rail (``gearbox_gate``).  Around it the
gearbox holds, over each coupling step, the torques of the clutch, the measured drag
and the oil films of the other rings (the kernel's external torques), integrates the
engine, pulls the sleeve out of the engaged gear against its detent and the dog flank
friction, and moves the selector across the gate.
"""

import math
import random
from typing import Dict, List, Optional

__all__ = ['Gearbox', 'GearboxInputs', 'GearboxStep', 'PHASES']

from synchro_ros.errors import ConfigError, ModelFault
from synchro_ros.model import gearbox_pull as pull
from synchro_ros.model.gearbox_gate import gear_of, rail_of, Selector
from synchro_ros.model.gearbox_inputs import check_inputs, GearboxInputs, GearboxStep
from synchro_ros.model.gearbox_ledger import Ledger
from synchro_ros.model.gearbox_params import GearboxParams
from synchro_ros.model.gearbox_report import ShiftRecord
from synchro_ros.model.gearbox_torques import Clutch, DragTable, engine_torque_nm
from synchro_ros.model.layout import Cmd, Par
from synchro_ros.model.phases import Phase
from synchro_ros.model.state import (InitialState, T_RING, TH_D, TH_G, TH_O, W_D, W_G, W_O,
                                     W_SR, X_FK, X_SL)
from synchro_ros.model.synchronizer import Synchronizer

PHASES = ('neutral', 'engaging', 'engaged', 'pull_out', 'crossing', 'clash', 'failed')
_IN, _OUT = int(Cmd.INPUT_TORQUE_NM), int(Cmd.OUTPUT_TORQUE_NM)
_T1 = int(Par.T1)


class Gearbox:
    """
    N-gear layshaft gearbox with double-sided synchronizers, clutch, engine and H gate.

    :param params: gearbox parameters
    :param output_speed_rad_s: output shaft (and vehicle) speed at the start
    :param gear: gear engaged at the start (None: neutral)
    :param input_speed_rad_s: input shaft speed in neutral (default: the engine's)
    :param engine_speed_rad_s: engine speed (default: the input shaft's in gear, else idle)
    :param seed: seed of the mesh angles drawn at each engagement
    :param mesh_angle_rad: a fixed mesh angle for every engagement (None: drawn)
    """

    def __init__(self, params: GearboxParams, output_speed_rad_s: float,
                 gear: Optional[int] = None, input_speed_rad_s: Optional[float] = None,
                 engine_speed_rad_s: Optional[float] = None, seed: int = 0,
                 mesh_angle_rad: Optional[float] = None) -> None:
        self.p = params
        n = params.n_gears
        if gear is not None and not 1 <= gear <= n:
            raise ConfigError(f'gear {gear} is not one of 1..{n}')
        for name, value in (('output_speed_rad_s', output_speed_rad_s),
                            ('input_speed_rad_s', input_speed_rad_s),
                            ('engine_speed_rad_s', engine_speed_rad_s)):
            if value is not None and not math.isfinite(value):
                raise ConfigError(f'{name} = {value!r} is not finite')
        self.rng, self.mesh_angle_rad = random.Random(seed), mesh_angle_rad
        # Per gear (index m - 1), fixed: ratio, its ring's oil film, its rail.
        self._ratio = [params.ratio(m) for m in range(1, n + 1)]
        self._film = [params.film_nms(m) for m in range(1, n + 1)]
        self._rail = [rail_of(m, n) for m in range(1, n + 1)]
        self.drag = DragTable(params.gearbox, params.synchro.thermal.oil_temperature_k)
        self.selector = Selector(params)
        self.clutch = Clutch(params.clutch)
        self.ledger = Ledger()
        self.ring_temperature_k = [params.synchro.thermal.oil_temperature_k] * n
        self._models: Dict[int, Synchronizer] = {}
        self.t, self.phase, self.gear = 0.0, 'neutral', None
        self.status, self.message = 'running', ''
        self.sync: Optional[Synchronizer] = None
        self.active, self.kernel_t0 = 0, 0.0
        self.sleeve = pull.PullOut()
        self.record: Optional[ShiftRecord] = None
        self.events: List[tuple] = []
        self.reports: List[dict] = []
        w_o = float(output_speed_rad_s)
        if gear is not None:
            w_in = w_o * params.ratio(gear)
            self.w_e = w_in if engine_speed_rad_s is None else float(engine_speed_rad_s)
            self._activate(gear, w_in, w_o, 0.0, w_o)
            self._lock_engaged()
        else:
            self.w_e = params.engine.idle_speed_rad_s if engine_speed_rad_s is None \
                else float(engine_speed_rad_s)
            w_in = self.w_e if input_speed_rad_s is None else float(input_speed_rad_s)
            self._activate(2 * params.selector.neutral_plane + 1, w_in, w_o, 0.0, w_o)

    # ------------------------------------------------------------ observation
    @property
    def input_speed_rad_s(self) -> float:
        """Return the input shaft speed."""
        return float(self.sync.y[W_G]) * self.p.ratio(self.active)

    @property
    def output_speed_rad_s(self) -> float:
        """Return the output shaft speed."""
        return float(self.sync.y[W_O])

    @property
    def engine_speed_rad_s(self) -> float:
        """Return the engine speed."""
        return self.w_e

    def idler_speed_rad_s(self, gear: int) -> float:
        """Return the speed of the idler of ``gear`` (it turns with the layshaft)."""
        return self.input_speed_rad_s / self.p.ratio(gear)

    def rail_positions_m(self) -> List[float]:
        """Return each rail's sleeve position, + towards side a (odd gear), 0 neutral."""
        rails = [0.0] * self.p.n_sleeves
        rail = self._rail[self.active - 1]
        if self.phase in ('engaging', 'clash'):
            rails[rail.sleeve] = rail.sign * float(self.sync.y[X_SL])
        elif self.phase in ('engaged', 'pull_out', 'crossing'):
            rails[rail.sleeve] = rail.sign * self.sleeve.position_m
        return rails

    @property
    def gear_label(self) -> str:
        """Return ``N``, the engaged gear, or ``shifting``."""
        if self.phase == 'engaged':
            return str(self.gear)
        return 'N' if self.phase == 'neutral' else 'shifting'

    def stored_energy_j(self) -> float:
        """Return the energy of kernel, engine, pulled sleeve and clutch damper [J]."""
        return self.sync.energy_j() + 0.5 * self.p.engine.inertia_kgm2 * self.w_e ** 2 + \
            self.sleeve.kinetic_j(self.p.synchro) + self.clutch.stored_j()

    # ------------------------------------------------------------ stepping
    def step(self, dt_s: float, inputs: GearboxInputs = GearboxInputs()) -> GearboxStep:
        """
        Advance exactly ``dt_s`` under ``inputs``.

        :raises ConfigError: for a bad ``dt_s`` or input
        :raises ModelFault: when stepping a failed gearbox
        """
        if self.status == 'failed':
            raise ModelFault(f'cannot step a failed gearbox: {self.message}')
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ConfigError(f'dt_s = {dt_s!r} must be a positive finite number')
        check_inputs(inputs)
        self.events, self.reports = [], []
        n = max(1, math.ceil(dt_s / self.p.gearbox.coupling_step_s - 1e-9))
        for _ in range(n):
            self._chunk(dt_s / n, inputs)
            if self.status == 'failed':
                break
        return GearboxStep(self.t, self.phase, self.gear_label, self.events, self.reports,
                           self.status, self.message)

    def _chunk(self, h: float, u: GearboxInputs) -> None:
        if self.phase == 'neutral':
            self._choose_target(u.shift_force_n)
        self._open_record(u)
        sync, i = self.sync, self._ratio[self.active - 1]
        w_in, w_o = float(sync.y[W_G]) * i, float(sync.y[W_O])
        t_cl = self.clutch.torque_nm(u.clutch, self.w_e - w_in)
        t_film_in, t_film_out = self._films(w_in, w_o)
        sync.C[_IN], sync.C[_OUT] = i * (t_cl + t_film_in), t_film_out
        if self.drag.active:   # the measured drag at this speed, as the kernel's Coulomb
            sync.P[_T1] = i * (self.p.gearbox.input_drag_coulomb_nm +
                               self.drag.magnitude_nm(w_in))
        th_g, th_o = float(sync.y[TH_G]), float(sync.y[TH_O])
        sync.advance(h, self._kernel_knob(u.shift_force_n))
        d_in, d_o = (float(sync.y[TH_G]) - th_g) * i, float(sync.y[TH_O]) - th_o
        self.ledger.hook(t_cl * d_in, t_film_in * d_in + t_film_out * d_o)
        self._engine(h, u, t_cl, d_in)
        self.t += h
        if sync.status == 'failed':
            self._fail(sync.message)
            return
        self._pull(h, u.shift_force_n)
        free = self.phase == 'neutral' and sync.phase == Phase.NEUTRAL
        self.ledger.selector(*self.selector.step(h, u.select_force_n, free))
        self._follow_kernel()

    def _engine(self, h: float, u: GearboxInputs, t_cl: float, d_in: float) -> None:
        e = self.p.engine
        w0 = self.w_e
        t_e = engine_torque_nm(e, w0, u.throttle_nm)
        friction = e.friction_nm * math.tanh(w0 / 0.5)
        self.w_e = w0 + h * (t_e - t_cl) / e.inertia_kgm2
        mean = 0.5 * (w0 + self.w_e)   # exact work of a torque held over the step
        wound = self.clutch.advance(u.clutch, mean * h - d_in)
        self.ledger.engine((t_e + friction) * mean * h, friction * mean * h,
                           t_cl * (mean * h - d_in) - wound)

    def _films(self, w_in: float, w_o: float) -> tuple:
        """
        Return the other rings' oil-film cross terms at the input shaft and the output.

        The film of ring j, c_j (w_j - w_o), acts on idler j and, reacting, on the hub;
        its viscous parts -c_j w_j and -c_j w_o are in the kernel (``GearboxParams.side``),
        the cross terms c_j w_o (on idler j) and c_j w_j (on the hub) are these.
        """
        t_in = t_out = 0.0
        skip = self.active - 1
        for k, (i, c) in enumerate(zip(self._ratio, self._film)):
            if k != skip:
                t_in += c * w_o / i
                t_out += c * w_in / i
        return t_in, t_out

    # ------------------------------------------------------------ the shift axis
    def _choose_target(self, force: float) -> None:
        """In neutral: make the kernel that of the gear the selected rail is pushed to."""
        k = self.selector.selected()
        if k is None or force == 0.0:
            return
        target = gear_of(k, force, self.p.n_gears)
        if target is not None and target != self.active:
            self._activate(target, self.input_speed_rad_s, self.output_speed_rad_s,
                           *self._driveline())

    def _kernel_knob(self, force: float) -> float:
        if self.phase in ('engaging', 'clash'):
            return self._rail[self.active - 1].sign * force
        if self.phase == 'neutral':
            k = self.selector.selected()
            if k is not None and gear_of(k, force, self.p.n_gears) == self.active:
                return self._rail[self.active - 1].sign * force
        return 0.0

    def _pull(self, h: float, force: float) -> None:
        """Pull-out of the engaged gear and the crossing to neutral (sleeve side)."""
        if self.phase not in ('engaged', 'pull_out', 'crossing'):
            return
        rail, s = self._rail[self.active - 1], self.p.synchro
        pull_n = -rail.sign * s.linkage.efficiency * s.linkage.ratio * force
        if self.phase == 'engaged' and pull_n <= 0.0 and self.record is None:
            return      # nothing pulls: the loaded dogs need not be looked at
        side = self.p.side(self.active)
        t_dog = pull.dog_torque_nm(self.sync) if self.phase != 'crossing' else 0.0
        resist = pull.resistance_n(self.p.gearbox, side, t_dog)
        if self.phase == 'engaged':
            self.sleeve.resistance_n = resist
            if self.record is not None:
                self.record.pull_out_force_n = resist   # what the pull has to overcome
            if pull_n <= resist:
                return
            self.phase = 'pull_out'
            self.events.append((self.t, f'pull-out of gear {self.active} at {resist:.4g} N'))
        if self.phase == 'crossing':
            resist = 0.0
        if self.record is not None:
            self.record.pull_out_force_n = max(self.record.pull_out_force_n or 0.0, resist)
        work, loss, impact = self.sleeve.step(h, pull_n, resist, s)
        self.ledger.sleeve(work, loss, impact)
        if self.phase == 'pull_out' and self.sleeve.position_m <= \
                side.sleeve.gear_chamfer_position_m:
            self._disengage()
        elif self.phase == 'crossing' and self.sleeve.position_m <= 0.0:
            self.phase = 'neutral'
            self.events.append((self.t, 'sleeve in neutral'))
            if self.record is not None:
                self.record.t_neutral = self.t

    def _disengage(self) -> None:
        """Let the sleeve teeth leave the dogs: the input side turns free of the output."""
        self.phase, self.gear = 'crossing', None
        self.events.append((self.t, f'dogs of gear {self.active} disengaged'))
        if self.record is not None:
            self.record.t_disengaged = self.t
        self._activate(self.active, self.input_speed_rad_s, self.output_speed_rad_s,
                       *self._driveline())

    def _follow_kernel(self) -> None:
        """Take the gearbox phase from the kernel's: engagement, clash, abort."""
        kp = self.sync.phase
        if self.phase == 'neutral' and kp != Phase.NEUTRAL:
            self.phase = 'engaging'
            self.events.append((self.t, f'engaging gear {self.active}'))
            if self.record is not None:
                self.record.t_engage = self.t
                self.record.delta_omega_engage = float(self.sync.y[W_G] - self.sync.y[W_O])
        elif self.phase in ('engaging', 'clash'):
            if kp == Phase.ENGAGED:
                self.phase, self.gear = 'engaged', self.active
                self.sleeve.engage(self.p.side(self.active).sleeve.travel_m)
                self.events.append((self.t, f'gear {self.active} engaged'))
            elif kp == Phase.CLASH:
                self.phase = 'clash'
            elif kp == Phase.NEUTRAL:
                self.phase = 'neutral'
        for report in self.sync.reports:
            self._close(report['outcome'], report)

    # ------------------------------------------------------------ shift records
    def _open_record(self, u: GearboxInputs) -> None:
        if self.record is not None or u.shift_force_n == 0.0:
            return
        if self.phase == 'engaged':
            sign = self._rail[self.active - 1].sign
            if sign * u.shift_force_n >= 0.0:
                return
        elif self.phase != 'neutral':
            return
        self.record = ShiftRecord(self.t, self.gear, self.ledger.totals(
            self.stored_energy_j(), self.sync.y))
        if self.phase == 'neutral':
            self.record.t_neutral = self.t

    def close_shift(self, outcome: str) -> Optional[dict]:
        """End the open shift with ``outcome`` (e.g. ``pull_out_blocked``); return its report."""
        if self.record is None:
            return None
        return self._close(outcome, None)

    def _close(self, outcome: str, kernel_report: Optional[dict]) -> Optional[dict]:
        if self.record is None:
            return None
        totals = self.ledger.totals(self.stored_energy_j(), self.sync.y)
        report = self.record.finish(self.t, outcome, kernel_report, self.kernel_t0,
                                    self.active, self._rail[self.active - 1], totals)
        self.record = None
        self.reports.append(report)
        return report

    # ------------------------------------------------------------ kernels
    def _driveline(self) -> tuple:
        y = self.sync.y
        return float(y[TH_O] - y[TH_D]), float(y[W_D])

    def _model(self, gear: int) -> Synchronizer:
        if gear not in self._models:
            self._models[gear] = Synchronizer(self.p.side(gear))
        return self._models[gear]

    def _activate(self, gear: int, w_in: float, w_o: float, windup: float,
                  w_d: float) -> None:
        """Make ``gear``'s kernel the active one, in neutral, at these speeds."""
        old = self.sync
        before = self.stored_energy_j() if old is not None else None
        if old is not None:
            self.ring_temperature_k[self.active - 1] = float(old.y[T_RING])
            self.ledger.bank(old.y)
        sync = self._model(gear)
        sync.reset(InitialState(w_in / self.p.ratio(gear), w_o,
                                self.ring_temperature_k[gear - 1]),
                   self.mesh_angle_rad, self.rng.randrange(2 ** 31))
        sync.y[TH_O], sync.y[TH_D], sync.y[W_D] = windup, 0.0, w_d
        sync.evaluate()
        self.sync, self.active, self.kernel_t0 = sync, gear, self.t
        if before is not None:
            self.ledger.switch(before - self.stored_energy_j())

    def _lock_engaged(self) -> None:
        """Start engaged in the active gear: the kernel's sleeve at its end stop."""
        sync, travel = self.sync, self.p.side(self.active).sleeve.travel_m
        sync.y[X_SL] = travel
        sync.y[X_FK] = travel if self.p.synchro.linkage.stiffness_n_per_m > 0 else 0.0
        sync.y[W_G] = sync.y[W_SR] = sync.y[W_O]
        sync.phase = Phase.ENGAGED
        sync.evaluate()
        self.phase, self.gear = 'engaged', self.active
        self.sleeve.engage(travel)
        self.selector.position_m = self.selector.plane_m(rail_of(self.active,
                                                                 self.p.n_gears).sleeve)

    def _fail(self, message: str) -> None:
        self.status, self.message, self.phase = 'failed', message, 'failed'
        self._close('failed', None)
