"""
The QoS policies and report levels of the twin's topics, as plain data (no rclpy).

One table for the node (``synchro_ros.ros.qos`` turns these into rclpy profiles), its
tools and the session files, whose channel metadata carries the offered profiles.
"""

from typing import Dict

from synchro_ros.io.qos_yaml import QosProfile, to_yaml

# What the twin offers and asks for, per kind of topic.
STREAM = QosProfile(depth=10)                                    # joint_states
LATCHED = QosProfile(depth=1, durability='transient_local')      # phase, shift_report
COMMAND = QosProfile(depth=10, reliability='best_effort')        # shift_force, sleeve_velocity
CLOCK = QosProfile(depth=1, reliability='best_effort')           # /clock
DIAGNOSTICS = QosProfile(depth=10)                               # /diagnostics
# What synchro_shift asks for: every latched phase and report, reliable commands.
LATCHED_SUBSCRIPTION = QosProfile(depth=50, durability='transient_local')
RELIABLE_COMMAND = QosProfile(depth=10)

# offered_qos_profiles of the twin's own channels in a session file.
STREAM_YAML = to_yaml([STREAM])
LATCHED_YAML = to_yaml([LATCHED])

# diagnostic_msgs/DiagnosticStatus levels, and the level of each shift outcome.
LEVELS: Dict[str, int] = {'OK': 0, 'WARN': 1, 'ERROR': 2, 'STALE': 3}
LEVEL_NAMES: Dict[int, str] = {number: name for name, number in LEVELS.items()}
REPORT_LEVELS: Dict[str, str] = {'engaged': 'OK', 'aborted': 'WARN', 'clash': 'ERROR',
                                 'neutral': 'OK'}   # neutral: a gearbox shift to N, done


def outcome_level(outcome: str) -> int:
    """
    Return the DiagnosticStatus level of a shift outcome (WARN when unknown).

    :param outcome: ``engaged``, ``aborted`` or ``clash``.
    :return: 0 (OK), 1 (WARN) or 2 (ERROR).
    """
    return LEVELS[REPORT_LEVELS.get(outcome, 'WARN')]
