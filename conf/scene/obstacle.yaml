# Obstacle test (Sec. 4.2, Fig. 8b): validation-like spheres (own seed), each with a thin box B above it,
# its bottom `clearance` above the sphere's top, facing the base and moved `back_offset` toward it:
# the straight way down onto the top of the sphere is blocked, a grasp from the side remains.
# B appears in no training set.
name: obstacle
kind: obstacle
box:
  low: [0.35, -0.25, 0.15]
  high: [0.75, 0.25, 0.55]
radius: 0.05
count: 10
seed: 2001
obstacle:
  size: [0.14, 0.30, 0.02]   # radial x lateral x thickness (m)
  clearance: 0.10
  back_offset: 0.04
