"""Stored (kinetic and potential) energy of the model, for the ledger's balance."""

from synchro_ros.model.contact import mesh_arc, penetration
from synchro_ros.model.dynamics import elastic_linkage, in_dog_contact, moving_sleeve_mass
from synchro_ros.model.jit import kernel
from synchro_ros.model.layout import Mode, Par
from synchro_ros.model.state import TH_D, TH_O, V_FK, V_SL, W_D, W_G, W_O, W_SR, X_FK, X_SL, \
    Y_SD


@kernel
def stored_j(y, P, M):
    """Return the kinetic plus potential energy at state ``y`` [J] (modes ``M``)."""
    ke = 0.5 * (P[Par.J1] * y[W_G] ** 2 + P[Par.JO] * y[W_O] ** 2 + P[Par.JD] * y[W_D] ** 2
                + P[Par.JR] * y[W_SR] ** 2)
    # The moving mass, the linkage and the contact phases: the rules of the equations.
    elastic = elastic_linkage(P)
    fork = 0.5 * P[Par.LK_M] * y[V_FK] ** 2 if elastic else 0.0
    ke += 0.5 * moving_sleeve_mass(P, M) * y[V_SL] ** 2 + fork
    pe = 0.5 * P[Par.KD] * (y[TH_O] - y[TH_D]) ** 2
    y0 = P[Par.Y0]
    pe += 0.5 * P[Par.NK] * ((y0 + y[Y_SD]) ** 2 - y0 ** 2)
    if elastic:
        pe += 0.5 * P[Par.LK_K] * (y[X_FK] - y[X_SL]) ** 2
    deflection = M[Mode.RING_DEFL]
    if deflection != 0.0:
        pe += 0.5 * P[Par.K_RING] * deflection ** 2
    if in_dog_contact(int(M[Mode.PHASE])):
        pe += contact_j(y, P, M)
    return ke + pe


@kernel
def contact_j(y, P, M):
    """Return the elastic energy stored in the dog tooth contact at ``y`` [J]."""
    pen = penetration(P[Par.HALF_PITCH_ARC], P[Par.LAND_HALF], P[Par.BACKLASH_ARC],
                      P[Par.DOG_PASS], P[Par.SIN_DOG], P[Par.COS_DOG], P[Par.TAN_DOG],
                      y[X_SL] - P[Par.X_GEAR_CHAMFER], mesh_arc(y, P, M))[0]
    return 0.5 * P[Par.K_CONTACT] * pen * pen if pen > 0.0 else 0.0
