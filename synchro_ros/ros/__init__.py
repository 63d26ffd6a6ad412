"""ROS 2 adapters of synchro_ros: the only layer that imports rclpy."""
