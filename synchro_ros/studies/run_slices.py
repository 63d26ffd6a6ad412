"""
Slices of a Monte Carlo batch: each run's own generator, and the loop that draws a slice.

Run ``i`` of a batch draws from ``run_generator(seed, i)`` only, so a slice drawn where it
runs (any worker, any engine) gives the same runs as the whole batch drawn in one place.
"""

from dataclasses import dataclass, field
from typing import Any, Dict, List

import numpy as np


@dataclass(frozen=True)
class Drawn:
    """Runs drawn for a batch: their specs and, per run index, the refused draws per key."""

    specs: List[Any]   # RunSpec or GearboxRunSpec
    redrawn: Dict[int, Dict[str, int]] = field(default_factory=dict)
    clipped: Dict[int, Dict[str, int]] = field(default_factory=dict)


def run_generator(seed: int, i: int) -> np.random.Generator:
    """Return the generator of Monte Carlo run ``i``: child ``i`` of ``SeedSequence(seed)``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))


class RunSlice:
    """Draws runs ``start`` to ``stop - 1`` with ``_run(i, out)`` (a Monte Carlo slice)."""

    start: int
    stop: int

    def draw(self) -> Drawn:
        """Return the runs of this slice, in order."""
        out = Drawn([])
        for i in range(self.start, self.stop):
            out.specs.append(self._run(i, out))
        return out

    def _run(self, i: int, out: Drawn) -> Any:
        raise NotImplementedError
