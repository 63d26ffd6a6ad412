"""Sensors on the twin's joint_states: the pure model, the parameters, a real plant twin."""

import math
import pathlib

import numpy as np
import pytest
from synchro_ros.errors import ConfigError
from synchro_ros.io import cdr, session_reader
from synchro_ros.io.resimulate import resimulate, states_at_stamps
from synchro_ros.io.sensors import gaussian, JointSensors, SensorParams
from synchro_ros.io.twin_session import decode_config, encode_config
from synchro_ros.model import InitialState, SynchroParams
from synchro_ros.ros import twin_params as tp


def truth(k: int, period_ns: int = 2_000_000):
    t = k * period_ns * 1e-9
    pos = [300.0 * t - 50.0 * t * t, 0.01, 0.003 * t, 210.0 * t, 210.0 * t - 1e-3]
    vel = [300.0 - 100.0 * t, 250.0, 0.003, 210.0, 210.0]
    eff = [5.0, -5.0, 400.0, 1.0, 1.0]
    return k * period_ns, pos, vel, eff


def test_noise_is_deterministic_white_and_of_the_given_spread() -> None:
    draws = np.array([gaussian(3, 1000 * k, 0) for k in range(20000)])
    assert abs(draws.mean()) < 0.03 and draws.std() == pytest.approx(1.0, rel=0.03)
    assert abs(np.corrcoef(draws[1:], draws[:-1])[0, 1]) < 0.03
    assert gaussian(3, 5, 1) == gaussian(3, 5, 1) != gaussian(4, 5, 1)
    p = SensorParams(True, speed_noise_rad_s=0.5, position_noise_m=1e-4, force_noise_n=3.0,
                     seed=9)
    a, b = JointSensors(p), JointSensors(p)
    out_a = [a.sense(*truth(k)) for k in range(2000)]
    assert out_a == [b.sense(*truth(k)) for k in range(2000)]
    speed = np.array([o[1][0] - truth(k)[2][0] for k, o in enumerate(out_a)])
    force = np.array([o[2][2] - 400.0 for o in out_a])
    assert speed.std() == pytest.approx(0.5, rel=0.08)
    assert force.std() == pytest.approx(3.0, rel=0.08)
    assert all(o[2][0] == 5.0 for o in out_a)    # torques as they are ...
    torque = JointSensors(SensorParams(True, torque_noise_nm=0.4, seed=9))
    cone = np.array([torque.sense(*truth(k))[2][0] - 5.0 for k in range(2000)])
    assert cone.std() == pytest.approx(0.4, rel=0.08)    # ... unless torque noise is on


def test_encoder_quantizes_angles_and_differentiates_counts() -> None:
    sensors = JointSensors(SensorParams(True, encoder_pulses_per_rev=1000))
    q = 2 * math.pi / 1000
    first = sensors.sense(*truth(1))
    assert first[1][0] == 300.0 - 100.0 * 0.002        # no earlier count: the true speed
    out = [sensors.sense(*truth(k)) for k in range(2, 200)]
    for pos, vel, _ in out:
        assert pos[0] / q == pytest.approx(round(pos[0] / q), abs=1e-9)
        assert vel[0] / (q / 0.002) == pytest.approx(round(vel[0] / (q / 0.002)), abs=1e-6)
    mean_speed = np.mean([v[0] for _, v, _ in out])
    assert mean_speed == pytest.approx(np.mean([truth(k)[2][0] for k in range(2, 200)]),
                                       abs=0.3)


def test_latency_delays_samples() -> None:
    sensors = JointSensors(SensorParams(True, latency_s=0.006))
    out = [sensors.sense(*truth(k)) for k in range(1, 10)]
    assert out[0][1][0] == out[1][1][0] == out[2][1][0] == truth(1)[2][0]
    assert out[5][1][0] == truth(3)[2][0]


@pytest.mark.parametrize('name, value', [
    ('speed_noise_rad_s', -1.0), ('speed_noise_rad_s', math.nan), ('latency_s', 2.0),
    ('encoder_pulses_per_rev', 2.5), ('seed', -1), ('enabled', 1)])
def test_invalid_sensor_values_are_refused_with_the_name(name: str, value) -> None:
    with pytest.raises(ConfigError, match=f'sensors.{name}') as err:
        SensorParams(**{name: value})
    assert repr(value) in str(err.value)
    if name != 'enabled' and not isinstance(value, float) or name == 'latency_s':
        assert 'sensors.' + name in tp.check_node_value('sensors.' + name, value)


def test_model_config_carries_the_sensors() -> None:
    p = SensorParams(True, speed_noise_rad_s=0.2, seed=4)
    doc = decode_config(encode_config(SynchroParams(), InitialState(), None, 0, 'force', 0.0,
                                      sensors=p))
    assert doc['sensor_params'] == p
    off = decode_config(encode_config(SynchroParams(), InitialState(), None, 0, 'force', 0.0))
    assert off['sensor_params'] is None


def test_plant_twin_publishes_sensed_values_and_re_simulates(tmp_path: pathlib.Path) -> None:
    from plant_helpers import record_plant
    path = record_plant(tmp_path, '/sens1', [70.0, 90.0], idle_s=0.2)
    result = resimulate(path)
    assert result.segments >= 2 and len(result.signals) == 15
    assert result.failures(rtol=0.0, atol=0.0) == []
    # What was published is not the truth: noise of the configured spread.
    joints = [cdr.decode_joint_state(m.data) for m in session_reader.iter_messages(path)
              if m.topic == '/sens1/joint_states']
    meta = session_reader.read_summary(path).metadata['synchro_ros']
    assert '"sensors.enabled": true' in meta['sensors']
    # Measured 4 ms (the latency) before it was published.
    truths = states_at_stamps(path, [j[0] - 4_000_000 for j in joints[10:]])
    diffs = [j[4][2] - truth.forces['sleeve_force_n'] for j, truth in zip(joints[10:], truths)
             if truth is not None]
    assert len(diffs) > 100 and 2.0 < np.std(diffs) < 8.0


@pytest.mark.parametrize('name, value', [('sensors.latency_s', 5.0),
                                         ('sensors.encoder_pulses_per_rev', -3),
                                         ('sensors.speed_noise_rad_s', -0.1)])
def test_the_twin_refuses_bad_sensor_parameters_and_takes_good_ones_at_reset(
        ctx, name, value) -> None:
    from test_twin_inprocess import make_twin
    with pytest.raises(ConfigError, match=f'{name} = {value}'):
        make_twin(ctx, start=False, **{name: value})
    node = make_twin(ctx, start=False)
    try:
        assert node.state.sensors is None
        from rclpy.parameter import Parameter
        node.set_parameters([Parameter('sensors.enabled', value=True),
                             Parameter('sensors.seed', value=5)])
        assert node.state.sensors is None          # applies at the next reset
        node.reset()
        assert node.state.sensors is not None and node.state.sensor_params.seed == 5
    finally:
        node.destroy_node()
