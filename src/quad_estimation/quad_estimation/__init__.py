"""AHRS, delayed-vision position observer and full-state EKF (thesis §4.2, §8)."""
