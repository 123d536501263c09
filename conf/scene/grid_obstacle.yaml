# Development set for the obstacle experiment, built from TRAINING data only: the 27 grid training
# targets, each with box B placed by the obstacle rule (6 cm cube, 45 % of the way from the target
# to the home palm centre, 6 cm to the side). Used to choose settings (issue 11); no test scene in it.
name: grid_obstacle
kind: obstacle
targets: grid
box:
  low: [0.35, -0.25, 0.15]
  high: [0.75, 0.25, 0.55]
radius: 0.05
obstacle:
  size: [0.06, 0.06, 0.06]
  approach_from: [0.238, 0.0, 0.709]
  fraction: 0.45
  side: 0.06
