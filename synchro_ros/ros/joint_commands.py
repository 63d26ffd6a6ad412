"""
``joint_commands``: ros2_control-style commands (sensor_msgs/JointState) for the twin.

The topic-based ros2_control convention: a JointState whose ``name`` holds the joint
``sleeve`` and one command interface filled for it (the arrays either empty or as long
as ``name``):

- ``effort`` [N]: the shift force on the knob (``actuation.mode:=force``), as
  ``shift_force``;
- ``velocity`` [m/s]: the sleeve velocity (``actuation.mode:=velocity``), as
  ``sleeve_velocity``;
- ``position`` [m]: a sleeve position target in [0, ``model.sleeve.travel_m``]
  (``actuation.mode:=velocity``): a position loop around the velocity servo (see
  :class:`~synchro_ros.ros.twin_core.CommandFilter`), the servo's force limit
  (``model.actuation.max_force_n``) included.

Other joints in the message are ignored. Anything else (no ``sleeve``, arrays of the
wrong length, no interface or more than one, an interface the actuation mode does not
take, a value out of range) is rejected with the reason and counted, like the other
commands; the held command is not changed.
"""

import math
from typing import Any, Callable, Sequence, Tuple

from sensor_msgs.msg import JointState

TOPIC = 'joint_commands'
JOINT = 'sleeve'
MODE_OF = {'force': 'force', 'velocity': 'velocity', 'position': 'velocity'}


def parse(names: Sequence[str], position: Sequence[float], velocity: Sequence[float],
          effort: Sequence[float], actuation_mode: str) -> Tuple[str, float]:
    """
    Return the command a JointState gives the sleeve: (kind, value).

    :param names: the message's joint names.
    :param position: its positions [m].
    :param velocity: its velocities [m/s].
    :param effort: its efforts [N].
    :param actuation_mode: the twin's ``actuation.mode``.
    :return: ``('force', N)``, ``('velocity', m/s)`` or ``('position', m)``.
    :raises ValueError: the reason the message is rejected (one line).
    """
    names = list(names)
    if names.count(JOINT) != 1:
        raise ValueError(f'{TOPIC}: name must hold the joint {JOINT!r} once, got '
                         f'{names[:6]!r}')
    arrays = {'position': position, 'velocity': velocity, 'force': effort}
    for kind, values in arrays.items():
        if len(values) not in (0, len(names)):
            field = 'effort' if kind == 'force' else kind
            raise ValueError(f'{TOPIC}: {len(values)} {field} values for {len(names)} '
                             'names')
    given = [kind for kind, values in arrays.items() if len(values)]
    if len(given) != 1:
        raise ValueError(f'{TOPIC}: give exactly one of position, velocity or effort '
                         f'(got {", ".join(given) or "none"})')
    kind = given[0]
    if MODE_OF[kind] != actuation_mode:
        field = 'effort' if kind == 'force' else kind
        raise ValueError(f'{TOPIC}: {field} commands need actuation.mode {MODE_OF[kind]} '
                         f'(it is {actuation_mode})')
    value = float(arrays[kind][names.index(JOINT)])
    if not math.isfinite(value):
        raise ValueError(f'{TOPIC}: {kind} {value!r} is not finite')
    return kind, value


class JointCommands:
    """
    The twin's ``joint_commands`` subscription, taken by the stepping thread at each tick.

    :param node: the twin node (its handle, logger).
    :param make_subscription: builds the raw rclpy subscription for (type, topic).
    """

    def __init__(self, node: Any, make_subscription: Callable[[Any, str], Any]) -> None:
        self._node = node
        self._sub = make_subscription(JointState, TOPIC)

    def take(self, commands: Any, actuation_mode: str, wall_s: float, most: int) -> None:
        """
        Offer what is queued to the command filter, in order (rejections counted there).

        :param commands: the twin's :class:`~synchro_ros.ros.twin_core.CommandFilter`.
        :param actuation_mode: the twin's ``actuation.mode`` in force.
        :param wall_s: steady-clock time [s].
        :param most: most messages taken (the QoS depth).
        """
        with self._sub:
            for _ in range(most):
                taken = self._sub.take_message(JointState, False)
                if taken is None:
                    return
                msg = taken[0]
                try:
                    kind, value = parse(msg.name, msg.position, msg.velocity, msg.effort,
                                        actuation_mode)
                except ValueError as err:
                    commands.received += 1
                    commands.refuse(str(err))
                    self._warn(commands)
                    continue
                if not commands.offer(kind, value, wall_s, TOPIC):
                    self._warn(commands)

    def _warn(self, commands: Any) -> None:
        self._node.get_logger().warning(
            f'{commands.last_rejection} ({commands.rejected} rejected so far)',
            throttle_duration_sec=1.0)

    def destroy(self) -> None:
        """Destroy the subscription (with the node)."""
        self._sub.destroy_when_not_in_use()
