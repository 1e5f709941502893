"""Bring-up of the quad stack without ROS 2 launch: process groups, stack descriptions, ./quad fly."""
