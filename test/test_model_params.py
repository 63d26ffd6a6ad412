"""Parameter validation, unknown keys, YAML/override parity and the model's purity."""

import dataclasses
import subprocess
import sys

import pytest
from synchro_ros.errors import ConfigError
from synchro_ros.io.config import load_preset, preset_path
from synchro_ros.model import param_specs, SynchroParams
from synchro_ros.model.derived import Derived
import yaml

SPECS = [s for s in param_specs() if not s.choices and not isinstance(s.default, tuple)]


@pytest.mark.parametrize('spec', SPECS, ids=[s.key for s in SPECS])
def test_every_parameter_refuses_values_out_of_range(spec):
    bad = spec.max * 10 + 1 if spec.max > 0 else spec.max + 1
    with pytest.raises(ConfigError) as err:
        SynchroParams.from_mapping({spec.key: bad})
    text = str(err.value)
    # The message names the key, the range and the value (and the unit if it has one).
    assert spec.key in text and str(spec.min) in text and str(spec.max) in text
    assert repr(float(bad) if not isinstance(spec.default, int) else bad) in text or \
        str(bad) in text
    if spec.unit != '-':
        assert spec.unit in text


def test_each_group_validates_on_construction():
    groups = {f.name: f.type for f in dataclasses.fields(SynchroParams)}
    for name in groups:
        group = getattr(SynchroParams(), name)
        first = dataclasses.fields(group)[0]
        if isinstance(getattr(group, first.name), str):
            value = 'nonsense'
        else:
            value = first.metadata['max'] * 10 + 1
        with pytest.raises(ConfigError, match=f'model.{name}.{first.name}'):
            type(group)(**{first.name: value})


def test_non_numbers_and_bad_choices_are_refused():
    with pytest.raises(ConfigError, match='model.cone.count'):
        SynchroParams.from_mapping({'model.cone.count': 'two'})
    with pytest.raises(ConfigError, match='must be an integer'):
        SynchroParams.from_mapping({'model.cone.count': 1.5})
    with pytest.raises(ConfigError, match="model.detent.kind = 'spring'"):
        SynchroParams.from_mapping({'model.detent.kind': 'spring'})
    with pytest.raises(ConfigError, match='model.input.inertia_kgm2'):
        SynchroParams.from_mapping({'model.input.inertia_kgm2': float('nan')})


def test_unknown_keys_are_all_listed():
    with pytest.raises(ConfigError) as err:
        SynchroParams.from_mapping({'model.cone.colour': 1, 'gearbox.x': 2,
                                    'model.cone.count': 2})
    assert 'model.cone.colour' in str(err.value) and 'gearbox.x' in str(err.value)


def test_cross_group_rules():
    with pytest.raises(ConfigError, match='static_friction_coefficient'):
        SynchroParams.from_mapping({'cone.static_friction_coefficient': 0.05})
    with pytest.raises(ConfigError, match='model.sleeve.travel_m'):
        SynchroParams.from_mapping({'sleeve.travel_m': 0.006})
    with pytest.raises(ConfigError, match='friction_table'):
        SynchroParams.from_mapping({'cone.friction_table_slip_rad_s': [0, 10],
                                    'cone.friction_table_mu': [0.1]})
    with pytest.raises(ConfigError, match='self-locking'):
        SynchroParams.from_mapping({'ring.boost_angle_deg': 45.0})


@pytest.mark.parametrize('preset', ['passenger_car', 'heavy_truck'])
def test_yaml_and_overrides_give_the_same_parameters(preset):
    from_yaml = load_preset(preset).params
    doc = yaml.safe_load(preset_path(preset).read_text())['model']
    flat = {f'model.{g}.{k}': str(v) for g, group in doc.items() for k, v in group.items()}
    from_strings = SynchroParams.from_mapping(flat)          # as --set / ROS strings
    assert from_strings == from_yaml
    assert SynchroParams.from_mapping(from_yaml.to_mapping()) == from_yaml


@pytest.mark.parametrize('preset', ['passenger_car', 'heavy_truck'])
def test_presets_meet_their_documented_design_figures(preset):
    p = load_preset(preset).params
    d = Derived(p)
    lo, hi = (50.0, 150.0) if preset == 'passenger_car' else (100.0, 300.0)
    assert lo <= d.release_force_n <= hi         # detent release force (physics.md s4)
    assert d.blocking_margin > 1.0               # blocking condition holds


def test_model_package_is_pure():
    # rclpy, mcap and yaml made unimportable: the model still imports and runs a shift
    # (numba reads its optional yaml config only if yaml is there).
    code = ('import sys\n'
            'class Block:\n'
            '    def find_spec(self, name, *args):\n'
            "        if name.split('.')[0] in ('rclpy', 'mcap', 'yaml'):\n"
            '            raise ImportError(name)\n'
            'sys.meta_path.insert(0, Block())\n'
            'from synchro_ros.model import simulate\n'
            "sys.exit(0 if simulate().report['completed'] else 1)\n")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr


def test_model_doc_lists_every_parameter():
    from pathlib import Path
    doc = (Path(__file__).resolve().parents[1] / 'docs' / 'model.md').read_text()
    missing = [s.key for s in param_specs() if f'`{s.key}`' not in doc]
    assert not missing


def test_the_swing_step_resolves_the_mode_of_the_actuation_that_drives() -> None:
    # Derived.swing_step_s: h*|lambda| = 0.5 of the elastic linkage's moving-sleeve mode
    # (force actuation) or of the servo's mode on the sleeve's mass (velocity actuation).
    from synchro_ros.model.layout import pack_params, Par
    p = load_preset('passenger_car').params
    d = Derived(p)
    m_s, act, lk = d.sleeve_mass_kg, p.actuation, p.linkage
    servo = max((act.servo_stiffness_n_per_m / m_s) ** 0.5, act.servo_damping_ns_per_m / m_s)
    m_r = 1.0 / (1.0 / m_s + 1.0 / lk.mass_kg)
    link = max((lk.stiffness_n_per_m / m_r) ** 0.5, lk.damping_ns_per_m / m_r)
    assert d.swing_step_s(True) == pytest.approx(0.5 / servo)
    assert d.swing_step_s(False) == pytest.approx(0.5 / link)
    for velocity_mode in (False, True):
        assert pack_params(p, d, velocity_mode)[Par.SWING_STEP] == d.swing_step_s(velocity_mode)
