"""
Sleeve to clutch-gear (dog) tooth contact: geometry and penalty law.

Coordinates: ``z`` is the axial position of the sleeve tooth tips past the dog tooth
tips [m]; ``s`` is the arc offset of a sleeve tooth from the centre of the gear tooth gap
[m], wrapped to one pitch (``s > 0``: the sleeve tooth sits ahead of the gap, towards
the gear tooth that a contact pushes forward).  Teeth are pointed with chamfers at the
angle delta from the axis and a flat land at the tip.

The normal penetration ``d`` is a continuous function of (z, abs(s)): the smallest of
the penetrations into the tip land, the chamfer and the straight flank that can touch
there.  The contact force is the gradient of the penalty energy k*d^2/2 plus damping
and Coulomb friction along the surface, so the energy ledger closes exactly.
``mesh_arc`` gives ``s`` from the state (the angle of output and gear and the mesh
offset fixed at the dog plane).
"""

import math

from synchro_ros.model.jit import kernel
from synchro_ros.model.layout import Mode, Par
from synchro_ros.model.state import TH_G, TH_O

FRICTION_SPEED_M_S = 0.05  # regularisation of the Coulomb sign (keeps h = 1e-4 stable)


@kernel(inline=True)
def penetration(half_pitch, land, backlash, dog_pass, sin_dog, cos_dog, tan_dog, z, s):
    """
    Return the normal penetration [m] and its unit gradient in (z, abs(s)).

    The geometry arguments are the ``Derived`` values of the same names: half pitch
    arc, tip land half width, backlash arc per side, chamfer depth [m], and the sine,
    cosine and tangent of the chamfer angle.
    """
    if z <= 0.0:
        return z, 1.0, 0.0
    a = abs(s)
    edge = half_pitch - 2.0 * land
    best = (_into_chamfer(half_pitch, land, cos_dog, tan_dog, z, a), sin_dog, cos_dog)
    if z < dog_pass:
        if a > edge and z < best[0]:
            best = (z, 1.0, 0.0)                                    # tip lands
    elif a - backlash < best[0]:
        best = (a - backlash, 0.0, 1.0)                             # flanks
    return best


@kernel(inline=True)
def _into_chamfer(half_pitch, land, cos_dog, tan_dog, z, a):
    """Return the penetration into the chamfer at (z, abs(s)) = (z, a) [m]."""
    return (a + z * tan_dog - (half_pitch - 2.0 * land)) * cos_dog


@kernel(inline=True)
def flank_ahead(half_pitch, land, backlash, dog_pass, cos_dog, tan_dog, z, s):
    """
    Return how far the flank is the nearer surface past the chamfers [m] (< 0: the chamfer).

    Past the dog chamfers (``z >= dog_pass``) ``penetration`` passes from the chamfer
    to the flank where this crosses zero, and the contact force turns there; before
    them, -inf.
    """
    if z < dog_pass:
        return -math.inf
    a = abs(s)
    return _into_chamfer(half_pitch, land, cos_dog, tan_dog, z, a) - (a - backlash)


@kernel(inline=True)
def dog_force(half_pitch, land, backlash, dog_pass, sin_dog, cos_dog, tan_dog, k, c, mu, z,
              s, v, sdot):
    """
    Evaluate the contact (geometry arguments as for ``penetration``).

    :param k: contact stiffness [N/m]
    :param c: contact damping [N*s/m]
    :param mu: tooth friction coefficient
    :param v: sleeve axial velocity relative to the gear [m/s]
    :param sdot: rate of ``s`` [m/s]
    :return: (axial force on the sleeve [N], force on the sleeve along +s [N], normal
        force [N], friction force [N], dissipated power [W], elastic energy [J])
    """
    pen, gz, ga = penetration(half_pitch, land, backlash, dog_pass, sin_dog, cos_dog, tan_dog,
                              z, s)
    if pen <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    sign = 1.0 if s >= 0.0 else -1.0
    pen_rate = gz * v + ga * sign * sdot
    energy = 0.5 * k * pen * pen
    normal = k * pen + c * pen_rate
    if normal <= 0.0:
        # The damper would pull: no force; what the spring gives back is lost.
        return 0.0, 0.0, 0.0, 0.0, -k * pen * pen_rate, energy
    slide = ga * v - gz * sign * sdot          # along the surface tangent (ga, -gz)
    fric = mu * normal * math.tanh(slide / FRICTION_SPEED_M_S)
    f_ax = -normal * gz - fric * ga
    f_s = sign * (-normal * ga + fric * gz)
    loss = c * pen_rate * pen_rate + fric * slide
    return f_ax, f_s, normal, abs(fric), loss, energy


@kernel(inline=True)
def mesh_arc(y, P, M):
    """Return the arc offset of a sleeve tooth from the centre of its gap [m]."""
    pitch = P[Par.PITCH]
    angle = (y[TH_O] - y[TH_G] + M[Mode.MESH_OFFSET] + 0.5 * pitch) % pitch - 0.5 * pitch
    return P[Par.R_GEAR] * angle
