# Obstacle test (Sec. 4.2, Fig. 8b): validation-like spheres (own seed), each with a box B in the
# hand's direct approach path (from the home posture's palm centre to the target), a little to the
# side so that a way around remains. B appears in no training set.
name: obstacle
kind: obstacle
box:
  low: [0.35, -0.25, 0.15]
  high: [0.75, 0.25, 0.55]
radius: 0.05
count: 10
seed: 2001
obstacle:
  size: [0.06, 0.06, 0.06]          # box B edges (m)
  approach_from: [0.238, 0.0, 0.709]  # palm centre at the home posture (tric.methods.teacher.controller.home_posture)
  fraction: 0.45                    # B's centre: this fraction of the way from the target to approach_from
  side: 0.06                        # and this far to the side (m)
