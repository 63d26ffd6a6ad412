"""A "plant" twin for tests: a real synchro_twin process with hidden parameters and sensors."""

import pathlib
import time
from typing import Dict, Sequence

from std_srvs.srv import Trigger
from test_twin_graph import Probe, start_twin, stop_twin

# The plant's hidden parameters (the passenger_car preset is what a fit starts from).
HIDDEN = {'model.cone.friction_coefficient': 0.112, 'model.input.inertia_kgm2': 0.0171,
          'model.input.drag_coulomb_nm': 0.29}
SENSORS = {'sensors.enabled': 'true', 'sensors.speed_noise_rad_s': '0.3',
           'sensors.position_noise_m': '2e-5', 'sensors.force_noise_n': '4.0',
           'sensors.torque_noise_nm': '0.2', 'sensors.encoder_pulses_per_rev': '4096',
           'sensors.latency_s': '0.004', 'sensors.seed': '7'}


def record_plant(directory: pathlib.Path, namespace: str, forces: Sequence[float],
                 hidden: Dict[str, float] = HIDDEN, sensors: Dict[str, str] = SENSORS,
                 idle_s: float = 0.35) -> pathlib.Path:
    """Record one session of ``len(forces)`` shifts off a plant twin; return the file."""
    params = [f'{k}:={v}' for k, v in {**hidden, **sensors}.items()]
    proc = start_twin(namespace, 'recording.enabled:=true', f'recording.directory:={directory}',
                      'command_timeout_s:=0.2', *params)
    probe = Probe(namespace)
    try:
        probe.wait_ready()
        for force in forces:
            assert probe.call(Trigger, 'reset', Trigger.Request()).success
            probe.reports.clear()
            probe.spin_for(idle_s)
            probe.push(float(force), 10.0, until=lambda: probe.reports)
            assert probe.reports, 'no shift report'
            probe.push(0.0, 0.1)
        time.sleep(0.1)
    finally:
        probe.close()
        out = stop_twin(proc)
    files = sorted(directory.glob('*.mcap'))
    assert len(files) == 1, out
    return files[0]


# A foreign rig: its own topic and joint names, a 1 kHz stream, a knob-force topic.
RIG_MAP = """\
joint_states_topic: /rig/joint_states
joints: {clutch_gear: input_gear, output_shaft: main_shaft, sleeve: shift_sleeve}
force_topic: /rig/knob_force
time: log
"""


def write_rig_bag(directory: pathlib.Path, forces: Sequence[float],
                  hidden: Dict[str, float] = HIDDEN) -> pathlib.Path:
    """
    Write a rosbag2 MCAP with rosbags: shifts of a model with ``hidden`` parameters.

    Sensors as on a rig: speed noise 0.3 rad/s, sleeve position noise 20 um, a cone
    torque transducer (0.2 N m noise on the input gear's effort), a knob-force load cell
    (1 N noise). Returns the bag directory's MCAP file.
    """
    import numpy as np
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    from synchro_ros.io.sensors import gaussian, JointSensors, SensorParams
    from synchro_ros.io.twin_session import joint_arrays
    from synchro_ros.model import InitialState, Phase, Scenario
    from synchro_ros.io.config import load_preset
    store = get_typestore(Stores.ROS2_JAZZY)
    joint_type, float_type = store.types['sensor_msgs/msg/JointState'], \
        store.types['std_msgs/msg/Float64']
    header, stamp = store.types['std_msgs/msg/Header'], store.types['builtin_interfaces/msg/Time']
    params = load_preset('passenger_car', hidden).params
    sensors = SensorParams(True, speed_noise_rad_s=0.3, position_noise_m=2e-5,
                           torque_noise_nm=0.2, seed=3)
    bag = directory / 'rig_bag'
    dt_ns, t_ns = 1_000_000, 1_000_000_000
    names = ['input_gear', 'ring', 'shift_sleeve', 'main_shaft', 'vehicle']
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        joints = writer.add_connection('/rig/joint_states', joint_type.__msgtype__,
                                       typestore=store)
        knob = writer.add_connection('/rig/knob_force', float_type.__msgtype__, typestore=store)
        for n, peak in enumerate(forces):
            sync = Scenario(InitialState(300.0 - 8 * n, 210.0)).model(params)
            sense, k, release = JointSensors(sensors), 0, None
            while (release is None and k < 3000) or (release is not None and k < release + 60):
                t_s = k * 1e-3
                force = 0.0 if t_s < 0.35 else min(peak, peak * (t_s - 0.35) / 0.05)
                if release is None and sync.phase == Phase.ENGAGED:
                    release = k
                if release is not None:
                    force = 0.0
                measured = force + (1.0 * gaussian(6, t_ns, 0) if force else 0.0)
                writer.write(knob, t_ns, store.serialize_cdr(float_type(data=measured),
                                                             float_type.__msgtype__))
                sync.advance(1e-3, force)     # the force sampled at t_ns, held for a step
                k += 1
                t_ns += dt_ns
                pos, vel, eff = sense.sense(t_ns, *joint_arrays(sync.y, sync.f))
                msg = joint_type(header=header(stamp=stamp(sec=t_ns // 10 ** 9,
                                                           nanosec=t_ns % 10 ** 9),
                                               frame_id='rig'),
                                 name=names, position=np.array(pos), velocity=np.array(vel),
                                 effort=np.array(eff))
                writer.write(joints, t_ns, store.serialize_cdr(msg, joint_type.__msgtype__))
            t_ns += 500_000_000
    (directory / 'rig_map.yaml').write_text(RIG_MAP)
    return next(bag.glob('*.mcap'))
