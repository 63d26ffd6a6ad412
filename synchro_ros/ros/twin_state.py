"""
The state of one ``synchro_twin`` that its parts share, free of rclpy.

The stepping side (:class:`~synchro_ros.ros.twin_node.TwinNode`), the executor side
(:class:`~synchro_ros.ros.twin_control.TwinControl`), the recording
(:class:`~synchro_ros.ros.twin_recording.TwinRecording`) and the diagnostics read and
write one :class:`TwinState`, always under its :attr:`TwinState.lock`.
"""

from dataclasses import dataclass, field
from typing import Any, Dict, Mapping, Optional, Tuple

from synchro_ros.errors import ConfigError
from synchro_ros.io.sensors import JointSensors, SensorParams
from synchro_ros.model import InitialState, Scenario, Synchronizer, SynchroParams
from synchro_ros.ros import twin_params as tp
from synchro_ros.ros.twin_core import CommandFilter, RateMeter, RealTimeScheduler
from synchro_ros.ros.twin_guard import HandOffLock, SaneClock


def scenario(values: Mapping[str, Any], initial: InitialState) -> Scenario:
    """
    Return the scenario the parameter values describe (mesh angle NaN: drawn from the seed).

    :param values: parameter values with ``mesh_angle_rad``, ``seed``, ``actuation.mode``.
    :param initial: the initial speeds.
    """
    return Scenario(initial, values['mesh_angle_rad'], values['seed'], values['actuation.mode'])


def new_model(values: Mapping[str, Any]) -> Tuple[SynchroParams, InitialState, Synchronizer]:
    """
    Build the model the parameter values describe (model, initial, mesh, seed, actuation).

    :param values: parameter name -> value, every ``model.*`` key included.
    :return: the model parameters, the initial speeds and a synchronizer in neutral.
    :raises ConfigError: naming the first invalid parameter, its range and value.
    """
    model_params, initial = tp.build_model(values)
    try:
        sync = scenario(values, initial).model(model_params)
    except ConfigError as err:
        raise ConfigError(f'parameter {err}') from None
    return model_params, initial, sync


@dataclass
class TwinState:
    """
    What the parts of one twin share; every access from another thread holds :attr:`lock`.

    :param fqn: the node's fully qualified name.
    :param values: parameter name -> value in force (changed at run time).
    :param start_values: the parameter values at start (limits, recording root).
    :param model_params: the model parameters of :attr:`sync`.
    :param initial: the initial speeds of :attr:`sync`.
    :param sync: the model.
    """

    fqn: str
    values: Dict[str, Any]
    start_values: Mapping[str, Any]
    model_params: SynchroParams
    initial: InitialState
    sync: Synchronizer
    # The tick runs in its own thread; every executor callback that touches the state
    # takes this lock too.
    lock: HandOffLock = field(default_factory=HandOffLock)
    commands: CommandFilter = field(default_factory=CommandFilter)
    meter: RateMeter = field(default_factory=lambda: RateMeter(1.0))
    scheduler: Optional[RealTimeScheduler] = None   # None: as fast as possible
    substeps: int = 1                 # model steps per publish period
    period_ns: int = 0                # simulated time per publish period [ns]
    # Simulated time is its own timeline from 0 (as in other simulators): exact to the
    # nanosecond in re-simulation keys; /clock carries it. Header stamps are
    # stamp_offset_ns + sim_ns (the node's ROS time at start, see stamp.origin).
    sim_ns: int = 0
    stamp_offset_ns: int = 0
    model_epoch_ns: int = 0           # simulated time of the last reset [ns]
    paused: bool = False
    inactive: bool = False            # a lifecycle twin outside its active state: holds
    pending_reset: bool = False
    shifts: int = 0
    last_report_summary: str = ''
    failure: Optional[BaseException] = None
    use_sim_time: bool = False        # the node's ROS time follows /clock
    log_clock: Optional[SaneClock] = None   # session log times (filtered), set by the node
    # The sensors in force (built at every reset; None: joint_states carries the truth).
    sensor_params: SensorParams = field(default_factory=SensorParams)
    sensors: Optional[JointSensors] = None

    @classmethod
    def from_values(cls, fqn: str, values: Dict[str, Any]) -> 'TwinState':
        """
        Build the state of a twin in neutral from its declared parameter values.

        :param fqn: the node's fully qualified name.
        :param values: parameter name -> value.
        :raises ConfigError: if the values cannot build a model.
        """
        model_params, initial, sync = new_model(values)
        twin = cls(fqn=fqn, values=values, start_values=dict(values),
                   model_params=model_params, initial=initial, sync=sync)
        twin.new_sensors()
        return twin

    def rebuild(self) -> None:
        """
        Replace the model by one built from the values in force (reset to neutral).

        :raises ConfigError: if they cannot build a model (the state is unchanged).
        """
        sensor_params = SensorParams.from_mapping(self.values)
        self.model_params, self.initial, self.sync = new_model(self.values)
        self.new_sensors(sensor_params)
        self.model_epoch_ns = self.sim_ns
        self.commands.clear()
        self.pending_reset = False

    def new_sensors(self, params: Optional[SensorParams] = None) -> None:
        """Start fresh sensors from ``params`` (default: the ``sensors.*`` values in force)."""
        self.sensor_params = params or SensorParams.from_mapping(self.values)
        self.sensors = JointSensors(self.sensor_params) if self.sensor_params.enabled else None

    @property
    def stamp_ns(self) -> int:
        """Return the header stamp of the simulated time now [ns]."""
        return self.stamp_offset_ns + self.sim_ns

    def status_name(self, component: str) -> str:
        """Return a ``/diagnostics`` status name, ``<node name>: <component>`` (ROS usage)."""
        return f'{self.fqn.rsplit("/", 1)[-1]}: {component}'

    @property
    def hardware_id(self) -> str:
        """Return the ``hardware_id`` of the twin's statuses: its fully qualified name."""
        return self.fqn

    def apply_command_limits(self) -> None:
        """Give the command filter the limits and timeout in force."""
        self.commands.max_knob_force_n = self.values['command.max_knob_force_n']
        self.commands.max_sleeve_velocity_m_s = self.values['command.max_sleeve_velocity_m_s']
        self.commands.timeout_s = self.values['command_timeout_s']
        self.commands.position_gain_1_s = self.values['command.position_gain_1_s']
        self.commands.max_sleeve_position_m = self.values['model.sleeve.travel_m']
