# @package _global_
# Sec. 4.2, fourth experiment (Fig. 8b): trained without obstacles, evaluated with a box B in the approach.
#   python train.py -m experiment=obstacle
hydra:
  sweeper:
    params:
      seed: 0,1,2
eval:
  scenes: obstacle
