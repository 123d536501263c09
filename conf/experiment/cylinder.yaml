# @package _global_
# Sec. 4.2, third experiment: 10 cylinder demonstrations, tested on other rotations; K = 30 vs K = 0
# (paper: 0.09 +- 0.02 vs 0.19 +- 0.02; teacher 0.07 +- 0.01: python evaluate.py method=teacher scene=cylinder_test).
#   python train.py -m experiment=cylinder
defaults:
  - override /scene: cylinder_train
hydra:
  sweeper:
    params:
      model.K: 0,30
      seed: 0,1,2
data:
  N: 10
eval:
  scenes: cylinder_test
