"""NDI / backstepping position and rate control, L1 augmentation, allocation (thesis ch. 5-7)."""
