"""Fixtures for the ROS tests (the helpers live in ros_harness.py)."""

from ros_harness import node_processes, probe, ros_env, start_node  # noqa: F401  (pytest fixtures)
