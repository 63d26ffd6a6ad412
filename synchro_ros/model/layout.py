"""
The arrays the compiled kernel reads and writes, and the names of their slots.

The kernel (``dynamics``, ``guards``, ``stepper``) works on plain float64 arrays so
numba compiles it once for every parameter set.  Each array has its own slot class, an
``IntEnum`` written out below (numba folds ``Par.J1`` to the constant 0), so a slot
is never addressed by a bare number and every name has a definition to go to.

==========  =========  ==============================================================
array       slots      holds
==========  =========  ==============================================================
``P``       ``Par``    parameters and derived constants, packed by ``pack_params``
``MU``      --         the cone friction table (``mu_table``)
``M``       ``Mode``   the discrete state of the hybrid automaton
``C``       ``Cmd``    the command of the current step
``F``       ``Force``  the forces of physics.md section 3 (``state.FORCE_NAMES``)
``A``       ``Aux``    what the guards read, and torques the phase functions share
``PK``      ``Peak``   the running peaks of the shift report
==========  =========  ==============================================================

``F`` and ``A`` are outputs of one right-hand side evaluation: they hold the values of
the last state evaluated.
"""

from enum import auto, IntEnum
import math
from typing import Any, Callable, Dict

import numpy as np

from synchro_ros.model.state import Force


class Slots(IntEnum):
    """Base of the slot classes: members numbered 0, 1, 2, ... in order."""

    @staticmethod
    def _generate_next_value_(name: str, start: int, count: int, last_values: list) -> int:
        return count


class Par(Slots):
    """Slots of the parameter array ``P`` (what each holds: ``_PACK``)."""

    J1 = auto()
    C1 = auto()
    T1 = auto()
    JO = auto()
    C5 = auto()
    T5 = auto()
    JHUB = auto()
    KD = auto()
    CD = auto()
    JD = auto()
    SERVO_K = auto()
    SERVO_C = auto()
    SERVO_MAX = auto()
    LK_K = auto()
    LK_C = auto()
    LK_M = auto()
    GAIN = auto()
    H_TRANSFER = auto()
    T_OIL = auto()
    C_RING = auto()
    C_SLEEVE = auto()
    M_SLEEVE = auto()
    M_CARRIED = auto()
    FILM = auto()
    MU0 = auto()
    MU_SLOPE = auto()
    MU_SLOPE_MAX = auto()
    MU_STATIC = auto()
    CAP = auto()
    BOOST_TAN = auto()
    SIN_ALPHA = auto()
    R_SUM = auto()
    R_RING = auto()
    R_GEAR = auto()
    MU_RING = auto()
    MU_GEAR = auto()
    COT_RING = auto()
    TAN_RING = auto()
    RING_AXIAL_PER_NORMAL = auto()
    NK = auto()
    Y0 = auto()
    Y_MAX = auto()
    MU_DETENT = auto()
    TAN_GAMMA = auto()
    ATAN_GAMMA = auto()
    ATAN_MU_DETENT = auto()
    RESIDUAL = auto()
    RAMP_TRAVEL = auto()
    HOLD = auto()
    JR = auto()
    K_RING = auto()
    GAP = auto()
    INDEX_PLAY = auto()
    X_RING_CHAMFER = auto()
    X_GEAR_CHAMFER = auto()
    TRAVEL = auto()
    DOG_PASS = auto()
    K_CONTACT = auto()
    C_CONTACT = auto()
    PITCH = auto()
    HALF_PITCH_ARC = auto()
    LAND_HALF = auto()
    BACKLASH_ARC = auto()
    SIN_DOG = auto()
    COS_DOG = auto()
    TAN_DOG = auto()
    TOL = auto()
    # The actuation (set by ``pack_params``, not by ``_PACK``):
    VELOCITY_MODE = auto()     # 1.0: the sleeve is velocity-driven (servo), else force
    ELASTIC_LINKAGE = auto()   # 1.0: the knob force reaches it through an elastic linkage
    SWING_STEP = auto()        # substep resolving the linkage's or servo's swing [s]


class Mode(Slots):
    """Slots of the mode array ``M``: the discrete state of the hybrid automaton."""

    PHASE = auto()            # ``phases.Phase``
    RETURNING = auto()        # 1.0 while the sleeve returns to neutral
    STUCK = auto()            # 1.0 while the cone sticks (no slip)
    RELEASED = auto()         # 1.0 once the detent has released
    RING_MODE = auto()        # ``RingMode``
    RING_SLIP_SIGN = auto()   # sign of gear-to-ring slip while the ring is free
    SLIP_SIGN = auto()        # sign of the cone slip
    INDEX_SIGN = auto()       # side of the ring's index position
    MESH_OFFSET = auto()      # mesh angle offset fixed at the dog plane [rad]
    BLOCK_POS = auto()        # sleeve position when it blocked on the ring [m]
    RING_DEFL = auto()        # quasi-static axial ring deflection [m]
    ON_FLANK = auto()         # 1.0 once the dog contact has passed to the flank


class RingMode(IntEnum):
    """How the synchronizer ring moves (``M[Mode.RING_MODE]``)."""

    HUB = 0    # locked to the hub (at an index position or aligned)
    FREE = 1   # turned by the cone towards its index position
    GEAR = 2   # stuck to the gear cone


RING_MODES = tuple(mode.name.lower() for mode in RingMode)   # public names


class Cmd(Slots):
    """Slots of the command array ``C``."""

    KNOB_N = auto()         # knob force (force actuation) [N]
    VELOCITY_M_S = auto()   # commanded sleeve velocity (velocity actuation) [m/s]
    INPUT_TORQUE_NM = auto()    # external torque on body 1, e.g. a gearbox's clutch [N*m]
    OUTPUT_TORQUE_NM = auto()   # external torque on body 5 (hub + output shaft) [N*m]


class Aux(Slots):
    """Slots of ``A``: values of the last evaluation that are not reported forces."""

    FS = auto()              # force on the sleeve [N]
    DRIVE = auto()           # the drive's push, for the pull-back guard [N]
    DRAG_G = auto()          # drag torque on the gear [N*m]
    DRAG_O = auto()          # drag torque on the output [N*m]
    DRIVE_T = auto()         # driveline torque [N*m]
    CONE_REQUIRED = auto()   # cone torque needed to keep a stuck cone stuck [N*m]
    CONE_STATIC = auto()     # static friction capacity of the cone [N*m]
    CHAMFER = auto()         # ring chamfer force while unblocking [N]
    INDEX_T = auto()         # index torque of the ring chamfers [N*m]
    FS_BLOCKED = auto()      # force on the sleeve if it were blocked on the ring now [N]


class Peak(Slots):
    """Slots of ``PK``: peaks the stepper updates after each substep of a shift."""

    TRACKING = auto()     # 1.0 while a shift is tracked (the peaks are updated)
    SLEEVE_N = auto()     # peak sleeve force in synchronization [N]
    KNOB_N = auto()       # peak knob force in synchronization [N]
    BUMP_N = auto()       # peak dog tooth axial force (second bump) [N]
    BUMP_LAST_N = auto()  # that force at the end of the last two contact substeps [N]
    BUMP_PREV_N = auto()
    BUMP_LAST_H = auto()  # and the length of the last of them [s]
    BUMP_ROW = auto()     # 0 or 1: the scratch row (after _YS0) of the next substep's start
    POWER_W = auto()      # peak cone friction power [W]
    TEMP_MAX_K = auto()   # highest ring temperature [K]


N_PARAMS, N_MODES, N_CMD = len(Par), len(Mode), len(Cmd)
N_FORCES, N_AUX, N_PEAKS = len(Force), len(Aux), len(Peak)

_PACK: Dict[Par, Callable[[Any, Any], float]] = {
    Par.J1: lambda p, d: p.input.inertia_kgm2,
    Par.C1: lambda p, d: p.input.drag_viscous_nms,
    Par.T1: lambda p, d: p.input.drag_coulomb_nm,
    Par.JO: lambda p, d: p.output.inertia_kgm2,
    Par.C5: lambda p, d: p.output.drag_viscous_nms,
    Par.T5: lambda p, d: p.output.drag_coulomb_nm,
    Par.JHUB: lambda p, d: p.output.inertia_kgm2 + p.ring.inertia_kgm2,
    Par.KD: lambda p, d: p.driveline.stiffness_nm_per_rad,
    Par.CD: lambda p, d: p.driveline.damping_nms_per_rad,
    Par.JD: lambda p, d: p.driveline.inertia_kgm2,
    Par.SERVO_K: lambda p, d: p.actuation.servo_stiffness_n_per_m,
    Par.SERVO_C: lambda p, d: p.actuation.servo_damping_ns_per_m,
    Par.SERVO_MAX: lambda p, d: p.actuation.max_force_n,
    Par.LK_K: lambda p, d: p.linkage.stiffness_n_per_m,
    Par.LK_C: lambda p, d: p.linkage.damping_ns_per_m,
    Par.LK_M: lambda p, d: p.linkage.mass_kg,
    Par.GAIN: lambda p, d: d.force_gain,
    Par.H_TRANSFER: lambda p, d: p.thermal.heat_transfer_w_per_k,
    Par.T_OIL: lambda p, d: p.thermal.oil_temperature_k,
    Par.C_RING: lambda p, d: d.ring_heat_capacity_j_per_k,
    Par.C_SLEEVE: lambda p, d: p.sleeve.drag_viscous_ns_per_m,
    Par.M_SLEEVE: lambda p, d: d.sleeve_mass_kg,
    Par.M_CARRIED: lambda p, d: d.carried_mass_kg,
    Par.FILM: lambda p, d: p.cone.oil_film_drag_nms,
    Par.MU0: lambda p, d: d.mu0,
    Par.MU_SLOPE: lambda p, d: p.cone.friction_slope_s_per_rad,
    Par.MU_SLOPE_MAX: lambda p, d: d.mu_slope_max_s_per_rad,
    Par.MU_STATIC: lambda p, d: p.cone.static_friction_coefficient,
    Par.CAP: lambda p, d: d.cone_capacity_m,
    Par.BOOST_TAN: lambda p, d: d.boost_tan,
    Par.SIN_ALPHA: lambda p, d: d.sin_alpha,
    Par.R_SUM: lambda p, d: d.cone_radius_sum_m,
    Par.R_RING: lambda p, d: p.chamfer.ring_radius_m,
    Par.R_GEAR: lambda p, d: p.chamfer.gear_radius_m,
    Par.MU_RING: lambda p, d: p.chamfer.ring_friction_coefficient,
    Par.MU_GEAR: lambda p, d: p.chamfer.gear_friction_coefficient,
    Par.COT_RING: lambda p, d: d.cot_ring,
    Par.TAN_RING: lambda p, d: d.tan_ring,
    Par.RING_AXIAL_PER_NORMAL: lambda p, d: d.ring_axial_per_normal,
    Par.NK: lambda p, d: d.detent_nk,
    Par.Y0: lambda p, d: p.detent.preload_compression_m,
    Par.Y_MAX: lambda p, d: p.detent.max_compression_m,
    Par.MU_DETENT: lambda p, d: p.detent.friction_coefficient,
    Par.TAN_GAMMA: lambda p, d: d.tan_gamma,
    Par.ATAN_GAMMA: lambda p, d: math.atan(d.tan_gamma),
    Par.ATAN_MU_DETENT: lambda p, d: math.atan(p.detent.friction_coefficient),
    Par.RESIDUAL: lambda p, d: d.detent_residual_n,
    Par.RAMP_TRAVEL: lambda p, d: d.ramp_travel_m,
    Par.HOLD: lambda p, d: d.neutral_hold_n,
    Par.JR: lambda p, d: p.ring.inertia_kgm2,
    Par.K_RING: lambda p, d: p.ring.axial_stiffness_n_per_m,
    Par.GAP: lambda p, d: p.ring.axial_gap_m,
    Par.INDEX_PLAY: lambda p, d: d.index_play_rad,
    Par.X_RING_CHAMFER: lambda p, d: p.sleeve.ring_chamfer_position_m,
    Par.X_GEAR_CHAMFER: lambda p, d: p.sleeve.gear_chamfer_position_m,
    Par.TRAVEL: lambda p, d: p.sleeve.travel_m,
    Par.DOG_PASS: lambda p, d: d.dog_pass_m,
    Par.K_CONTACT: lambda p, d: p.gear.contact_stiffness_n_per_m,
    Par.C_CONTACT: lambda p, d: p.gear.contact_damping_ns_per_m,
    Par.PITCH: lambda p, d: d.dog_pitch_rad,
    Par.HALF_PITCH_ARC: lambda p, d: d.half_pitch_arc_m,
    Par.LAND_HALF: lambda p, d: d.land_half_width_m,
    Par.BACKLASH_ARC: lambda p, d: d.backlash_arc_m,
    Par.SIN_DOG: lambda p, d: d.sin_dog,
    Par.COS_DOG: lambda p, d: d.cos_dog,
    Par.TAN_DOG: lambda p, d: d.tan_dog,
    Par.TOL: lambda p, d: p.numerics.event_tolerance_s,
}


def pack_params(p: Any, d: Any, velocity_mode: bool = False) -> np.ndarray:
    """
    Return ``P`` of ``SynchroParams`` ``p``, its ``Derived`` ``d`` and the actuation.

    ``_PACK`` lists the slots of ``Par`` in order, all but the last three (the
    actuation: its mode, and the substep resolving its swing, ``Derived.swing_step_s``).
    """
    elastic = d.elastic_linkage and not velocity_mode
    actuation = [float(velocity_mode), float(elastic), d.swing_step_s(velocity_mode)]
    return np.array([fn(p, d) for fn in _PACK.values()] + actuation, dtype=np.float64)


def mu_table(d: Any) -> np.ndarray:
    """Return the cone friction table as a (2, n) array (slip, mu); n = 0 for none."""
    return np.array([[s for s, _ in d.mu_table], [m for _, m in d.mu_table]],
                    dtype=np.float64).reshape(2, -1)
