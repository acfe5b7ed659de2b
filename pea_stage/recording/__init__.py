"""Runs recorded as rosbag2 bags with MCAP storage, read back without ROS.

:mod:`.writer` and :mod:`.reader` are ROS-free (mcap + rosbags' type store); the
recorder and replay nodes use them.
"""
