"""Offline analysis of recorded runs (no ROS graph): metrics, tables and plots."""
