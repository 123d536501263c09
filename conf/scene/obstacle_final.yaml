# Final obstacle set (issue 11), drawn once with a new seed (2003) after every choice was frozen:
# as `obstacle` (6 cm box 45 % of the way along the approach, 6 cm to the side).
name: obstacle_final
kind: obstacle
box:
  low: [0.35, -0.25, 0.15]
  high: [0.75, 0.25, 0.55]
radius: 0.05
count: 10
seed: 2003
obstacle:
  size: [0.06, 0.06, 0.06]
  approach_from: [0.238, 0.0, 0.709]
  fraction: 0.45
  side: 0.06
