"""
Gearbox parameters: frozen, validated groups around the synchronizer's own.

A layshaft gearbox of N forward gears (``model.gearbox``), its clutch
(``model.clutch``), engine (``model.engine``) and H-pattern selector
(``model.selector``).  The synchronizer groups of ``SynchroParams`` (cone, chamfer,
gear, ring, sleeve, detent, linkage, output, driveline, ...) are shared by every side;
``model.gear_<m>.<group>.<name>`` overrides the cone, chamfer, gear (dogs) or ring of
the side of gear m.  ``model.input.*`` is derived (the input side reflected to the
idler, ``reflected_inertia_kgm2``) and refused here.
"""

from dataclasses import dataclass, field, fields, replace
from typing import Any, Dict, Mapping, Tuple

from synchro_ros.errors import ConfigError
from synchro_ros.model.params import _coerce, _flatten, _Group, _p, SynchroParams

MAX_GEARS = 12
SIDE_GROUPS = ('cone', 'chamfer', 'gear', 'ring')


@dataclass(frozen=True)
class GearboxGroup(_Group):
    """Ratios, inertias and drag of the layshaft gearbox (first gear first)."""

    GROUP = 'gearbox'
    ratios: tuple = _p((3.58, 2.02, 1.35, 1.03, 0.84, 0.69), '-', 0.2, 20.0,
                       'i_m = input / output speed in gear m, first gear first')
    input_inertia_kgm2: float = _p(0.006, 'kg*m^2', 1e-5, 50.0,
                                   'clutch disc, input shaft and layshaft at the input shaft')
    idler_inertias_kgm2: tuple = _p((3e-4, 4e-4, 5e-4, 6e-4, 7e-4, 8e-4), 'kg*m^2', 1e-7,
                                    10.0, 'idler gear m at the idler, one per gear')
    input_drag_viscous_nms: float = _p(0.002, 'N*m*s/rad', 0.0, 1.0,
                                       'viscous drag of the input side at the input shaft')
    input_drag_coulomb_nm: float = _p(0.3, 'N*m', 0.0, 20.0,
                                      'bearing and seal drag at the input shaft')
    drag_table_speed_rad_s: tuple = _p((), 'rad/s', 0.0, 1e4,
                                       'input shaft speeds of a measured drag table')
    drag_table_torque_nm: tuple = _p((), 'N*m', 0.0, 100.0,
                                     'drag torque at those speeds, one row per temperature')
    drag_table_temperature_k: tuple = _p((), 'K', 200.0, 500.0,
                                         'oil temperatures of the table rows (empty: one row)')
    engaged_detent_force_n: float = _p(40.0, 'N', 0.0, 1e4,
                                       'rail detent holding an engaged gear, at the sleeve')
    dog_back_taper_deg: float = _p(3.0, 'deg', 0.0, 10.0,
                                   'back taper of the dog flanks: a loaded gear holds itself in')
    coupling_step_s: float = _p(1e-3, 's', 1e-5, 5e-3,
                                'step at which clutch, engine and drag torques are updated')


@dataclass(frozen=True)
class ClutchGroup(_Group):
    """Dry clutch between engine and input shaft: 0 open ... 1 closed."""

    GROUP = 'clutch'
    drag_torque_nm: float = _p(0.5, 'N*m', 0.0, 100.0, 'residual drag of the open clutch')
    capacity_nm: float = _p(300.0, 'N*m', 1.0, 1e5, 'torque capacity of the closed clutch')
    damper_stiffness_nm_per_rad: float = _p(800.0, 'N*m/rad', 1.0, 1e6,
                                            'torsional damper of the clutch disc')
    damper_damping_nms_per_rad: float = _p(2.0, 'N*m*s/rad', 0.0, 1e4,
                                           'damping across the clutch disc damper')


@dataclass(frozen=True)
class EngineGroup(_Group):
    """Engine inertia with an idle-speed governor."""

    GROUP = 'engine'
    inertia_kgm2: float = _p(0.15, 'kg*m^2', 1e-3, 100.0, 'crankshaft, flywheel, clutch cover')
    idle_speed_rad_s: float = _p(84.0, 'rad/s', 10.0, 500.0, 'governed idle speed')
    governor_gain_nms: float = _p(3.0, 'N*m*s/rad', 0.0, 1e3,
                                  'governor torque per rad/s below idle')
    max_torque_nm: float = _p(200.0, 'N*m', 1.0, 1e4, 'largest torque of governor + throttle')
    friction_nm: float = _p(15.0, 'N*m', 0.0, 1e3, 'motoring friction off throttle')


@dataclass(frozen=True)
class SelectorGroup(_Group):
    """H-pattern shift gate: one plane (rail) per sleeve, spring-centred."""

    GROUP = 'selector'
    plane_spacing_m: float = _p(0.02, 'm', 1e-3, 0.2, 'knob travel between select planes')
    neutral_plane: int = _p(1, '-', 0, MAX_GEARS, 'plane the centring springs return to')
    mass_kg: float = _p(0.6, 'kg', 0.01, 100.0, 'knob, hand and select linkage at the knob')
    centring_stiffness_n_per_m: float = _p(600.0, 'N/m', 0.0, 1e6,
                                           'select centring spring at the knob')
    damping_ns_per_m: float = _p(25.0, 'N*s/m', 0.0, 1e5, 'select linkage damping')
    band_m: float = _p(0.003, 'm', 1e-4, 0.05,
                       'the finger engages a rail within this of its plane')


_OWN = (('gearbox', GearboxGroup), ('clutch', ClutchGroup), ('engine', EngineGroup),
        ('selector', SelectorGroup))


@dataclass(frozen=True)
class GearboxParams:
    """The gearbox, clutch, engine and selector, the shared synchronizer and side overrides."""

    gearbox: GearboxGroup = field(default_factory=GearboxGroup)
    clutch: ClutchGroup = field(default_factory=ClutchGroup)
    engine: EngineGroup = field(default_factory=EngineGroup)
    selector: SelectorGroup = field(default_factory=SelectorGroup)
    synchro: SynchroParams = field(default_factory=SynchroParams)
    side_overrides: Tuple[Tuple[int, Tuple[Tuple[str, Any], ...]], ...] = ()

    def __post_init__(self) -> None:
        """Check the rules across groups and build every side's synchronizer once."""
        _check(self)
        sides = tuple(self._build_side(m) for m in range(1, self.n_gears + 1))
        object.__setattr__(self, '_sides', sides)

    @property
    def n_gears(self) -> int:
        """Return the number of forward gears."""
        return len(self.gearbox.ratios)

    @property
    def n_sleeves(self) -> int:
        """Return the number of double-sided sleeves (1/2, 3/4, ...)."""
        return (self.n_gears + 1) // 2

    def ratio(self, gear: int) -> float:
        """Return the ratio of ``gear`` (1-based)."""
        return float(self.gearbox.ratios[gear - 1])

    @property
    def input_side_inertia_kgm2(self) -> float:
        """Return J_input + sum J_idler,j / i_j^2: the whole input side at the input shaft."""
        g = self.gearbox
        return g.input_inertia_kgm2 + sum(j / i ** 2 for j, i in
                                          zip(g.idler_inertias_kgm2, g.ratios))

    def reflected_inertia_kgm2(self, gear: int) -> float:
        """Return J_m = i_m^2 (J_input + sum_j J_idler,j / i_j^2) at the idler of ``gear``."""
        return self.ratio(gear) ** 2 * self.input_side_inertia_kgm2

    def side(self, gear: int) -> SynchroParams:
        """Return the synchronizer parameters of the side of ``gear`` (input reflected)."""
        return self._sides[gear - 1]

    def film_nms(self, gear: int) -> float:
        """Return the oil-film coefficient of the ring on the side of ``gear``."""
        over = dict(dict(self.side_overrides).get(gear, ()))
        return float(over.get('cone.oil_film_drag_nms', self.synchro.cone.oil_film_drag_nms))

    def _build_side(self, gear: int) -> SynchroParams:
        i, g = self.ratio(gear), self.gearbox
        mapping = dict(dict(self.side_overrides).get(gear, ()))
        # The oil films of the other rings (each between its idler and the hub): their
        # viscous parts on the idler and on the output go to the kernel, the cross terms
        # are external torques (``Gearbox._drag``).
        films = [(self.film_nms(j), self.ratio(j)) for j in range(1, self.n_gears + 1)
                 if j != gear]
        mapping.update({'input.inertia_kgm2': self.reflected_inertia_kgm2(gear),
                        'input.drag_viscous_nms': i * i * g.input_drag_viscous_nms + sum(
                            c * (i / r) ** 2 for c, r in films),
                        # The kernel's Coulomb drag, raised to the measured table's
                        # largest torque: its step caps hold for the table too (the
                        # gearbox sets the table's torque at the speed each step).
                        'input.drag_coulomb_nm': i * (g.input_drag_coulomb_nm + max(
                            g.drag_table_torque_nm, default=0.0)),
                        'output.drag_viscous_nms': self.synchro.output.drag_viscous_nms + sum(
                            c for c, _ in films)})
        try:
            return SynchroParams.from_mapping(mapping, base=self.synchro)
        except ConfigError as err:
            raise ConfigError(f'gear {gear}: {err} (model.input.* is reflected from '
                              'model.gearbox.*)') from None

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any],
                     base: 'GearboxParams' = None) -> 'GearboxParams':
        """
        Build gearbox parameters from nested or dotted keys over ``base``.

        :raises ConfigError: for unknown or derived keys and invalid values
        """
        base = base if base is not None else cls()
        own = dict(_OWN)
        updates: Dict[str, Dict[str, Any]] = {}
        sides = {m: dict(v) for m, v in base.side_overrides}
        synchro = {}
        for key, value in _flatten(mapping).items():
            parts = key.split('.')
            parts = parts[1:] if parts[0] == 'model' else parts
            if parts[0] in own and len(parts) == 2:
                if parts[1] not in {f.name for f in fields(own[parts[0]])}:
                    raise ConfigError(f'unknown model parameter: {key}')
                updates.setdefault(parts[0], {})[parts[1]] = _coerce(
                    own[parts[0]], parts[1], value, key)
            elif parts[0].startswith('gear_') and len(parts) == 3:
                sides.setdefault(_side_number(parts[0], key), {})[
                    _side_key(parts[1:], key)] = value
            elif parts[0] == 'input':
                raise ConfigError(f'{key} is derived in a gearbox (from model.gearbox.*)')
            else:
                synchro['.'.join(parts)] = value
        groups = {name: replace(getattr(base, name), **updates.get(name, {}))
                  for name, _ in _OWN}
        params = SynchroParams.from_mapping(synchro, base=base.synchro)
        overrides = tuple(sorted((m, tuple(sorted(v.items()))) for m, v in sides.items()))
        return cls(synchro=params, side_overrides=overrides, **groups)

    def to_mapping(self) -> Dict[str, Any]:
        """Return every parameter as ``{'model.<group>.<name>': value}`` (sides included)."""
        out = {k: v for k, v in self.synchro.to_mapping().items()
               if not k.startswith('model.input.')}
        for name, _ in _OWN:
            group = getattr(self, name)
            for f in fields(group):
                value = getattr(group, f.name)
                out[f'model.{name}.{f.name}'] = list(value) if isinstance(value, tuple) \
                    else value
        for m, items in self.side_overrides:
            for key, value in items:
                out[f'model.gear_{m}.{key}'] = list(value) if isinstance(value, tuple) \
                    else value
        return out


def _side_number(name: str, key: str) -> int:
    number = name[len('gear_'):]
    if not number.isdigit() or not 1 <= int(number) <= MAX_GEARS:
        raise ConfigError(f'unknown model parameter: {key} (gear_<m>, m = 1..{MAX_GEARS})')
    return int(number)


def _side_key(parts: list, key: str) -> str:
    if parts[0] not in SIDE_GROUPS:
        raise ConfigError(f'{key}: a side overrides only {list(SIDE_GROUPS)}')
    return '.'.join(parts)


def _check(p: GearboxParams) -> None:
    """
    Check the rules that tie the gearbox groups together.

    :raises ConfigError: naming the keys and values involved
    """
    g, n = p.gearbox, len(p.gearbox.ratios)
    if not 1 <= n <= MAX_GEARS:
        raise ConfigError(f'model.gearbox.ratios has {n} gears, expected 1 to {MAX_GEARS}')
    if any(b >= a for a, b in zip(g.ratios, g.ratios[1:])):
        raise ConfigError(f'model.gearbox.ratios = {list(g.ratios)} must fall strictly '
                          '(first gear first)')
    if len(g.idler_inertias_kgm2) != n:
        raise ConfigError(f'model.gearbox.idler_inertias_kgm2 has '
                          f'{len(g.idler_inertias_kgm2)} entries, expected one per gear ({n})')
    for m, _ in p.side_overrides:
        if m > n:
            raise ConfigError(f'model.gear_{m}.* names a gear the {n}-speed box does not have')
    _check_table(g)
    if p.clutch.drag_torque_nm > p.clutch.capacity_nm:
        raise ConfigError(f'model.clutch.drag_torque_nm = {p.clutch.drag_torque_nm} must not '
                          f'exceed model.clutch.capacity_nm = {p.clutch.capacity_nm}')
    if p.selector.neutral_plane >= p.n_sleeves:
        raise ConfigError(f'model.selector.neutral_plane = {p.selector.neutral_plane} must be '
                          f'below the number of sleeves ({p.n_sleeves})')
    if 2.0 * p.selector.band_m >= p.selector.plane_spacing_m:
        raise ConfigError(f'model.selector.band_m = {p.selector.band_m} m must be below half '
                          f'model.selector.plane_spacing_m = {p.selector.plane_spacing_m} m')
    # The clutch torque is held over a coupling step: the damper must stay explicit-stable
    # (k h^2 / J < 1/2) and its damping dissipate what the held spring force adds (c >= k h).
    c, h = p.clutch, g.coupling_step_s
    inv_j = 1.0 / p.input_side_inertia_kgm2 + 1.0 / p.engine.inertia_kgm2
    k_max = 0.5 / (h * h * inv_j)
    if c.damper_stiffness_nm_per_rad > k_max:
        raise ConfigError(f'model.clutch.damper_stiffness_nm_per_rad = '
                          f'{c.damper_stiffness_nm_per_rad} N*m/rad is too stiff for '
                          f'model.gearbox.coupling_step_s = {h} s; at most {k_max:.4g}')
    if not c.damper_stiffness_nm_per_rad * h <= c.damper_damping_nms_per_rad <= 1.0 / (h * inv_j):
        raise ConfigError(f'model.clutch.damper_damping_nms_per_rad = '
                          f'{c.damper_damping_nms_per_rad} N*m*s/rad must lie in '
                          f'[{c.damper_stiffness_nm_per_rad * h:.4g}, {1.0 / (h * inv_j):.4g}] '
                          f'for the damper stiffness and model.gearbox.coupling_step_s = {h} s')


def _check_table(g: GearboxGroup) -> None:
    speeds, temps, torques = g.drag_table_speed_rad_s, g.drag_table_temperature_k, \
        g.drag_table_torque_nm
    rows = max(1, len(temps))
    if not speeds and not torques and not temps:
        return
    if len(speeds) < 2 or any(b <= a for a, b in zip(speeds, speeds[1:])):
        raise ConfigError('model.gearbox.drag_table_speed_rad_s must rise strictly with >= 2 '
                          f'entries, got {list(speeds)}')
    if any(b <= a for a, b in zip(temps, temps[1:])):
        raise ConfigError('model.gearbox.drag_table_temperature_k must rise strictly, got '
                          f'{list(temps)}')
    if len(torques) != rows * len(speeds):
        raise ConfigError(f'model.gearbox.drag_table_torque_nm has {len(torques)} entries, '
                          f'expected {rows} row(s) of {len(speeds)} speeds')
