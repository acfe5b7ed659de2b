"""ROS 2 nodes of pea_stage: plant, controller, trajectory (thin; numerics in core)."""
