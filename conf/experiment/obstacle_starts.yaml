# @package _global_
# EXTENSION beyond the paper (issue 11's lead `data.starts`): experiment=obstacle with one more teacher
# demonstration per grid target, started from the home posture with the arm's joints perturbed
# (sigma 0.3 rad, the hand at its pre-shape); the paper's demonstrations all start at home. Trained
# without obstacles, evaluated with the box B in the approach, like experiment=obstacle.
# Chosen on the development sets grid_obstacle + grid_obstacle_large (seeds 0 and 1; the test sets
# unseen): results/discussion/cylinder_obstacle.md, "Session 10".
#   python train.py experiment=obstacle_starts        # seed 0
#   python train.py -m experiment=obstacle_starts     # seeds 0, 1, 2
defaults:
  - obstacle
data:
  starts: 1
