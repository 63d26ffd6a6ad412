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
           'sensors.encoder_pulses_per_rev': '4096', 'sensors.latency_s': '0.004',
           'sensors.seed': '7'}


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
            probe.push(force, 10.0, until=lambda: probe.reports)
            assert probe.reports, 'no shift report'
            probe.push(0.0, 0.1)
        time.sleep(0.1)
    finally:
        probe.close()
        out = stop_twin(proc)
    files = sorted(directory.glob('*.mcap'))
    assert len(files) == 1, out
    return files[0]
