"""
The H-pattern shift gate: rails, select planes, the interlock and the selector's motion.

Gear m sits on sleeve (m - 1) // 2: side ``a`` (odd gears, knob forward, +) or ``b``
(even gears, knob back, -).  The select finger moves across the planes only while
every rail is in neutral; it moves a rail only when it sits within ``band_m`` of that
rail's plane, and the interlock holds every other rail in neutral.
"""

from dataclasses import dataclass
from typing import Optional, Tuple

from synchro_ros.model.gearbox_params import GearboxParams
from synchro_ros.model.signs import direction

SIDES = {1.0: 'a', -1.0: 'b'}


@dataclass(frozen=True)
class Rail:
    """Where a gear sits: sleeve index, side sign (+1 a, -1 b) and synchronizer name."""

    sleeve: int
    sign: float
    name: str

    @property
    def side(self) -> str:
        """Return ``a`` (odd gear, forward) or ``b`` (even gear, back)."""
        return SIDES[self.sign]


def rail_of(gear: int, n_gears: int) -> Rail:
    """Return the rail of ``gear`` in a box of ``n_gears``."""
    sleeve = (gear - 1) // 2
    low, high = 2 * sleeve + 1, 2 * sleeve + 2
    name = f'{low}/{high}' if high <= n_gears else f'{low}'
    return Rail(sleeve, 1.0 if gear % 2 else -1.0, name)


def gear_of(sleeve: int, force: float, n_gears: int) -> Optional[int]:
    """Return the gear the shift force ``force`` pushes sleeve ``sleeve`` to (None: none)."""
    gear = 2 * sleeve + (1 if direction(force) > 0 else 2)
    return gear if 1 <= gear <= n_gears else None


class Selector:
    """The select axis: knob position across the planes, spring-centred, gated."""

    def __init__(self, params: GearboxParams) -> None:
        self.s = params.selector
        self.n = params.n_sleeves
        self.position_m = self.plane_m(self.s.neutral_plane)
        self.velocity_m_s = 0.0

    def plane_m(self, sleeve: int) -> float:
        """Return the knob's select position of the plane of ``sleeve``."""
        return (sleeve - self.s.neutral_plane) * self.s.plane_spacing_m

    def selected(self) -> Optional[int]:
        """Return the sleeve whose rail the finger engages (None: between planes)."""
        k = round(self.position_m / self.s.plane_spacing_m) + self.s.neutral_plane
        if 0 <= k < self.n and abs(self.position_m - self.plane_m(k)) <= self.s.band_m:
            return int(k)
        return None

    def step(self, dt_s: float, force_n: float, free: bool) -> Tuple[float, float]:
        """
        Move the knob across the gate for ``dt_s`` under ``force_n``; held unless ``free``.

        :return: the work of the knob force and the dissipated energy [J]
        """
        if not free:
            self.velocity_m_s = 0.0
            return 0.0, 0.0
        s, x0, v0 = self.s, self.position_m, self.velocity_m_s
        spring = s.centring_stiffness_n_per_m
        # Semi-implicit Euler, damping implicit (stable for any damping).
        v = (v0 + dt_s * (force_n - spring * x0) / s.mass_kg) / \
            (1.0 + dt_s * s.damping_ns_per_m / s.mass_kg)
        x = x0 + dt_s * v
        lo, hi = self.plane_m(0), self.plane_m(self.n - 1)
        if x < lo or x > hi:   # the outer gate walls: a plastic stop
            x, v = min(max(x, lo), hi), 0.0
        self.position_m, self.velocity_m_s = x, v
        work = force_n * (x - x0)
        stored = 0.5 * s.mass_kg * (v * v - v0 * v0) + 0.5 * spring * (x * x - x0 * x0)
        return work, work - stored
