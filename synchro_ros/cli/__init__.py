"""Command-line tools of synchro_ros that need no ROS graph."""
