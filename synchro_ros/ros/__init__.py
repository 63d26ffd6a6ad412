"""ROS 2 adapters of synchro_ros: the only layer that imports rclpy."""

from synchro_ros.console import one_blas_thread

one_blas_thread()   # before numpy loads: its thread pool costs every start 60 ms
