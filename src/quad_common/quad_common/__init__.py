"""Shared foundations of the quad stack: rotations, frames, vehicle parameters, time.

Everything here is pure Python + numpy (no rclpy), in SI units. Cores work in the
thesis's frames: world W = NED, body B = FRD, quaternions scalar-first q_WB.
"""
