"""The two backends of the node contract: ``local`` (the embedded runtime, one process, sim time) and
``rclpy_backend`` (real ROS 2: one rclpy node per twin node)."""
