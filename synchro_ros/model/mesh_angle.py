"""
The mesh angle of a run: the one rule for "given" and the one draw from the seed.

The mesh angle is where a sleeve tooth stands against the gear's tooth gaps when the
sleeve reaches the dog teeth, in [0, 2*pi/N).  None or NaN means "not given": the
model draws it uniformly from a generator seeded with the run's seed.  Batches that
need the angle of a run before simulating it use the same draw.
"""

import math
import random
from typing import Optional

from synchro_ros.model.params import SynchroParams


def dog_pitch_rad(params: SynchroParams) -> float:
    """Return the dog-tooth pitch 2*pi/N [rad] (the range of the mesh angle)."""
    return 2.0 * math.pi / params.gear.dog_teeth


def given(angle_rad: Optional[float]) -> Optional[float]:
    """Return the angle (unchanged), or None when it is absent: None or not finite."""
    if angle_rad is None or not math.isfinite(angle_rad):
        return None
    return angle_rad


def draw(rng: random.Random, pitch_rad: float) -> float:
    """Return the next mesh angle of the generator ``rng`` (uniform in [0, pitch))."""
    return rng.uniform(0.0, pitch_rad)


def first_draw(seed: int, pitch_rad: float) -> float:
    """Return the mesh angle a model reset with ``seed`` draws for its first shift."""
    return draw(random.Random(seed), pitch_rad)
