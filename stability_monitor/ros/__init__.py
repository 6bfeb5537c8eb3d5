"""The rclpy shells: the live node and bag replay (need the ros extra)."""
