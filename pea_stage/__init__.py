"""pea_stage: closed-loop control of a piezoelectric nanopositioning stage.

The :mod:`pea_stage.core` subpackage is pure numpy (no rclpy); the node modules
convert ROS messages and parameters into core calls.
"""

__version__ = "0.1.0"
