"""What is made from finished runs: the report generator, the Fig. 7 comparison, the physics calibration."""
