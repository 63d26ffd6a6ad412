"""
The model's two sign functions, side by side: they differ at zero.

``signum`` is the sign of a quantity (0 at 0: no slip, no friction torque); the
kernel uses it.  ``direction`` picks one of two directions, so it has no zero (+1 at
0); the event handlers use it for the sign modes, which must be -1 or +1.
"""

from synchro_ros.model.jit import kernel


@kernel(inline=True)
def signum(x):
    """Return the sign of ``x``: -1.0, 0.0 (at 0) or +1.0."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def direction(x: float) -> float:
    """Return +1.0 for ``x >= 0`` (zero included), else -1.0."""
    return 1.0 if x >= 0.0 else -1.0
