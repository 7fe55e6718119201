"""ROS-free numerical core (numpy/scipy only). Never imports rclpy."""
