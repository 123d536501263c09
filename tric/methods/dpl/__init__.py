"""Direct policy learning baselines (Eq. 1 and 2)."""
