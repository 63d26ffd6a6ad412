"""Command-line tools of synchro_ros that need no ROS graph."""

from synchro_ros.console import one_blas_thread

one_blas_thread()   # before numpy loads: its thread pool costs every start 60 ms
