# Training set (paper Sec. 4.2, N = 27): a sphere at the 3 x 3 x 3 grid over the box.
# The N = 3 and N = 9 subsets (Fig. 6) are tric.core.scenes.grid_subset(scenes, N).
name: grid
kind: grid
box:
  low: [0.35, -0.25, 0.15]
  high: [0.75, 0.25, 0.55]
radius: 0.05
