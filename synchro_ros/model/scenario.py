"""A run's scenario: what a model starts from besides its parameters."""

from dataclasses import dataclass, field
from typing import Optional

from synchro_ros.model import mesh_angle
from synchro_ros.model.params import SynchroParams
from synchro_ros.model.state import InitialState
from synchro_ros.model.synchronizer import Synchronizer


@dataclass(frozen=True)
class Scenario:
    """
    Initial speeds, mesh angle, seed and actuation of a run.

    ``mesh_angle_rad`` None or NaN (stored as None) means the model draws it from the
    ``seed`` when the sleeve reaches the dog teeth (``mesh_angle``).
    """

    initial: InitialState = field(default_factory=InitialState)
    mesh_angle_rad: Optional[float] = None
    seed: int = 0
    actuation_mode: str = 'force'

    def __post_init__(self) -> None:
        """Store an absent mesh angle as None."""
        object.__setattr__(self, 'mesh_angle_rad', mesh_angle.given(self.mesh_angle_rad))

    def model(self, params: Optional[SynchroParams] = None) -> Synchronizer:
        """
        Return a new model of ``params`` (default: the defaults) in this scenario.

        :raises ConfigError: for an unknown actuation mode or a mesh angle out of range
        """
        return Synchronizer(params, self.initial, self.mesh_angle_rad, self.seed,
                            self.actuation_mode)
