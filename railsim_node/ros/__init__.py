"""ROS 2 side of railsim: the topic map, the message builder and the rclpy node."""
