"""4th-order position reference model with nonlinear limits and trajectories (thesis §6.3)."""
