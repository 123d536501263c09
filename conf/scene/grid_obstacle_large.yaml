# Development set (training targets only, issue 11): the 27 grid targets with the second obstacle
# layout: a 10 cm box on the other side of the approach (side -11 cm). Used to choose settings.
name: grid_obstacle_large
kind: obstacle
targets: grid
box:
  low: [0.35, -0.25, 0.15]
  high: [0.75, 0.25, 0.55]
radius: 0.05
obstacle:
  size: [0.10, 0.10, 0.10]
  approach_from: [0.238, 0.0, 0.709]
  fraction: 0.45
  side: -0.11
