# DPL comparison set (Fig. 7): 30 grid points (the same in perturbed_0/2/4: same seed) moved by
# Gaussian offsets of 4 cm standard deviation per axis.
name: perturbed_4
kind: perturbed
box:
  low: [0.35, -0.25, 0.15]
  high: [0.75, 0.25, 0.55]
radius: 0.05
count: 30
sigma: 0.04
seed: 201
