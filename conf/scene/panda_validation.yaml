# Validation set of the Panda (robot=panda): 15 sphere centres uniform in panda_grid's box; a seed no training set uses.
name: panda_validation
kind: uniform
box:
  low: [0.35, -0.2, 0.15]
  high: [0.6, 0.2, 0.4]
radius: 0.03
count: 15
seed: 1001
