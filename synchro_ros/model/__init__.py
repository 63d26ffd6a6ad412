"""
Pure synchronizer model: parameters, phases, stepping and offline simulation.

Imports only the standard library, numpy and numba (the kernel, see ``jit``); no rclpy,
mcap or yaml.
"""

from synchro_ros.model.params import param_specs, ParamSpec, SynchroParams
from synchro_ros.model.phases import Phase, PHASE_NAMES, PHASE_TABLE
from synchro_ros.model.report import REPORT_KEYS
from synchro_ros.model.scenario import Scenario
from synchro_ros.model.simulate import (DriverProfile, make_profile, RampProfile,
                                        simulate, SimulationResult, StepProfile,
                                        VelocityProfile)
from synchro_ros.model.state import (Command, FORCE_NAMES, InitialState, PhaseEvent,
                                     STATE_NAMES, StepResult)
from synchro_ros.model.synchronizer import Synchronizer
from synchro_ros.model.transitions import MESH_SITUATIONS

__all__ = [
    'Command', 'DriverProfile', 'FORCE_NAMES', 'InitialState', 'make_profile',
    'MESH_SITUATIONS', 'param_specs', 'ParamSpec', 'Phase', 'PHASE_NAMES', 'PHASE_TABLE',
    'PhaseEvent', 'RampProfile', 'REPORT_KEYS', 'Scenario', 'simulate', 'SimulationResult',
    'STATE_NAMES', 'StepProfile', 'StepResult', 'SynchroParams', 'Synchronizer',
    'VelocityProfile',
]
