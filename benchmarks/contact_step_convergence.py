"""
Convergence of the second-bump peak with ``model.numerics.contact_step_s``.

Simulates the reference shifts of ``fingerprint_model.py`` (both presets, up- and
downshift, the step profile at the preset's knob force, the four reference mesh angles)
at each contact step and prints ``second_bump_peak_n`` and its deviation from the run at
the finest step (taken as converged); then the worst deviation over 40 mesh angles
across the pitch.  Run: ``.venv/bin/python benchmarks/contact_step_convergence.py
[step_s ...]``.
"""

import math
import sys

from synchro_ros.io.config import load_preset
from synchro_ros.model import InitialState, simulate, StepProfile

FRACTIONS = (0.0, 0.2, 0.45, 0.8)   # mesh angle as a fraction of the dog pitch
STEPS_S = tuple(float(s) for s in sys.argv[1:]) or (1e-3, 3e-4, 1e-4, 5e-5, 3e-5, 2e-5,
                                                    1e-5, 3e-6)


def peak(preset: str, direction: str, frac: float, step_s: float) -> float:
    """Return the second-bump peak [N] of one reference shift at ``step_s``."""
    pr = load_preset(preset, {'numerics.contact_step_s': step_s})
    ini = pr.initial
    if direction == 'down':
        ini = InitialState(0.7 * ini.output_speed_rad_s, ini.output_speed_rad_s)
    angle = frac * 2 * math.pi / pr.params.gear.dog_teeth
    res = simulate(pr.params, StepProfile(pr.knob_force_n), ini, angle)
    return float(res.report['second_bump_peak_n'])


def deviations(preset: str, direction: str, frac: float) -> tuple:
    """Return the peaks at every step and their deviations [%] from the finest."""
    peaks = [peak(preset, direction, frac, s) for s in STEPS_S]
    ref = peaks[-1]
    return peaks, [100.0 * (p - ref) / ref if ref else 0.0 for p in peaks]


def main() -> None:
    """Print the table: one row per shift and mesh angle, one column per step."""
    print('shift              angle/pitch' + ''.join(f'{s:>17.0e}' for s in STEPS_S))
    shifts = [(p, d) for p in ('passenger_car', 'heavy_truck') for d in ('up', 'down')]
    worst = [0.0] * len(STEPS_S)
    for preset, direction in shifts:
        for frac in FRACTIONS:
            peaks, devs = deviations(preset, direction, frac)
            worst = [max(w, abs(d)) for w, d in zip(worst, devs)]
            cells = ''.join(f'{p:10.2f} {d:+5.2f}%' for p, d in zip(peaks, devs))
            print(f'{preset + "/" + direction:18s} {frac:11.2f}' + cells)
    print(f'{"worst |dev|, 4 angles":30s}' + ''.join(f'{w:16.2f}%' for w in worst))
    dense = [0.0] * len(STEPS_S)
    for preset, direction in shifts:
        for i in range(40):
            devs = deviations(preset, direction, (i + 0.5) / 40)[1]
            dense = [max(w, abs(d)) for w, d in zip(dense, devs)]
    print(f'{"worst |dev|, 40 angles":30s}' + ''.join(f'{w:16.2f}%' for w in dense))


if __name__ == '__main__':
    main()
