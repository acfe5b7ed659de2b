"""Live view of a running stage: a Foxglove WebSocket server (foxglove-sdk), ROS-free.

:mod:`pea_stage.live.server` holds the channels and their JSON schemas; the ``live``
node (:mod:`pea_stage.nodes.live`) feeds it from the stage's topics.
"""
