# Validation set (Sec. 4.2): 15 sphere centres uniform in the training box; a seed no training set uses.
name: validation
kind: uniform
box:
  low: [0.35, -0.25, 0.15]
  high: [0.75, 0.25, 0.55]
radius: 0.05
count: 15
seed: 1001
