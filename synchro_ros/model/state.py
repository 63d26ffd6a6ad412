"""State vector layout, commands and step results of the synchronizer model."""

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Dict, List, Optional, Tuple

from synchro_ros.model.phases import Phase

# Physical state (physics.md section 1), then the energy ledger and report integrals.
TH_G, W_G = 0, 1                      # clutch gear angle [rad], speed [rad/s]
X_SR, PHI_SR, W_SR = 2, 3, 4          # ring axial [m], angle to hub [rad], speed [rad/s]
X_SL, V_SL = 5, 6                     # sleeve axial position [m], velocity [m/s]
X_SD, Y_SD = 7, 8                     # detent axial [m], radial compression [m]
TH_O, W_O = 9, 10                     # output shaft angle [rad], speed [rad/s]
TH_D, W_D = 11, 12                    # driveline (vehicle side) angle [rad], speed [rad/s]
T_RING = 13                           # ring temperature [K]
X_FK, V_FK = 14, 15                   # fork position/velocity (elastic linkage) [m], [m/s]
X_REF = 16                            # servo reference position (velocity mode) [m]
E_IN, E_CONE, E_DRAG, E_FRIC, E_DAMP, E_IMPACT = 17, 18, 19, 20, 21, 22  # ledger [J]
IMP_SL, IMP_KNOB = 23, 24             # integral of sleeve and knob force [N*s]
N_STATE = 25

STATE_NAMES = ('clutch_gear_angle_rad', 'clutch_gear_speed_rad_s', 'ring_axial_m',
               'ring_angle_rad', 'ring_speed_rad_s', 'sleeve_position_m',
               'sleeve_velocity_m_s', 'detent_axial_m', 'detent_radial_m',
               'output_angle_rad', 'output_speed_rad_s', 'driveline_angle_rad',
               'driveline_speed_rad_s', 'ring_temperature_k', 'fork_position_m',
               'fork_velocity_m_s', 'servo_reference_m', 'input_work_j',
               'cone_friction_work_j', 'drag_loss_j', 'contact_friction_loss_j',
               'damping_loss_j', 'impact_loss_j', 'sleeve_impulse_ns', 'knob_impulse_ns')


class Force(IntEnum):
    """The forces of physics.md section 3: slots of the kernel's force array ``F``."""

    KNOB_FORCE_N = 0
    SLEEVE_FORCE_N = 1
    CONE_AXIAL_N = 2
    CONE_NORMAL_N = 3
    CONE_TORQUE_NM = 4
    CONE_FRICTION_TANGENTIAL_N = 5
    CONE_FRICTION_AXIAL_N = 6
    GEAR_TOOTH_NORMAL_N = 7
    GEAR_TOOTH_FRICTION_N = 8
    GEAR_TOOTH_AXIAL_N = 9
    RING_CHAMFER_NORMAL_N = 10
    RING_CHAMFER_FRICTION_N = 11
    STRUT_RING_NORMAL_N = 12
    STRUT_LUG_FRICTION_N = 13
    HUB_LUG_NORMAL_N = 14
    HUB_BOOST_FORCE_N = 15
    DETENT_AXIAL_N = 16
    DETENT_FRICTION_N = 17
    DETENT_SPRING_N = 18
    DRIVELINE_TORQUE_NM = 19
    FRICTION_POWER_W = 20


FORCE_NAMES = tuple(force.name.lower() for force in Force)   # the published names


@dataclass(frozen=True)
class Command:
    """Input for one step: knob force (force mode) or sleeve velocity (velocity mode)."""

    knob_force_n: float = 0.0
    sleeve_velocity_m_s: float = 0.0


# The largest shaft speed any path accepts at reset (offline, batches, the twin, sessions).
MAX_SPEED_RAD_S = 5000.0


@dataclass(frozen=True)
class InitialState:
    """Speeds at reset (the sleeve starts in neutral, at rest)."""

    input_speed_rad_s: float = 300.0
    output_speed_rad_s: float = 210.0
    ring_temperature_k: Optional[float] = None  # None: oil temperature


@dataclass(frozen=True)
class PhaseEvent:
    """A phase transition located in time."""

    time_s: float
    from_phase: Phase
    to_phase: Phase
    reason: str


@dataclass
class StepResult:
    """
    What one call of ``Synchronizer.step`` produced.

    ``status`` is ``running`` or ``failed`` (then ``message`` says why); ``report`` is
    the shift report when a shift ended inside this step.
    """

    time_s: float
    phase: Phase
    state: Tuple[float, ...]
    forces: Dict[str, float]
    events: List[PhaseEvent] = field(default_factory=list)
    report: Optional[dict] = None
    status: str = 'running'
    message: str = ''
    substeps: int = 0
    reports: List[dict] = field(default_factory=list)   # every report of the step

    def value(self, name: str) -> float:
        """Return one state variable by its name in ``STATE_NAMES``."""
        return self.state[STATE_NAMES.index(name)]
