"""
Digital twin of a gearbox synchronizer for ROS 2 Jazzy.

Layers, one direction of imports: ``synchro_ros.model`` (pure physics) <-
``synchro_ros.io`` (MCAP, YAML) <- ``synchro_ros.ros`` (the only rclpy users);
``synchro_ros.cli`` holds the executables.
"""

__version__ = '0.1.0'
