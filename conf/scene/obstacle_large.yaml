# Obstacle test, second layout (issue 11): validation-like spheres (own seed 2002) each with a
# larger box B (10 cm cube) on the other side of the direct approach (side -11 cm, 45 % of the way
# from the target to the home palm centre). A test set: scored only after the choices are frozen.
name: obstacle_large
kind: obstacle
box:
  low: [0.35, -0.25, 0.15]
  high: [0.75, 0.25, 0.55]
radius: 0.05
count: 10
seed: 2002
obstacle:
  size: [0.10, 0.10, 0.10]
  approach_from: [0.238, 0.0, 0.709]
  fraction: 0.45
  side: -0.11
