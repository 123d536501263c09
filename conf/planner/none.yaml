# No global planner: every method is the local motion-rate controller from the home posture (the paper's setting).
name: none
