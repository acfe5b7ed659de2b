"""ROS-free numerical core: stage model, references, control laws, metrics.

Units inside the core are µm, µm/s, µm/s², V and s (the published gains are in µm).
Nothing in this package imports rclpy.
"""
