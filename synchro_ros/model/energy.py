"""Stored (kinetic and potential) energy of the model, for the ledger's balance."""

from typing import Any, Sequence

import numpy as np

from synchro_ros.model import contact
from synchro_ros.model.dynamics import elastic_linkage, in_dog_contact, moving_sleeve_mass
from synchro_ros.model.state import TH_D, TH_O, V_FK, V_SL, W_D, W_G, W_O, W_SR, X_FK, X_SL, \
    Y_SD


def stored_j(sync: Any, y: Sequence[float]) -> float:
    """Return the kinetic plus potential energy of ``sync`` at state ``y`` [J]."""
    p, d = sync.p, sync.d
    ke = 0.5 * (p.input.inertia_kgm2 * y[W_G] ** 2 + p.output.inertia_kgm2 * y[W_O] ** 2
                + p.driveline.inertia_kgm2 * y[W_D] ** 2 + p.ring.inertia_kgm2 * y[W_SR] ** 2)
    # The moving mass, the linkage and the contact phases: the rules of the kernel.
    m = moving_sleeve_mass(sync.P, sync.M)
    elastic = elastic_linkage(sync.P)
    ke += 0.5 * m * y[V_SL] ** 2 + 0.5 * p.linkage.mass_kg * y[V_FK] ** 2 * elastic
    pe = 0.5 * p.driveline.stiffness_nm_per_rad * (y[TH_O] - y[TH_D]) ** 2
    y0 = p.detent.preload_compression_m
    pe += 0.5 * d.detent_nk * ((y0 + y[Y_SD]) ** 2 - y0 ** 2)
    if elastic:
        pe += 0.5 * p.linkage.stiffness_n_per_m * (y[X_FK] - y[X_SL]) ** 2
    if sync.ring_deflection_m:
        pe += 0.5 * p.ring.axial_stiffness_n_per_m * sync.ring_deflection_m ** 2
    if in_dog_contact(int(sync.phase)):
        pe += contact_j(sync, y)
    return ke + pe


def contact_j(sync: Any, y: Sequence[float]) -> float:
    """Return the elastic energy stored in the dog tooth contact [J]."""
    d = sync.d
    pen = contact.penetration(d.half_pitch_arc_m, d.land_half_width_m, d.backlash_arc_m,
                              d.dog_pass_m, d.sin_dog, d.cos_dog, d.tan_dog,
                              y[X_SL] - sync.p.sleeve.gear_chamfer_position_m,
                              contact.mesh_arc(np.asarray(y, dtype=np.float64), sync.P, sync.M))[0]
    return 0.5 * sync.p.gear.contact_stiffness_n_per_m * pen * pen if pen > 0.0 else 0.0
