"""
The shift feel (Kim et al., 2002): knob force against knob travel through a shift.

The knob is moved through a whole shift at a steady speed by a stiff hand.

The hand is a PD controller at the knob following a reference that runs at
``KNOB_SPEED_M_S`` from the engaged gear's knob position to the target's, pushing
only (a hand does not pull back in the middle of a shift); the knob
position is the rail's times the linkage ratio (the linkage's compliance is left
out of the travel).  Pulling out of the old gear costs the detent and the loaded dogs;
across neutral the force is small; then the force rises while the ring blocks the
sleeve (the first bump, synchronization) and again at the dog chamfers (the second
bump), and falls at the end stop.
"""

from typing import Any, Dict, List

from synchro_ros.model.gearbox import Gearbox, GearboxInputs
from synchro_ros.studies import common, gearbox_common

NAME = 'shift_feel'
SHIFT = (1, 2)   # straight through neutral on the 1/2 rail
COLUMNS = ['time_s', 'knob_travel_mm', 'knob_force_n', 'gearbox_phase', 'kernel_phase']
KNOB_SPEED_M_S = 0.3
HAND_STIFFNESS_N_PER_M, HAND_DAMPING_NS_PER_M, HAND_MAX_N = 6000.0, 80.0, 250.0


def run(preset: str = 'passenger_car', quick: bool = False) -> common.StudyResult:
    """
    Simulate one 1 -> 2 shift under the steady hand; one row per millisecond.

    :raises ConfigError: for an unknown preset
    """
    pr = gearbox_common.load(preset)
    p = pr.params
    box = Gearbox(p, pr.output_speed_rad_s, gear=SHIFT[0], seed=1, mesh_angle_rad=0.0)
    ratio = p.synchro.linkage.ratio
    start = box.rail_positions_m()[0] * ratio
    end = -p.synchro.sleeve.travel_m * ratio
    hold = p.selector.centring_stiffness_n_per_m * box.selector.plane_m(0)
    rows: List[Dict[str, Any]] = []
    t_open, t_end, x_prev = 0.05, None, start
    while box.t < 1.5:
        x = box.rail_positions_m()[0] * ratio
        v = (x - x_prev) / 1e-3
        x_prev = x
        age = max(box.t - t_open, 0.0)
        ref = max(start - KNOB_SPEED_M_S * age, end) if box.t >= t_open else start
        force = HAND_STIFFNESS_N_PER_M * (ref - x) - HAND_DAMPING_NS_PER_M * v
        # The hand pushes towards the new gear only (it never pulls back), up to a limit.
        force = max(-HAND_MAX_N, min(0.0, force)) if box.t >= t_open else 0.0
        clutch = max(1.0 - box.t / t_open, 0.0)
        box.step(1e-3, GearboxInputs(force, hold, clutch))
        rows.append({'time_s': box.t, 'knob_travel_mm': (start - x) * 1e3,
                     'knob_force_n': -force, 'gearbox_phase': box.phase,
                     'kernel_phase': box.sync.phase.public_name})
        if box.phase == 'engaged' and box.gear == SHIFT[1] and t_end is None:
            t_end = box.t
        if t_end is not None and box.t > t_end + 0.05:
            break
    marks = _marks(rows)
    return common.StudyResult(NAME, f'shift feel {SHIFT[0]} -> {SHIFT[1]}: {pr.name}',
                              rows, COLUMNS, {'marks': marks, 'preset': pr.name})


def _marks(rows: List[Dict[str, Any]]) -> list:
    """Return (travel, force, label) at the peaks of pull-out, synchronization, dogs."""
    groups = (('pull-out', ('pull_out',), None),
              ('1st bump: synchronization', None, ('synchronization', 'ring_unblocking')),
              ('2nd bump: dogs', None, ('second_free_fly', 'second_bump_start',
                                        'gear_turning', 'last_free_fly')))
    marks = []
    for label, box_phases, kernel_phases in groups:
        pts = [r for r in rows if (box_phases and r['gearbox_phase'] in box_phases) or
               (kernel_phases and r['gearbox_phase'] == 'engaging' and
                r['kernel_phase'] in kernel_phases)]
        if pts:
            peak = max(pts, key=lambda r: r['knob_force_n'])
            marks.append((peak['knob_travel_mm'], peak['knob_force_n'], label))
    return marks


def draw(result: common.StudyResult) -> Any:
    """Return the figure: knob force against knob travel, its bumps marked."""
    from synchro_ros.plotting.gearbox_plot import draw_shift_feel
    return draw_shift_feel([r['knob_travel_mm'] for r in result.rows],
                           [r['knob_force_n'] for r in result.rows], result.title,
                           result.meta['marks'])
