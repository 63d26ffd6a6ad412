"""
The rclpy QoS profiles of the twin and its tools, made from the plain table in io.

See :mod:`synchro_ros.io.topic_qos` (the one place the policies are written).
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from synchro_ros.io import topic_qos
from synchro_ros.io.qos_yaml import QosProfile

_HISTORY = {'keep_last': HistoryPolicy.KEEP_LAST, 'keep_all': HistoryPolicy.KEEP_ALL}
_RELIABILITY = {'reliable': ReliabilityPolicy.RELIABLE,
                'best_effort': ReliabilityPolicy.BEST_EFFORT}
_DURABILITY = {'volatile': DurabilityPolicy.VOLATILE,
               'transient_local': DurabilityPolicy.TRANSIENT_LOCAL}


def to_rclpy(profile: QosProfile) -> QoSProfile:
    """
    Return the rclpy profile of ``profile``'s history, depth, reliability and durability.

    The other policies keep rclpy's defaults, as the twin has always used them.

    :param profile: plain policies.
    :return: the rclpy QoS profile.
    """
    return QoSProfile(history=_HISTORY[profile.history], depth=profile.depth,
                      reliability=_RELIABILITY[profile.reliability],
                      durability=_DURABILITY[profile.durability])


STREAM = to_rclpy(topic_qos.STREAM)
LATCHED = to_rclpy(topic_qos.LATCHED)
COMMAND = to_rclpy(topic_qos.COMMAND)
CLOCK = to_rclpy(topic_qos.CLOCK)
DIAGNOSTICS = to_rclpy(topic_qos.DIAGNOSTICS)
LATCHED_SUBSCRIPTION = to_rclpy(topic_qos.LATCHED_SUBSCRIPTION)
RELIABLE_COMMAND = to_rclpy(topic_qos.RELIABLE_COMMAND)


def outcome_level(outcome: str) -> bytes:
    """
    Return the ``DiagnosticStatus.level`` (a byte) of a shift outcome.

    :param outcome: ``engaged``, ``aborted`` or ``clash``.
    """
    return bytes([topic_qos.outcome_level(outcome)])


def level(name: str) -> bytes:
    """
    Return the ``DiagnosticStatus.level`` byte of ``OK``, ``WARN``, ``ERROR`` or ``STALE``.

    :param name: the level name.
    """
    return bytes([topic_qos.LEVELS[name]])
