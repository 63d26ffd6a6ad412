"""File formats of synchro_ros: MCAP sessions, schemas, QoS metadata (no rclpy here)."""
