"""
Model parameters: one frozen, validated dataclass per group, and one loader.

Every field carries its unit in its name and a ``spec`` (unit, range, description) in
the dataclass field metadata.  ``SynchroParams.from_mapping`` serves YAML presets, ROS
parameters and ``--set`` overrides alike; the public key of a field is
``model.<group>.<name>``.
"""

from dataclasses import dataclass, field, fields, replace
import math
from typing import Any, Dict, Iterator, Mapping, Tuple

from synchro_ros.errors import ConfigError


def _p(default: Any, unit: str, lo: float, hi: float, description: str,
       choices: Tuple[str, ...] = ()) -> Any:
    """Declare a parameter field with its unit, inclusive range and description."""
    meta = {'unit': unit, 'min': lo, 'max': hi, 'description': description,
            'choices': choices}
    if isinstance(default, (list, tuple)):
        return field(default=tuple(default), metadata=meta)
    return field(default=default, metadata=meta)


def _check_fields(obj: Any, group: str) -> None:
    """
    Validate every field of a parameter group against its spec.

    :raises ConfigError: naming the key, unit, range and value of the first bad field
    """
    for f in fields(obj):
        value = getattr(obj, f.name)
        key = f'model.{group}.{f.name}'
        meta = f.metadata
        if meta['choices']:
            if value not in meta['choices']:
                raise ConfigError(f'{key} = {value!r} is not one of {list(meta["choices"])}')
            continue
        values = value if isinstance(value, tuple) else (value,)
        for v in values:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ConfigError(f'{key} = {v!r} is not a number ({meta["unit"]})')
            if isinstance(f.default, int) and not isinstance(f.default, bool) \
                    and not float(v).is_integer():
                raise ConfigError(f'{key} = {v!r} must be an integer')
            if not (math.isfinite(v) and meta['min'] <= v <= meta['max']):
                unit = '' if meta['unit'] == '-' else f' {meta["unit"]}'
                raise ConfigError(f'{key} = {v!r}{unit} is out of range '
                                  f'[{meta["min"]}, {meta["max"]}]{unit}')


class _Group:
    """Mixin: validate on construction."""

    GROUP = ''

    def __post_init__(self) -> None:
        _check_fields(self, self.GROUP)


@dataclass(frozen=True)
class InputParams(_Group):
    """Body 1: clutch gear, gear wheels, countershaft, clutch disc (reflected)."""

    GROUP = 'input'
    inertia_kgm2: float = _p(0.015, 'kg*m^2', 1e-5, 100.0,
                             'J1, input side reflected to the clutch gear')
    drag_viscous_nms: float = _p(0.001, 'N*m*s/rad', 0.0, 10.0, 'c1: drag T = -c1*omega')
    drag_coulomb_nm: float = _p(0.2, 'N*m', 0.0, 100.0, 'constant drag torque opposing omega')


@dataclass(frozen=True)
class OutputParams(_Group):
    """Body 5: hub, opposite ring, sleeve rotation and output shaft."""

    GROUP = 'output'
    inertia_kgm2: float = _p(0.08, 'kg*m^2', 1e-5, 1e9, 'J5, hub + sleeve + output shaft')
    drag_viscous_nms: float = _p(0.0, 'N*m*s/rad', 0.0, 10.0, 'viscous drag of the output side')
    drag_coulomb_nm: float = _p(0.0, 'N*m', 0.0, 100.0, 'constant drag torque of the output side')


@dataclass(frozen=True)
class DrivelineParams(_Group):
    """Body 6: elastic driveline to the wheels, vehicle inertia reflected to the output."""

    GROUP = 'driveline'
    inertia_kgm2: float = _p(8.0, 'kg*m^2', 1e-5, 1e9,
                             'J_drive, vehicle reflected to the output shaft')
    stiffness_nm_per_rad: float = _p(6000.0, 'N*m/rad', 0.0, 1e7,
                                     'k_drive (0 decouples the vehicle)')
    damping_nms_per_rad: float = _p(15.0, 'N*m*s/rad', 0.0, 1e5, 'c_drive')


@dataclass(frozen=True)
class ConeParams(_Group):
    """Friction cone(s) between clutch gear and synchro ring."""

    GROUP = 'cone'
    count: int = _p(1, '-', 1, 3, 'friction cones in series (double cone = 2)')
    mean_radius_m: float = _p(0.036, 'm', 0.005, 0.2, 'R_c of the outermost cone')
    radius_step_m: float = _p(0.004, 'm', 0.0, 0.05, 'radial step from one cone to the next')
    half_angle_deg: float = _p(6.5, 'deg', 3.0, 15.0, 'cone half angle alpha')
    width_m: float = _p(0.008, 'm', 0.001, 0.05, 'cone face width b (for specific work)')
    friction_coefficient: float = _p(0.10, '-', 0.01, 0.5, 'mu_c (mu0 when slip-dependent)')
    friction_slope_s_per_rad: float = _p(0.0, 's/rad', 0.0, 1e-3,
                                         'mu1 in mu = mu0 + mu1*abs(dw) (+0.3 at 300 rad/s)')
    static_friction_coefficient: float = _p(0.12, '-', 0.01, 0.6, 'mu_cs for lock-up')
    friction_table_slip_rad_s: tuple = _p((), 'rad/s', 0.0, 1e4,
                                          'slip points of a mu table (empty = off)')
    friction_table_mu: tuple = _p((), '-', 0.01, 0.5, 'mu at those slip points')
    oil_film_drag_nms: float = _p(0.0005, 'N*m*s/rad', 0.0, 1.0,
                                  'viscous oil-film coupling gear-ring')


@dataclass(frozen=True)
class ChamferParams(_Group):
    """Ring (blocker) chamfers and clutch-gear (dog) chamfers."""

    GROUP = 'chamfer'
    ring_pointing_angle_deg: float = _p(115.0, 'deg', 60.0, 170.0, '2*delta of the ring chamfers')
    ring_friction_coefficient: float = _p(0.08, '-', 0.0, 0.5, 'mu_i, sleeve on ring chamfer')
    ring_radius_m: float = _p(0.040, 'm', 0.005, 0.25, 'R_i, pitch radius of the ring chamfers')
    gear_pointing_angle_deg: float = _p(115.0, 'deg', 60.0, 170.0, '2*delta_d of the dog chamfers')
    gear_friction_coefficient: float = _p(0.08, '-', 0.0, 0.5, 'mu_d, sleeve on dog chamfer')
    gear_radius_m: float = _p(0.042, 'm', 0.005, 0.25, 'R_d, pitch radius of the dog teeth')


@dataclass(frozen=True)
class GearParams(_Group):
    """Dog teeth of the clutch gear and their contact with the sleeve."""

    GROUP = 'gear'
    dog_teeth: int = _p(32, '-', 8, 120, 'N, number of dog teeth')
    backlash_deg: float = _p(1.0, 'deg', 0.0, 10.0,
                             'total angular backlash sleeve tooth in gear gap')
    tip_land_deg: float = _p(0.4, 'deg', 0.0, 5.0, 'flat land width of each tooth tip')
    contact_stiffness_n_per_m: float = _p(2.0e6, 'N/m', 1e4, 1e9,
                                          'sleeve-gear tooth contact stiffness')
    contact_damping_ns_per_m: float = _p(400.0, 'N*s/m', 0.0, 1e6,
                                         'sleeve-gear tooth contact damping')
    clash_speed_threshold_rad_s: float = _p(
        10.0, 'rad/s', 0.01, 1e3,
        'blocking lost, or a returning sleeve at the end stop, above this slip is a clash')


@dataclass(frozen=True)
class RingParams(_Group):
    """Body 2: synchro (blocker) ring."""

    GROUP = 'ring'
    mass_kg: float = _p(0.06, 'kg', 0.005, 5.0, 'm_sr')
    inertia_kgm2: float = _p(8.0e-5, 'kg*m^2', 1e-7, 0.1, 'J_sr')
    axial_gap_m: float = _p(0.6e-3, 'm', 1e-5, 5e-3, 'axial travel of the ring to cone contact')
    index_play_deg: float = _p(2.5, 'deg', 0.1, 20.0,
                               'phi_idx, ring rotation to its index position')
    axial_stiffness_n_per_m: float = _p(0.0, 'N/m', 0.0, 1e10,
                                        'elastic ring deformation (0 = rigid)')
    boost_angle_deg: float = _p(0.0, 'deg', 0.0, 45.0, 'hub boost surface angle (0 = no boost)')


@dataclass(frozen=True)
class SleeveParams(_Group):
    """Body 3: sliding sleeve and its axial geometry (x = 0 neutral)."""

    GROUP = 'sleeve'
    mass_kg: float = _p(0.35, 'kg', 0.05, 10.0, 'm_sl')
    drag_viscous_ns_per_m: float = _p(2.0, 'N*s/m', 0.0, 1e4, 'axial viscous drag of the sleeve')
    ring_chamfer_position_m: float = _p(2.2e-3, 'm', 1e-4, 0.03,
                                        'sleeve travel to the ring chamfer tips')
    gear_chamfer_position_m: float = _p(5.0e-3, 'm', 1e-4, 0.04,
                                        'sleeve travel to the dog chamfer tips')
    travel_m: float = _p(9.0e-3, 'm', 1e-3, 0.05, 'sleeve travel neutral to end stop')


@dataclass(frozen=True)
class DetentParams(_Group):
    """Body 4: strut detent (struts, springs, balls) as one lumped unit."""

    GROUP = 'detent'
    kind: str = _p('strut', '-', 0, 0, 'strut, or ball (strutless)', ('strut', 'ball'))
    count: int = _p(3, '-', 1, 12, 'n struts or balls')
    mass_kg: float = _p(0.03, 'kg', 0.0, 1.0, 'm_sd, all struts')
    spring_stiffness_n_per_m: float = _p(1.2e4, 'N/m', 1.0, 1e7, 'k per strut spring')
    preload_compression_m: float = _p(2.0e-3, 'm', 0.0, 0.02, 'y0, spring compression when seated')
    max_compression_m: float = _p(1.0e-3, 'm', 1e-5, 0.01, 'y_max, radial lift at release')
    ramp_angle_deg: float = _p(45.0, 'deg', 5.0, 80.0, 'gamma, detent ramp angle')
    friction_coefficient: float = _p(0.1, '-', 0.0, 0.5,
                                     'mu_d of ball/strut on sleeve and ring lugs')
    neutral_hold_force_n: float = _p(20.0, 'N', 0.0, 1e4,
                                     'rail detent holding the sleeve in neutral (strut kind)')


@dataclass(frozen=True)
class LinkageParams(_Group):
    """Shift linkage from knob to sleeve (ratio, efficiency, stiffness, inertia)."""

    GROUP = 'linkage'
    ratio: float = _p(6.0, '-', 0.1, 100.0, 'i: F_sleeve = efficiency*ratio*F_knob')
    efficiency: float = _p(0.9, '-', 0.1, 1.0, 'eta')
    stiffness_n_per_m: float = _p(2.0e5, 'N/m', 0.0, 1e9,
                                  'linkage stiffness at the sleeve (0 = rigid)')
    damping_ns_per_m: float = _p(600.0, 'N*s/m', 0.0, 1e6, 'linkage damping at the sleeve')
    mass_kg: float = _p(6.0, 'kg', 0.0, 1000.0,
                        'knob, hand, lever and fork mass reflected to the sleeve')


@dataclass(frozen=True)
class ActuationParams(_Group):
    """Velocity-driven sleeve (automated actuator): a position servo with force limit."""

    GROUP = 'actuation'
    servo_stiffness_n_per_m: float = _p(3.0e5, 'N/m', 1.0, 1e8, 'servo position gain')
    servo_damping_ns_per_m: float = _p(1000.0, 'N*s/m', 0.0, 1e6, 'servo velocity gain')
    max_force_n: float = _p(800.0, 'N', 1.0, 1e5, 'actuator force limit')


@dataclass(frozen=True)
class ThermalParams(_Group):
    """Lumped ring heating."""

    GROUP = 'thermal'
    specific_heat_j_per_kgk: float = _p(450.0, 'J/(kg*K)', 50.0, 5000.0, 'c_p of the ring')
    heat_transfer_w_per_k: float = _p(2.0, 'W/K', 0.0, 1e4, 'h, ring to oil')
    oil_temperature_k: float = _p(353.15, 'K', 200.0, 500.0, 'T_oil, constant')


@dataclass(frozen=True)
class NumericsParams(_Group):
    """Integrator settings (not physics)."""

    GROUP = 'numerics'
    max_step_s: float = _p(1e-3, 's', 1e-6, 0.01, 'largest internal step away from contacts')
    contact_step_s: float = _p(1e-4, 's', 1e-7, 1e-3, 'largest internal step during dog contact')
    event_tolerance_s: float = _p(1e-8, 's', 1e-12, 1e-4, 'time tolerance of event location')


_GROUPS = (('input', InputParams), ('output', OutputParams), ('driveline', DrivelineParams),
           ('cone', ConeParams), ('chamfer', ChamferParams), ('gear', GearParams),
           ('ring', RingParams), ('sleeve', SleeveParams), ('detent', DetentParams),
           ('linkage', LinkageParams), ('actuation', ActuationParams),
           ('thermal', ThermalParams), ('numerics', NumericsParams))


@dataclass(frozen=True)
class SynchroParams:
    """All model parameters, one frozen group each; cross-group rules checked here."""

    input: InputParams = field(default_factory=InputParams)
    output: OutputParams = field(default_factory=OutputParams)
    driveline: DrivelineParams = field(default_factory=DrivelineParams)
    cone: ConeParams = field(default_factory=ConeParams)
    chamfer: ChamferParams = field(default_factory=ChamferParams)
    gear: GearParams = field(default_factory=GearParams)
    ring: RingParams = field(default_factory=RingParams)
    sleeve: SleeveParams = field(default_factory=SleeveParams)
    detent: DetentParams = field(default_factory=DetentParams)
    linkage: LinkageParams = field(default_factory=LinkageParams)
    actuation: ActuationParams = field(default_factory=ActuationParams)
    thermal: ThermalParams = field(default_factory=ThermalParams)
    numerics: NumericsParams = field(default_factory=NumericsParams)

    def __post_init__(self) -> None:
        """Check the rules that tie groups together."""
        from synchro_ros.model.derived import check_consistency
        check_consistency(self)

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any],
                     base: 'SynchroParams' = None) -> 'SynchroParams':
        """
        Build parameters from nested or dotted keys, over ``base`` (defaults if None).

        Accepts ``{'cone': {'count': 2}}``, ``{'cone.count': 2}`` and
        ``{'model.cone.count': 2}`` alike.

        :raises ConfigError: for unknown keys (all listed) or invalid values
        """
        flat = _flatten(mapping)
        known = dict(_GROUPS)
        updates: Dict[str, Dict[str, Any]] = {}
        unknown = []
        for key, value in flat.items():
            parts = key.split('.')
            if parts[0] == 'model':
                parts = parts[1:]
            if len(parts) != 2 or parts[0] not in known or \
                    parts[1] not in {f.name for f in fields(known[parts[0]])}:
                unknown.append(key)
                continue
            updates.setdefault(parts[0], {})[parts[1]] = _coerce(
                known[parts[0]], parts[1], value, key)
        if unknown:
            raise ConfigError('unknown model parameter(s): ' + ', '.join(sorted(unknown)))
        base = base if base is not None else cls()
        # Groups without updates are taken as they are (validated when they were built).
        groups = {name: replace(getattr(base, name), **updates[name]) if name in updates
                  else getattr(base, name) for name, _ in _GROUPS}
        return cls(**groups)

    def to_mapping(self) -> Dict[str, Any]:
        """Return every parameter as ``{'model.<group>.<name>': value}``."""
        out = {}
        for name, _ in _GROUPS:
            group = getattr(self, name)
            for f in fields(group):
                value = getattr(group, f.name)
                out[f'model.{name}.{f.name}'] = list(value) if isinstance(value, tuple) else value
        return out


@dataclass(frozen=True)
class ParamSpec:
    """Public description of one model parameter (for ROS declarations and docs)."""

    key: str
    default: Any
    unit: str
    min: float
    max: float
    description: str
    choices: Tuple[str, ...]


def param_specs() -> Iterator[ParamSpec]:
    """Yield the spec of every model parameter in declaration order."""
    for name, group in _GROUPS:
        for f in fields(group):
            m = f.metadata
            yield ParamSpec(f'model.{name}.{f.name}', f.default, m['unit'], m['min'],
                            m['max'], m['description'], m['choices'])


def _flatten(mapping: Mapping[str, Any], prefix: str = '') -> Dict[str, Any]:
    out = {}
    for key, value in mapping.items():
        full = f'{prefix}{key}'
        if isinstance(value, Mapping):
            out.update(_flatten(value, full + '.'))
        else:
            out[full] = value
    return out


def _coerce(group: type, name: str, value: Any, key: str) -> Any:
    """Convert strings and lists to the field's type; leave range checks to the group."""
    default = next(f.default for f in fields(group) if f.name == name)
    try:
        if isinstance(default, tuple):
            if isinstance(value, str):
                value = [v for v in value.strip('[]').split(',') if v.strip()]
            return tuple(float(v) for v in value)
        if isinstance(default, str):
            return str(value)
        if isinstance(value, bool):
            raise ValueError('boolean')
        number = float(value)
        if isinstance(default, int):
            return int(number) if number.is_integer() else number
        return number
    except (TypeError, ValueError):
        raise ConfigError(f'{key} = {value!r} is not a valid value') from None
