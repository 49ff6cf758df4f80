"""Suspension controllers (ROS-free cores) and their ROS 2 nodes."""
