"""
The gearbox's energy ledger: the kernels' own ledgers plus what acts around them.

Input: the knob work on the sleeves (the kernels' input work less the external
torques' work) and the engine's drive.  Losses: the kernels' (cone, drag with the
viscous parts of the other rings' oil films and the measured drag, contact, damping,
impacts), the films' cross terms, clutch slip,
engine friction, the pull-out friction and the neutral stop.  A kernel switch keeps
every speed, so its energy change (``switch_j``) is the sleeve's and linkage's stored
energy dropped at the switch.
"""

from synchro_ros.model.state import E_CONE, E_DAMP, E_DRAG, E_FRIC, E_IMPACT, E_IN

_LOSSES = (E_CONE, E_DRAG, E_FRIC, E_DAMP, E_IMPACT)


class Ledger:
    """Running totals [J]; ``totals`` adds the active kernel's ledger."""

    def __init__(self) -> None:
        self.kernel_in = self.kernel_loss = self.hook_in = 0.0
        self.engine_in = self.engine_loss = self.sleeve_in = self.sleeve_loss = 0.0
        self.switch_j = self.selector_in = self.selector_loss = self.film_cross_j = 0.0

    def bank(self, y) -> None:
        """Keep the totals of a kernel about to be reset."""
        self.kernel_in += float(y[E_IN])
        self.kernel_loss += sum(float(y[i]) for i in _LOSSES)

    def hook(self, clutch_j: float, film_j: float) -> None:
        """
        Book the work of the external torques on the kernel: clutch and films.

        The films' cross terms move power between idlers and hub; with their viscous
        parts (in the kernel's drag ledger) they make the films' dissipation, so their
        work is booked with the losses (``film_cross_j``, of either sign).
        """
        self.hook_in += clutch_j + film_j
        self.film_cross_j -= film_j

    def engine(self, drive_j: float, friction_j: float, slip_j: float) -> None:
        """Book the engine's drive work, its friction and the clutch slip loss."""
        self.engine_in += drive_j
        self.engine_loss += friction_j + slip_j

    def sleeve(self, work_j: float, loss_j: float, impact_j: float) -> None:
        """Book the pull-out: knob work, friction and the stop."""
        self.sleeve_in += work_j
        self.sleeve_loss += loss_j + impact_j

    def selector(self, work_j: float, loss_j: float) -> None:
        """Book the select axis (kept apart: its stored energy is not in the balance)."""
        self.selector_in += work_j
        self.selector_loss += loss_j

    def switch(self, lost_j: float) -> None:
        """Book the stored energy a kernel switch dropped."""
        self.switch_j += lost_j

    def totals(self, stored_j: float, y) -> tuple:
        """Return (input work, losses, stored energy) with the active kernel's ledger."""
        work = self.kernel_in + float(y[E_IN]) - self.hook_in + self.engine_in + self.sleeve_in
        losses = self.kernel_loss + sum(float(y[i]) for i in _LOSSES) + \
            self.engine_loss + self.sleeve_loss + self.switch_j + self.film_cross_j
        return work, losses, stored_j
